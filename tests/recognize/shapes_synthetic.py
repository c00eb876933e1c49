"""Synthetic 2-D demonstrations of three shapes (arc, line, zigzag) for the recognition tests."""

from __future__ import annotations

import numpy as np

from motionpatterns.io.format import position_trial


def demonstration(kind: str, rng, n: int = 400, noise: float = 0.3, duration: float = 2.0):
    """A 2-D demonstration of one of three shapes, with trial-to-trial variation."""
    s = np.linspace(0.0, 1.0, n)
    w = s + 0.04 * rng.normal() * np.sin(np.pi * s)  # a mild time warp
    a = 1.0 + 0.05 * rng.normal()
    if kind == "arc":
        xy = np.c_[20 * np.cos(np.pi * w) * a, 20 * np.sin(np.pi * w) * a]
    elif kind == "line":
        xy = np.c_[20 - 40 * w * a, 5 * w]
    else:  # "zigzag"
        xy = np.c_[20 - 40 * w, 8 * np.sin(3 * np.pi * w) * a]
    xy = xy - xy[-1] + rng.normal(0, noise, size=2) + rng.normal(0, noise, size=xy.shape)
    return xy, np.linspace(0.0, duration * (1 + 0.05 * rng.normal()), n)


def demonstrations(kind: str, rng, count: int, start: int = 0) -> list:
    """``count`` trials of one shape, numbered from ``start``."""
    out = []
    for k in range(count):
        xy, t = demonstration(kind, rng)
        out.append(position_trial(t, xy, task=kind, trial_id=f"{kind}-{start + k}", units="mm"))
    return out
