"""Shared fixtures: a seeded rng and small session-scoped simulated data."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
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
