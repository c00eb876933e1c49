"""Dropped samples and magnetic-distortion spikes in native sensor streams."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from motionpatterns.errors import InputError
from motionpatterns.io._csv import line_of

#: a step between valid samples longer than this many native periods is a gap
GAP_PERIODS = 1.5
#: spikes: jump away from the rolling median by more than this (tracker units, in)
SPIKE_MIN_JUMP = 0.3
#: ... and by more than this many robust standard deviations of the local noise
SPIKE_SIGMAS = 8.0
#: ... for at most this many consecutive samples
SPIKE_MAX_RUN = 3
SPIKE_MEDIAN_WINDOW = 2 * SPIKE_MAX_RUN + 1
SPIKE_NOISE_WINDOW = 61


@dataclass(frozen=True)
class Gap:
    """A gap of one column: valid samples at ``start`` and ``end`` (corrected seconds).

    ``before``/``after`` are the row positions of the valid samples around the gap
    (None at the start or end of the stream).
    """

    start: float
    end: float
    before: int | None
    after: int | None


def native_period(t: np.ndarray) -> float:
    """Median sampling period of timestamps ``t`` (seconds)."""
    return float(np.median(np.diff(np.asarray(t, dtype=float))))


def find_gaps(
    t: np.ndarray,
    valid: np.ndarray,
    *,
    period: float,
    max_gap_s: float,
    t_start: float,
    t_end: float,
    path: str | Path | None,
    column: str,
    offset: float = 0.0,
) -> list[Gap]:
    """Gaps of one column, or an InputError for a gap longer than ``max_gap_s``.

    Parameters
    ----------
    t : numpy.ndarray
        Row times (seconds on the target timeline), strictly increasing.
    valid : numpy.ndarray of bool
        Rows whose value of this column is present.
    period : float
        Native sampling period; steps over ``1.5 * period`` between valid samples
        are gaps.
    max_gap_s : float
        Longest gap that may be filled.
    t_start, t_end : float
        The span the column must cover; a missing stretch at either end is a gap.
    path, column : str
        Named in the error message.
    offset : float
        Added to times in messages (to quote them on the sensor's clock).
    """
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        raise InputError("column has no values", path=path, field=column)
    tv = t[idx]
    limit = GAP_PERIODS * period
    gaps: list[Gap] = []
    if tv[0] - t_start > limit:
        gaps.append(Gap(float(t_start), float(tv[0]), None, int(idx[0])))
    for k in np.flatnonzero(np.diff(tv) > limit):
        gaps.append(Gap(float(tv[k]), float(tv[k + 1]), int(idx[k]), int(idx[k + 1])))
    if t_end - tv[-1] > limit:
        gaps.append(Gap(float(tv[-1]), float(t_end), int(idx[-1]), None))
    tol = 1e-9 * max(1.0, abs(max_gap_s))
    for g in gaps:
        length = g.end - g.start
        if length <= max_gap_s + tol:
            continue
        first = 0 if g.before is None else g.before + 1
        stop = len(t) if g.after is None else g.after
        if stop > first:
            what, line = "NaN run", line_of(first)
        else:
            what, line = "missing samples", line_of(g.after if g.after is not None else len(t))
        raise InputError(
            f"{what} of {length:.4g} s from t={g.start + offset:.6g} s to "
            f"t={g.end + offset:.6g} s is longer than max_gap_s={max_gap_s:g} s",
            path=path,
            line=line,
            field=column,
        )
    return gaps


def inside(t: np.ndarray, start: float, end: float) -> np.ndarray:
    """Samples of ``t`` strictly inside ``(start, end)``."""
    return (t > start) & (t < end)


def detect_spikes(xyz: np.ndarray) -> np.ndarray:
    """Samples of a 3-D tracker path hit by a short distortion spike.

    A sample is a spike candidate when it lies more than :data:`SPIKE_MIN_JUMP`
    from the rolling median (window :data:`SPIKE_MEDIAN_WINDOW`) and more than
    :data:`SPIKE_SIGMAS` robust standard deviations of the local noise on some
    axis; runs of at most :data:`SPIKE_MAX_RUN` candidates are spikes.

    Parameters
    ----------
    xyz : numpy.ndarray
        (n, k) positions of consecutive valid samples.

    Returns
    -------
    numpy.ndarray of bool
        (n,) True at spikes.
    """
    n = xyz.shape[0]
    if n < SPIKE_MEDIAN_WINDOW:
        return np.zeros(n, dtype=bool)
    frame = pd.DataFrame(xyz)
    med = frame.rolling(SPIKE_MEDIAN_WINDOW, center=True, min_periods=1).median().to_numpy()
    r = xyz - med
    sigma = (
        pd.DataFrame(np.abs(r))
        .rolling(SPIKE_NOISE_WINDOW, center=True, min_periods=1)
        .median()
        .to_numpy()
        * 1.4826
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(sigma > 0, np.abs(r) / sigma, np.where(r != 0, np.inf, 0.0))
    cand = (np.linalg.norm(r, axis=1) > SPIKE_MIN_JUMP) & (z.max(axis=1) > SPIKE_SIGMAS)
    out = np.zeros(n, dtype=bool)
    for a, b in runs(cand):
        if b - a <= SPIKE_MAX_RUN:
            out[a:b] = True
    return out


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ``(start, stop)`` index ranges of the True runs of ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))
