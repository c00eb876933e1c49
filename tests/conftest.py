"""Shared fixtures: a seeded rng and small session-scoped simulated data."""

from __future__ import annotations

import os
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
