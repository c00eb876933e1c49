"""Atomic writes: temporary files left by a killed writer are removed by the next save."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from motionpatterns.io.atomic import STALE_AFTER_S, atomic_file

_KILLED_SAVE = """
import os, sys
from motionpatterns.io.atomic import atomic_file
with atomic_file(sys.argv[1]) as tmp:
    tmp.write_bytes(b"half a model")
    os._exit(9)  # killed in the middle of the save: no clean-up runs
"""


def _killed_save(target: Path) -> Path:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.run([sys.executable, "-c", _KILLED_SAVE, str(target)], env=env, check=False)
    assert proc.returncode == 9
    (left,) = [p for p in target.parent.iterdir() if p.name.endswith(".tmp")]
    return left


def _age(path: Path, seconds: float) -> None:
    then = time.time() - seconds
    os.utime(path, (then, then), follow_symlinks=False)


def test_next_save_removes_old_leftovers_of_a_killed_save(tmp_path: Path) -> None:
    target = tmp_path / "lib.nc"
    left = _killed_save(target)
    assert left.name.startswith(".lib.nc.") and not target.exists()
    _age(left, STALE_AFTER_S + 60)
    with atomic_file(target) as tmp:
        tmp.write_bytes(b"model")
    assert target.read_bytes() == b"model"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib.nc"]


def test_recent_and_foreign_temporary_files_are_kept(tmp_path: Path) -> None:
    target = tmp_path / "lib.nc"
    recent = _killed_save(target)  # maybe a save still in progress
    old = {
        "other": tmp_path / ".other.nc.abcd1234.tmp",  # another file's temporary
        "longer": tmp_path / ".lib.nc.abcd12345.tmp",  # not a name mkstemp gives
        "mine": tmp_path / "lib.nc.abcd1234.tmp",
    }
    for p in old.values():
        p.write_bytes(b"x")
    folder = tmp_path / ".lib.nc.zzzz9999.tmp"
    folder.mkdir()
    link = tmp_path / ".lib.nc.link0000.tmp"
    link.symlink_to(old["other"])
    for p in (*old.values(), folder, link):
        _age(p, STALE_AFTER_S + 60)
    with atomic_file(target) as tmp:
        tmp.write_bytes(b"model")
    assert recent.exists() and folder.is_dir() and link.is_symlink()
    assert all(p.exists() for p in old.values())
