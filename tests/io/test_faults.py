"""Faults while writing: concurrent updates, Ctrl-C and full disks lose nothing."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from motionpatterns.cli import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK, main
from motionpatterns.io.lock import library_lock, lock_path

ROOT = Path(__file__).resolve().parents[2]
EMBEDDED = ROOT / "data" / "embedded"
TRIALS = {
    "a": [str(EMBEDDED / f"pick_and_lift-s1-t0{i}.nc") for i in (1, 2)],
    "b": [str(EMBEDDED / f"pick_and_place-s1-t0{i}.nc") for i in (1, 2)],
    "c": [str(EMBEDDED / f"push_and_slide-s1-t0{i}.nc") for i in (1, 2)],
}


def _learn_argv(
    task: str, out: Path | str, trials: str | None = None, trajectory: bool = False
) -> list[str]:
    files = TRIALS[trials or task]
    argv = ["learn", "--method", "fast", *files, "--task", task, "--out", str(out), "--quiet"]
    return argv if trajectory else [*argv, "--no-trajectory"]


def _child(argv: list[str]) -> None:  # runs in a forked process
    os._exit(main(argv))


def _tasks(path: Path) -> list[str]:
    from motionpatterns.recognize.library import load_libraries

    return sorted(load_libraries(path).tasks)


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*.tmp"))


def test_lock_path_is_beside_the_file_or_the_folder(tmp_path) -> None:
    assert lock_path(tmp_path / "lib.nc") == tmp_path / ".lib.nc.lock"
    assert lock_path(tmp_path / "lib" / "a.nc", tmp_path / "lib") == tmp_path / ".lib.lock"


def test_a_held_lock_makes_another_holder_wait(tmp_path) -> None:
    target = tmp_path / "lib.nc"
    ctx = multiprocessing.get_context("fork")
    with library_lock(target, quiet=True):
        proc = ctx.Process(target=_hold_briefly, args=(str(target),))
        proc.start()
        proc.join(1.5)
        assert proc.is_alive()  # waits for the lock this process holds
    proc.join(10)
    assert proc.exitcode == 0


def _hold_briefly(target: str) -> None:
    with library_lock(target, quiet=True, timeout=20):
        pass
    os._exit(0)


def test_lock_timeout_names_the_lock(tmp_path) -> None:
    target = tmp_path / "lib.nc"
    ctx = multiprocessing.get_context("fork")
    with library_lock(target, quiet=True):
        proc = ctx.Process(target=_try_lock, args=(str(target),))
        proc.start()
        proc.join(20)
    assert proc.exitcode == 3


def _try_lock(target: str) -> None:
    try:
        with library_lock(target, quiet=True, timeout=1.2):
            os._exit(0)
    except TimeoutError as exc:
        os._exit(3 if ".lib.nc.lock" in str(exc) else 4)


@pytest.mark.slow
def test_concurrent_learns_lose_nothing(tmp_path) -> None:
    """20 pairs of runs adding two tasks to one library at once; then a same-name race."""
    assert main(_learn_argv("a", tmp_path / "warm.nc")) == EXIT_OK  # imports before forking
    ctx = multiprocessing.get_context("fork")
    procs = []
    for i in range(20):
        for task in ("a", "b"):
            procs.append(
                ctx.Process(target=_child, args=(_learn_argv(task, tmp_path / f"{i}.nc"),))
            )
    for p in procs:
        p.start()
    for p in procs:
        p.join(300)
    assert [p.exitcode for p in procs] == [EXIT_OK] * len(procs)
    for i in range(20):
        assert _tasks(tmp_path / f"{i}.nc") == ["a", "b"], i
    # the same task name into one folder at once: one run learns it, the other is refused
    folder = tmp_path / "lib"
    race = [
        ctx.Process(target=_child, args=(_learn_argv("c", f"{folder}/", trials),))
        for trials in ("c", "b")
    ]
    for p in race:
        p.start()
    for p in race:
        p.join(300)
    assert sorted(p.exitcode for p in race) == [EXIT_OK, EXIT_BAD_INPUT]
    assert _tasks(folder) == ["c"]
    assert _leftovers(tmp_path) == []


def _limited_child(args: list[str], cwd: str, n_bytes: int, err: str) -> None:
    """Runs in a forked process: ``motionpatterns args`` in ``cwd`` under a file-size limit."""
    import resource

    os.chdir(cwd)
    sys.stderr = open(err, "w")  # closed by os._exit
    resource.setrlimit(resource.RLIMIT_FSIZE, (n_bytes, n_bytes))
    try:
        code = main(args)
    except SystemExit as exc:
        code = int(exc.code or 0)
    sys.stderr.flush()
    os._exit(code)


def _run_cli(args: list[str], cwd: Path, file_size_limit: int) -> subprocess.CompletedProcess:
    """``args`` run as the command line does, in a process whose files may not grow beyond
    ``file_size_limit`` bytes (forked from this one: no interpreter start-up or imports)."""
    fd, err = tempfile.mkstemp(suffix=".stderr")  # outside cwd, and not under the limit
    os.close(fd)
    try:
        proc = multiprocessing.get_context("fork").Process(
            target=_limited_child, args=(args, str(cwd), file_size_limit, err)
        )
        proc.start()
        proc.join(300)
        assert proc.exitcode is not None, "the command did not end"
        return subprocess.CompletedProcess(args, proc.exitcode, "", Path(err).read_text())
    finally:
        os.unlink(err)


@pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_FSIZE is POSIX")
def test_full_disk_keeps_the_library_and_leaves_no_temporary_file(tmp_path) -> None:
    assert main(_learn_argv("a", tmp_path / "lib.nc", trajectory=True)) == EXIT_OK
    before = (tmp_path / "lib.nc").read_bytes()
    proc = _run_cli(_learn_argv("b", "lib.nc"), tmp_path, len(before) // 2)
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "lib.nc" in lines[0] and "too large" in lines[0], proc.stderr
    assert (tmp_path / "lib.nc").read_bytes() == before
    assert _leftovers(tmp_path) == []
    # simulate writes every trial or none
    proc = _run_cli(
        ["simulate", "--out", "sim", "--trials", "2", "--quiet"],
        tmp_path,
        50_000,
    )
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "sim" in proc.stderr
    assert not (tmp_path / "sim").exists()
    # generalize into a netCDF or a CSV file (2,000 points: well over the 20 kB limit)
    for name in ("curve.nc", "curve.csv"):
        proc = _run_cli(
            ["generalize", "--model", "lib.nc", "--task", "a", "--points", "2000", "--out", name],
            tmp_path,
            20_000,
        )
        assert proc.returncode == EXIT_BAD_INPUT, proc.stderr
        assert proc.stderr.strip().splitlines() == [
            f"motionpatterns generalize: error: {name}: "
            + (
                "file size limit reached while writing"
                if name.endswith(".nc")
                else "File too large"
            )
        ]
        assert not (tmp_path / name).exists()
    assert _leftovers(tmp_path) == []


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize("after_s", [0.5, 1.0, 3.0])
def test_ctrl_c_prints_one_line_and_exits_130(tmp_path, after_s) -> None:
    files = sorted(str(p) for p in EMBEDDED.glob("pick_and_lift-*.nc"))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "motionpatterns.cli",
            "learn",
            *files,
            "--task",
            "a",
            "--out",
            "lib.nc",
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert err.strip().splitlines() == [
        "motionpatterns: interrupted (no file is left half-written)"
    ]
    assert _leftovers(tmp_path) == []
    assert not (tmp_path / "lib.nc").exists()
