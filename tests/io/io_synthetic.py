"""Synthetic sessions for the io tests: smooth signals on the four sensors."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from motionpatterns.io.format import SENSORS
from motionpatterns.io.session import Session

RATES = {"fingers": 240.0, "object": 240.0, "tactile": 100.0, "glove": 90.0}
OFFSETS = {"fingers": 3.25, "object": 3.2487, "tactile": -1.5, "glove": 10.0}
PHASES = [
    {"name": "reach", "start": 0.0, "end": 0.6},
    {"name": "load", "start": 0.6, "end": 0.9},
    {"name": "lift", "start": 0.9, "end": 1.6},
]


def signal(name: str, j: int, t: np.ndarray, ramp: bool) -> np.ndarray:
    """Value of column ``j`` of sensor ``name`` at true times ``t``."""
    k = j + 7 * list(SENSORS).index(name)
    if ramp:
        return 0.5 * k - 1.0 + (0.3 + 0.1 * k) * t
    return 2.0 * np.sin(2 * np.pi * (0.3 + 0.01 * k) * t + 0.3 * k) + 0.1 * k


def make_session(
    duration: float = 2.0,
    *,
    rates: dict[str, float] | None = None,
    offsets: dict[str, float] | None = None,
    jitter: float = 0.0,
    ramp: bool = False,
    sensors: tuple[str, ...] = tuple(SENSORS),
    seed: int = 0,
    meta_offsets: bool = True,
    phases: bool = True,
) -> Session:
    """A session whose sensors start together at true time 0 on their own clocks."""
    rng = np.random.default_rng(seed)
    rates = {**RATES, **(rates or {})}
    offsets = {**OFFSETS, **(offsets or {})}
    streams = {}
    for name in sensors:
        period = 1.0 / rates[name]
        first = rng.uniform(0, period)
        true_t = first + np.arange(int(duration * rates[name]) + 1) * period
        true_t = true_t + rng.uniform(-jitter, jitter, true_t.size) * period
        cols = SENSORS[name].columns()
        data = {"time": true_t + offsets[name]}
        for j, c in enumerate(cols):
            data[c] = signal(name, j, true_t, ramp)
        streams[name] = pd.DataFrame(data)
    meta = {"task": "pour", "subject": "s01", "trial_id": "t001", "grasp": {"type": "power"}}
    if meta_offsets:
        meta["clock_offsets_s"] = {n: offsets[n] for n in sensors}
    if phases:
        meta["phases_true"] = [dict(p) for p in PHASES]
    meta["repeat"] = 2
    meta["ok"] = True
    return Session(streams=streams, meta=meta)


def one_line(e: pytest.ExceptionInfo) -> str:
    """The message of a raised error, asserted to be one line."""
    msg = str(e.value)
    assert "\n" not in msg
    return msg
