"""Small synthetic trials for the alignment tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import xarray as xr

from motionpatterns import dims
from motionpatterns.io import format as fmt

PHASES = ("reach", "load", "lift", "transport", "release")
OFFSETS = np.array([[0.0, 0.0, 0.0], [1.0, 0.2, 0.0], [1.5, -0.1, 0.1], [2.0, 0.5, -0.2]])


def smooth_curve(s: np.ndarray) -> np.ndarray:
    """A smooth 3-D curve of the path parameter s in [0, 1], without stationary points."""
    s = np.asarray(s, dtype=float)
    return np.stack([4.0 * np.cos(2.5 * s), 4.0 * np.sin(2.5 * s), 3.0 * s + 2.0 * s**2], axis=-1)


def multisensor_trial(
    s: np.ndarray,
    *,
    rate: float = 100.0,
    trial_id: str = "0",
    task: str = "pick_place",
    subject: str = "s1",
    offset: float = 0.0,
) -> xr.Dataset:
    """A multi-sensor trial whose hand follows :func:`curve` at the parameters ``s``."""
    n = s.size
    time = np.arange(n) / rate
    hand = smooth_curve(s) + offset
    # the mean of thumb, index and middle offsets is subtracted so hand_position == hand
    off = OFFSETS - OFFSETS[:3].mean(axis=0)
    fpos = hand[:, None, :] + off[None, :, :]
    rng = np.random.default_rng(sum(map(ord, trial_id)))
    fori = np.stack([np.sin(s * k)[:, None] * np.ones(3) for k in range(1, 5)], axis=1) * 30.0
    obj = 2.0 * hand + 1.0
    oori = np.stack([10 * s, 20 * s**2, 5 * np.sin(s)], axis=-1)
    force = np.clip(np.sin(np.pi * s)[:, None] * np.arange(1, 7), 0, None)
    force[rng.random(n) < 0.05, 2] = np.nan
    flex = np.cos(s[:, None] * np.linspace(1, 3, len(dims.JOINTS))) * 40.0
    phase = np.minimum((s * len(PHASES)).astype(np.int64), len(PHASES) - 1)
    filled = np.zeros(n, dtype=bool)
    filled[n // 3 : n // 3 + 3] = True
    bounds = np.linspace(0, 1, len(PHASES) + 1) * time[-1]
    return xr.Dataset(
        {
            dims.FINGER_POSITION: (
                (dims.TIME, dims.FINGER, dims.AXIS),
                fpos,
                {"units": "in"},
            ),
            dims.FINGER_ORIENTATION: ((dims.TIME, dims.FINGER, dims.ANGLE), fori, {"units": "deg"}),
            dims.OBJECT_POSITION: ((dims.TIME, dims.AXIS), obj, {"units": "in"}),
            dims.OBJECT_ORIENTATION: ((dims.TIME, dims.ANGLE), oori, {"units": "deg"}),
            dims.TACTILE_FORCE: ((dims.TIME, dims.REGION), force, {"units": "N"}),
            dims.GLOVE_FLEXURE: ((dims.TIME, dims.JOINT), flex, {"units": "deg"}),
            dims.PHASE_TRUE: ((dims.TIME,), phase),
            dims.FINGER_POSITION + dims.FILLED_SUFFIX: ((dims.TIME,), filled),
            dims.PHASE_START_TRUE: ((dims.PHASE,), bounds[:-1], {"units": "s"}),
            dims.PHASE_END_TRUE: ((dims.PHASE,), bounds[1:], {"units": "s"}),
        },
        coords={
            dims.TIME: (dims.TIME, time, {"units": "s"}),
            dims.FINGER: list(dims.FINGERS),
            dims.AXIS: list(dims.AXES_3D),
            dims.ANGLE: list(dims.ANGLES),
            dims.REGION: list(dims.REGIONS),
            dims.JOINT: list(dims.JOINTS),
            dims.PHASE: list(PHASES),
        },
        attrs={
            "task": task,
            "subject": subject,
            "trial_id": trial_id,
            "format_version": fmt.FORMAT_VERSION,
        },
    )


def warps(n_trials: int, lengths: list[int] | None = None) -> list[np.ndarray]:
    """Path parameters of ``n_trials`` trials with different monotone time warps."""
    lengths = lengths or [120] * n_trials
    powers = np.linspace(0.7, 1.5, n_trials)
    return [np.linspace(0.0, 1.0, n) ** p for n, p in zip(lengths, powers, strict=True)]


@pytest.fixture
def curve() -> Callable[[np.ndarray], np.ndarray]:
    """The smooth 3-D curve of the synthetic trials."""
    return smooth_curve


@pytest.fixture
def make_multisensor() -> Callable[..., list[xr.Dataset]]:
    def make(n_trials: int = 4, lengths: list[int] | None = None) -> list[xr.Dataset]:
        return [
            multisensor_trial(s, trial_id=f"t{k}", subject=f"s{k % 2}")
            for k, s in enumerate(warps(n_trials, lengths))
        ]

    return make


@pytest.fixture
def make_position() -> Callable[..., list[xr.Dataset]]:
    def make(
        n_trials: int = 4, lengths: list[int] | None = None, ndim: int = 3
    ) -> list[xr.Dataset]:
        out = []
        for k, s in enumerate(warps(n_trials, lengths)):
            pos = smooth_curve(s)[:, :ndim]
            out.append(
                fmt.position_trial(
                    np.arange(s.size) / 50.0, pos, task="draw", subject="s0", trial_id=f"p{k}"
                )
            )
        return out

    return make
