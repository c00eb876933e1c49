"""Position-only demonstrations: CSV files ``time,x``, ``time,x,y`` or ``time,x,y,z``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io._attrs import to_json
from motionpatterns.io._csv import read_header, read_numeric_csv, write_numeric_csv
from motionpatterns.io._gaps import native_period
from motionpatterns.io.format import (
    check_samples,
    hand_position,
    position_trial,
    recorded_axes,
    validate_trial,
)
from motionpatterns.io.text import read_text

#: the accepted headers of a position CSV
POSITION_HEADERS = ((dims.TIME, "x"), (dims.TIME, "x", "y"), (dims.TIME, "x", "y", "z"))


def _check_header(path: Path, header: list[str]) -> tuple[str, ...]:
    if len(header) not in (2, 3, 4):
        raise InputError(
            f"wrong number of columns: {len(header)} ({','.join(header)}); "
            "expected time,x or time,x,y or time,x,y,z",
            path=path,
            line=1,
        )
    expected = POSITION_HEADERS[len(header) - 2]
    for got, want in zip(header, expected, strict=True):
        if got == want:
            continue
        if got not in expected:
            raise InputError(
                f"unknown column (expected {','.join(expected)})", path=path, line=1, field=got
            )
        raise InputError(
            f"columns out of order (expected {','.join(expected)})", path=path, line=1, field=got
        )
    return expected


def read_position_csv(
    path: str | Path,
    task: str | None = None,
    subject: str | None = None,
    trial_id: str | None = None,
    *,
    units: str = "",
    max_gap_s: float = 0.1,
) -> xr.Dataset:
    """Read a position-only demonstration.

    Parameters
    ----------
    path : str or Path
        CSV with header exactly ``time,x``, ``time,x,y`` or ``time,x,y,z``; time in
        seconds, positions in any length unit. Empty cells are dropped samples. A
        path along one axis (``time,x``) is held in the plane with ``y`` = 0
        (:func:`motionpatterns.io.format.position_trial`).
    task : str, optional
        Defaults to the name of the file's folder.
    subject : str, optional
        Defaults to ``"unknown"``.
    trial_id : str, optional
        Defaults to the file name without its suffix.
    units : str
        Unit of the positions, stored in the ``units`` attribute.
    max_gap_s : float
        Longest run of empty cells (dropped samples) that is filled by linear
        interpolation (flagged in ``position_filled``); a longer one is an error.
        A long step between rows is a pause, never an error: irregular or
        event-driven timestamps (pen tablets, mice, sparse motion capture) are
        resampled onto a uniform clock at their median rate (attribute
        ``resampled_hz``), linearly between the rows.

    Returns
    -------
    xarray.Dataset
        A position-only trial (:func:`motionpatterns.io.format.position_trial`)
        with ``position_filled`` (time,) bool and the attribute ``gaps`` (JSON list
        of ``{column, start, end}``).

    Raises
    ------
    InputError
        Missing or empty file, a wrong header, a non-numeric cell, bad timestamps
        or a gap longer than ``max_gap_s``; names the file, line and column.
    """
    path = Path(path)
    text = read_text(path)
    expected = _check_header(path, read_header(path, text))
    df = read_numeric_csv(path, expected, text=text)
    return _position_dataset(
        df,
        path,
        task=task if task is not None else (path.parent.name or path.resolve().parent.name),
        subject=subject if subject is not None else "unknown",
        trial_id=trial_id if trial_id is not None else path.stem,
        units=units,
        max_gap_s=max_gap_s,
    )


#: timestamps whose steps differ from their median by more than this factor are irregular
IRREGULAR_STEP_FACTOR = 1.5


def _check_dropouts(t: np.ndarray, valid: np.ndarray, max_gap_s: float, path: Path, column: str):
    """An InputError for a run of empty cells spanning more than ``max_gap_s`` seconds.

    Only empty cells are dropped samples: a long step between two rows of a
    position CSV is a pause of the recorder (event-driven devices write nothing
    while the pen or mouse is still), not a missing sensor.
    """
    from motionpatterns.io._csv import line_of

    idx = np.flatnonzero(valid)
    if idx.size == 0:
        raise InputError("column has no values", path=path, field=column)
    bad = np.flatnonzero(~valid)
    if bad.size == 0:
        return
    starts = bad[np.r_[True, np.diff(bad) > 1]]
    for first in starts:
        before = idx[idx < first]
        after = idx[idx > first]
        t0 = t[before[-1]] if before.size else t[0]
        t1 = t[after[0]] if after.size else t[-1]
        if t1 - t0 > max_gap_s + 1e-9 * max(1.0, abs(max_gap_s)):
            raise InputError(
                f"NaN run of {t1 - t0:.4g} s from t={t0:.6g} s to t={t1:.6g} s is longer "
                f"than max_gap_s={max_gap_s:g} s",
                path=path,
                line=line_of(int(first)),
                field=column,
            )


def _position_dataset(
    df: pd.DataFrame,
    path: Path,
    *,
    task: str,
    subject: str,
    trial_id: str,
    units: str,
    max_gap_s: float,
) -> xr.Dataset:
    if not (math.isfinite(max_gap_s) and max_gap_s >= 0):
        raise InputError(f"must be >= 0, got {max_gap_s!r}", field="max_gap_s")
    t = df[dims.TIME].to_numpy(dtype=float)
    if t.size < 2:
        raise InputError(
            f"holds {t.size} sample; a trial needs at least 2 (a path, not a point)",
            path=path,
            field=dims.TIME,
        )
    axes = [c for c in df.columns if c != dims.TIME]
    values = df[axes].to_numpy(dtype=float)
    valid = np.isfinite(values)
    for j, c in enumerate(axes):
        _check_dropouts(t, valid[:, j], max_gap_s, path, c)
    period = native_period(t) if t.size > 1 else math.inf
    steps = np.diff(t)
    irregular = t.size > 2 and bool(
        steps.max() > IRREGULAR_STEP_FACTOR * period or steps.min() < period / IRREGULAR_STEP_FACTOR
    )
    # irregular or event-driven timestamps: resampled onto a uniform clock at the median rate
    grid = t
    if irregular:
        n = check_samples(
            np.floor((t[-1] - t[0]) / period + 1e-9) + 1,
            f"the uniform clock of irregular timestamps ({t[-1] - t[0]:.6g} s at the median "
            f"step {period:.3g} s)",
            path=path,
        )
        grid = t[0] + period * np.arange(n)
    filled_values = np.empty((grid.size, len(axes)))
    for j in range(len(axes)):
        filled_values[:, j] = np.interp(grid, t[valid[:, j]], values[valid[:, j], j])
    if irregular:
        # a resampled point is measured when a valid row lies within half a period of it
        measured = t[valid.all(axis=1)]
        if measured.size == 0:
            filled = np.ones(grid.size, dtype=bool)
        else:
            # the nearest row on either side (the same row at the ends, or when it is the only one)
            right = np.searchsorted(measured, grid).clip(0, measured.size - 1)
            left = (right - 1).clip(0, None)
            dist = np.minimum(np.abs(measured[left] - grid), np.abs(measured[right] - grid))
            filled = dist > 0.5 * period
    else:
        filled = ~valid.all(axis=1)
    gaps_report = []
    for j, c in enumerate(axes):
        missing = np.flatnonzero(~valid[:, j])
        if missing.size:
            runs = np.split(missing, np.flatnonzero(np.diff(missing) > 1) + 1)
            gaps_report += [
                {
                    "column": c,
                    "start": float(t[r[0] - 1] if r[0] else t[0]),
                    "end": float(t[r[-1] + 1] if r[-1] + 1 < t.size else t[-1]),
                }
                for r in runs
            ]
    ds = position_trial(
        grid,
        filled_values,
        task=str(task),
        subject=str(subject),
        trial_id=str(trial_id),
        units=units,
        source=str(path),
    )
    ds[dims.POSITION + dims.FILLED_SUFFIX] = xr.DataArray(
        filled,
        dims=(dims.TIME,),
        attrs={"long_name": "position interpolated across dropped samples or between events"},
    )
    ds[dims.POSITION].attrs["native_rate_hz"] = 1.0 / period if math.isfinite(period) else 0.0
    if irregular:
        ds.attrs["resampled_hz"] = 1.0 / period
    ds.attrs["gaps"] = to_json(gaps_report)
    return validate_trial(ds, path=path)


def write_position_csv(ds: xr.Dataset, path: str | Path) -> Path:
    """Write the hand trajectory of a trial as a position CSV.

    Parameters
    ----------
    ds : xarray.Dataset
        A trial; multi-sensor trials are written as their hand position
        (:func:`motionpatterns.io.format.hand_position`).
    path : str or Path
        The CSV to write (atomically: complete or not at all).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    validate_trial(ds)
    hp = hand_position(ds).transpose(dims.TIME, dims.AXIS)
    axes = [str(a) for a in hp[dims.AXIS].values]
    if tuple(axes) not in (("x", "y"), ("x", "y", "z")):
        raise InputError(
            f"axis coordinate is {tuple(axes)}, expected (x, y) or (x, y, z)",
            path=ds.attrs.get("source"),
            field=dims.AXIS,
        )
    if recorded_axes(ds) == 1:  # a path along one axis is written with it alone
        hp, axes = hp.sel({dims.AXIS: axes[:1]}), axes[:1]
    df = pd.DataFrame(hp.values, columns=axes)
    df.insert(0, dims.TIME, np.asarray(ds[dims.TIME].values, dtype=float))
    write_numeric_csv(df, path)
    return path
