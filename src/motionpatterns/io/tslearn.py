"""Conversion to and from tslearn's time-series arrays ``(n_ts, sz, d)``.

tslearn stores series of different lengths NaN-padded at the end to a common
``sz``; the conversions follow that convention.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import hand_position, position_trial, recorded_axes


def from_tslearn(
    X: np.ndarray,
    rate_hz: float | None = None,
    time: np.ndarray | None = None,
    *,
    task: str = "unknown",
    subject: str = "unknown",
    trial_ids: Sequence[str] | None = None,
    units: str = "",
) -> list[xr.Dataset]:
    """Position-only trials from a tslearn array.

    Parameters
    ----------
    X : array_like
        (n_ts, sz, d) with d in {1, 2, 3} (d = 1: a path along one axis, held
        in the plane, :func:`motionpatterns.io.format.position_trial`). Trailing
        rows that are all NaN are padding and are removed; any other NaN is an
        error.
    rate_hz : float, optional
        Sampling rate: ``time = arange(sz) / rate_hz``.
    time : array_like, optional
        (sz,) strictly increasing times in seconds, shared by all series. Give
        ``rate_hz`` or ``time``, not both; with neither, time is the sample index.
    task, subject : str
        Attributes of every trial.
    trial_ids : sequence of str, optional
        One per series; defaults to ``"0"``, ``"1"``, ...
    units : str
        Unit of the positions.

    Returns
    -------
    list of xarray.Dataset
        One position-only trial per series.
    """
    try:
        X = np.asarray(X, dtype=float)
    except (TypeError, ValueError) as e:
        raise InputError(f"not a numeric array ({e})", field="X") from None
    if X.ndim != 3:
        raise InputError(f"must have shape (n_ts, sz, d), got ndim {X.ndim}", field="X")
    n_ts, sz, d = X.shape
    if d not in (1, 2, 3):
        raise InputError(f"last dimension d must be 1, 2 or 3, got {d}", field="X")
    if rate_hz is not None and time is not None:
        raise InputError("give rate_hz or time, not both", field="time")
    if time is not None:
        t = np.asarray(time, dtype=float)
        if t.shape != (sz,):
            raise InputError(f"must have shape ({sz},), got {t.shape}", field="time")
        if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
            raise InputError("must be finite and strictly increasing", field="time")
    elif rate_hz is not None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise InputError(f"must be a positive number, got {rate_hz!r}", field="rate_hz")
        t = np.arange(sz) / float(rate_hz)
    else:
        t = np.arange(sz, dtype=float)
    if trial_ids is not None and len(trial_ids) != n_ts:
        raise InputError(f"has {len(trial_ids)} ids for {n_ts} series", field="trial_ids")
    out = []
    for i in range(n_ts):
        x = X[i]
        present = ~np.isnan(x).all(axis=1)
        if not present.any():
            raise InputError(f"series {i} is empty (all NaN)", field="X")
        m = int(np.flatnonzero(present)[-1]) + 1
        bad = np.argwhere(~np.isfinite(x[:m]))
        if bad.size:
            k, a = bad[0]
            raise InputError(
                f"series {i} has a missing or infinite value at sample {k}, axis {a} "
                "(only trailing all-NaN rows are padding)",
                field="X",
            )
        ds = position_trial(
            t[:m],
            x[:m],
            task=task,
            subject=subject,
            trial_id=str(trial_ids[i]) if trial_ids is not None else str(i),
            units=units,
        )
        if rate_hz is not None:
            ds.attrs["rate_hz"] = float(rate_hz)
        out.append(ds)
    return out


def to_tslearn(trials: Sequence[xr.Dataset], variable: str | None = None) -> np.ndarray:
    """A tslearn array (n_ts, sz, d) from trials, NaN-padded to the longest.

    Parameters
    ----------
    trials : sequence of xarray.Dataset
        Trials; all must give the same number of channels d.
    variable : str, optional
        The variable to export (dims ``time`` first; the other dims are flattened
        into d). Defaults to the hand position
        (:func:`motionpatterns.io.format.hand_position`).

    Returns
    -------
    numpy.ndarray
        float64, shape (n_ts, max length, d).
    """
    trials = list(trials)
    if not trials:
        raise InputError("no trials", field="trials")
    arrays = []
    for ds in trials:
        src = ds.attrs.get("source")
        if variable is None:
            da = hand_position(ds)
            if recorded_axes(ds) == 1:  # a path along one axis, exported with it alone
                da = da.isel({dims.AXIS: [0]})
        elif variable not in ds.data_vars:
            raise InputError("no such variable in trial", path=src, field=variable)
        else:
            da = ds[variable]
        if dims.TIME not in da.dims:
            raise InputError("has no time dimension", path=src, field=str(da.name))
        da = da.transpose(dims.TIME, ...)
        arrays.append(np.asarray(da.values, dtype=float).reshape(da.sizes[dims.TIME], -1))
    d = {a.shape[1] for a in arrays}
    if len(d) != 1:
        raise InputError(f"trials have different numbers of channels {sorted(d)}", field="trials")
    sz = max(a.shape[0] for a in arrays)
    out = np.full((len(arrays), sz, d.pop()), np.nan)
    for i, a in enumerate(arrays):
        out[i, : a.shape[0]] = a
    return out
