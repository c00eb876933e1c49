"""Shared fixtures: a seeded rng and small session-scoped simulated data."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

# CI runs the same examples every time; locally Hypothesis explores new ones
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("PYTENSOR_FLAGS", f"base_compiledir={ROOT / '.cache' / 'pytensor'}")
# each pytest-xdist worker compiles into a folder of its own: PyTensor compiles under a
# lock on its folder, so two workers compiling different graphs would wait for each other
if _worker := os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ["PYTENSOR_FLAGS"] = ",".join(
        f"{flag}-{_worker}" if flag.startswith("base_compiledir=") else flag
        for flag in os.environ["PYTENSOR_FLAGS"].split(",")
        if flag
    )
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with a fixed seed for each test."""
    return np.random.default_rng(20261213)


@pytest.fixture
def new_process(tmp_path: Path) -> Callable[[str], dict]:
    """Run Python code in a new process; every call shares one empty Numba cache folder.

    Returns a function of the code that returns the JSON its last output line holds.
    """
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}

    def run(code: str) -> dict:
        proc = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            env=env,
            check=False,
            timeout=600,
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        return json.loads(proc.stdout.strip().splitlines()[-1])

    return run


@pytest.fixture(scope="session")
def small_trials():
    """Two trials of each task by one subject, simulated directly on a 100 Hz timeline."""
    from motionpatterns.simulate import simulate_dataset

    return simulate_dataset(subjects=1, trials=2, seed=7, rate_hz=100.0)


@pytest.fixture(scope="session")
def embedded_dir() -> Path:
    """The embedded data set shipped in data/embedded."""
    path = ROOT / "data" / "embedded"
    if not any(path.glob("*.nc")):
        pytest.fail(f"embedded data missing in {path}: run `make data`")
    return path


def _rewrite_model(path: Path, edit: Callable[[dict], None], keep: tuple[str, ...] = ()) -> Path:
    """Rewrite a model file as someone editing it would, every stored hash made to agree.

    ``edit`` changes the dict of groups (``xarray.Dataset`` by name) in place; the
    array checksum, the training-data hash, the library-settings hash and the
    file trailer are then recomputed, so only the checks of the values can
    refuse the file. The posterior attributes named in ``keep`` keep the value
    they had after ``edit``.
    """
    import hashlib

    from motionpatterns.model.io import append_trailer, arrays_digest, read_groups
    from motionpatterns.recognize.library import LIBRARY_ATTR, LIBRARY_HASH_ATTR

    stored = read_groups(path)
    groups = {g: stored[g] for g in stored.groups()}
    edit(groups)
    attrs = groups["posterior"].attrs
    kept = {k: attrs[k] for k in keep}
    attrs["mp_checksum"] = arrays_digest(groups.items())
    attrs["mp_data_hash"] = arrays_digest(
        [(g, groups[g]) for g in ("observed_data", "constant_data")]
    )
    if LIBRARY_ATTR in attrs:
        attrs[LIBRARY_HASH_ATTR] = hashlib.sha256(str(attrs[LIBRARY_ATTR]).encode()).hexdigest()
    attrs.update(kept)
    path.unlink()
    for k, (g, ds) in enumerate(groups.items()):
        ds.to_netcdf(path, group=g, mode="w" if k == 0 else "a", engine="netcdf4")
    append_trailer(path)
    return path


@pytest.fixture(scope="session")
def rewrite_model() -> Callable[..., Path]:
    """A function ``(path, edit, keep=())`` that edits a model file and recomputes its hashes."""
    return _rewrite_model


def _learn_args(
    files: str | Path | Iterable[str | Path],
    task: str,
    out: str | Path,
    *extra: str | Path,
    method: str = "fast",
) -> list[str]:
    """The arguments of ``motionpatterns learn --method METHOD FILES --task TASK --out OUT EXTRA``.

    ``files`` is one path (a trial or a folder) or several; every item is made a string.
    """
    paths = [files] if isinstance(files, str | Path) else list(files)
    return ["learn", "--method", method, *map(str, [*paths, "--task", task, "--out", out, *extra])]


@pytest.fixture(scope="session")
def learn_args() -> Callable[..., list[str]]:
    """A function ``(files, task, out, *extra, method="fast")`` giving a `learn` command line."""
    return _learn_args
