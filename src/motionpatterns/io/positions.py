"""Position-only demonstrations: CSV files ``time,x,y`` or ``time,x,y,z``."""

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
from motionpatterns.io._gaps import find_gaps, native_period
from motionpatterns.io.format import hand_position, position_trial, validate_trial

#: the accepted headers of a position CSV
POSITION_HEADERS = ((dims.TIME, "x", "y"), (dims.TIME, "x", "y", "z"))


def _check_header(path: Path, header: list[str]) -> tuple[str, ...]:
    if len(header) not in (3, 4):
        raise InputError(
            f"wrong number of columns: {len(header)} ({','.join(header)}); "
            "expected time,x,y or time,x,y,z",
            path=path,
            line=1,
        )
    expected = POSITION_HEADERS[len(header) - 3]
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
        CSV with header exactly ``time,x,y`` or ``time,x,y,z``; time in seconds,
        positions in any length unit. Empty cells are dropped samples.
    task : str, optional
        Defaults to the name of the file's folder.
    subject : str, optional
        Defaults to ``"unknown"``.
    trial_id : str, optional
        Defaults to the file name without its suffix.
    units : str
        Unit of the positions, stored in the ``units`` attribute.
    max_gap_s : float
        Longest run of dropped samples that is filled by linear interpolation
        (flagged in ``position_filled``); a longer one is an error.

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
    expected = _check_header(path, read_header(path))
    df = read_numeric_csv(path, expected)
    return _position_dataset(
        df,
        path,
        task=task if task is not None else (path.parent.name or path.resolve().parent.name),
        subject=subject if subject is not None else "unknown",
        trial_id=trial_id if trial_id is not None else path.stem,
        units=units,
        max_gap_s=max_gap_s,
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
    t = df[dims.TIME].to_numpy()
    axes = [c for c in df.columns if c != dims.TIME]
    values = df[axes].to_numpy(dtype=float)
    valid = np.isfinite(values)
    period = native_period(t) if t.size > 1 else math.inf
    filled_values = values.copy()
    gaps_report = []
    for j, c in enumerate(axes):
        gaps = find_gaps(
            t,
            valid[:, j],
            period=period,
            max_gap_s=max_gap_s,
            t_start=float(t[0]),
            t_end=float(t[-1]),
            path=path,
            column=c,
        )
        gaps_report += [{"column": c, "start": g.start, "end": g.end} for g in gaps]
        if not valid[:, j].all():
            filled_values[:, j] = np.interp(t, t[valid[:, j]], values[valid[:, j], j])
    ds = position_trial(
        t,
        filled_values,
        task=str(task),
        subject=str(subject),
        trial_id=str(trial_id),
        units=units,
        source=str(path),
    )
    ds[dims.POSITION + dims.FILLED_SUFFIX] = xr.DataArray(
        ~valid.all(axis=1),
        dims=(dims.TIME,),
        attrs={"long_name": "position interpolated across dropped samples"},
    )
    ds[dims.POSITION].attrs["native_rate_hz"] = 1.0 / period if math.isfinite(period) else 0.0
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
    df = pd.DataFrame(hp.values, columns=axes)
    df.insert(0, dims.TIME, np.asarray(ds[dims.TIME].values, dtype=float))
    write_numeric_csv(df, path)
    return path
