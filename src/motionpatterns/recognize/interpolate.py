"""Generalized trajectory as a space curve through the relevant feature points (Fig. 10).

The alternative to the piecewise regression of section III-E: the relevant feature
points of a task, ordered by normalised time, are interpolated (or smoothed) by a
parametric cubic spline of the cumulative chord length (:func:`scipy.interpolate.splprep`)
and the curve is resampled at equal steps of its own arc length.

Since the relevant points come from several trials, :func:`generalized_from_points`
first averages them per normalised-time bin and, by default, fits a smoothing spline
whose tolerance is the standard error of those bin means.

The curve is a :class:`xarray.DataArray` with dims ``("arclength", "axis")``, coordinate
``arclength`` (0 to the curve length, in length units) and coordinate ``ntime`` over
``arclength`` (normalised time, interpolated along the chord-length parameter).
:func:`curve_to_position_trial` turns it into a position-only trial whose ``time`` is
the normalised time, for :func:`motionpatterns.io.positions.write_position_csv`
(``time,x,y[,z]``) and :func:`motionpatterns.io.netcdf.save_trial`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import pandas as pd
import xarray as xr
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import splev, splprep

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import position_trial

#: dimension and coordinate of the curve samples
ARCLENGTH = "arclength"
#: samples per output step used to measure the arc length of the spline
_OVERSAMPLE = 20


def _chord_parameter(p: NDArray[np.float64]) -> NDArray[np.float64]:
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    u = np.concatenate([[0.0], np.cumsum(seg)])
    return u / u[-1]


def arclength_curve(
    points: ArrayLike,
    n_out: int = 200,
    smoothing: float | None = None,
    *,
    ntime: ArrayLike | None = None,
    axes: Sequence[str] | None = None,
    units: str = "",
) -> xr.DataArray:
    """Spline through ordered points, resampled at equal arc-length steps.

    Parameters
    ----------
    points : array_like, shape (n, d)
        Points ordered by normalised time, ``d`` 2 or 3; at least 2 distinct
        points. Rows with NaN and repeats of the previous point are dropped.
    n_out : int
        Number of output samples (>= 2), equally spaced in arc length.
    smoothing : float, optional
        Root-mean-square distance allowed between the points and the curve, in
        length units (the spline's ``s = n * smoothing**2``). None or 0: the curve
        passes through every point.
    ntime : array_like, shape (n,), optional
        Normalised time of each point, non-decreasing; default evenly spaced in
        [0, 1].
    axes : sequence of str, optional
        Axis names; default ``x, y[, z]``.
    units : str
        Length unit, stored in the ``units`` attribute.

    Returns
    -------
    xarray.DataArray
        Dims ``("arclength", "axis")``; coordinates ``arclength`` (0 to the curve's
        length), ``axis`` and ``ntime`` (arclength,); attributes ``units``,
        ``length``, ``smoothing`` and ``n_points``.

    Raises
    ------
    InputError
        Bad shapes, fewer than 2 distinct points, decreasing ``ntime``, ``n_out < 2``
        or a negative ``smoothing``.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise InputError(f"points must have shape (n, 2) or (n, 3), got {p.shape}", field="points")
    n_out = int(n_out)
    if n_out < 2:
        raise InputError(f"must be >= 2, got {n_out}", field="n_out")
    if smoothing is not None and not (np.isfinite(smoothing) and smoothing >= 0):
        raise InputError(
            f"must be None or a finite number >= 0, got {smoothing!r}", field="smoothing"
        )
    if ntime is None:
        t = np.linspace(0.0, 1.0, p.shape[0]) if p.shape[0] > 1 else np.zeros(p.shape[0])
    else:
        t = np.asarray(ntime, dtype=float).reshape(-1)
        if t.shape != (p.shape[0],):
            raise InputError(f"{t.size} times for {p.shape[0]} points", field="ntime")
    ok = np.all(np.isfinite(p), axis=1) & np.isfinite(t)
    p, t = p[ok], t[ok]
    if t.size > 1 and np.any(np.diff(t) < 0):
        raise InputError("points must be ordered by normalised time", field="ntime")
    if p.shape[0]:
        keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 0])
        p, t = p[keep], t[keep]
    if p.shape[0] < 2:
        raise InputError("needs at least 2 distinct finite points", field="points")
    ndim = p.shape[1]
    axes = tuple(axes) if axes is not None else dims.AXES_3D[:ndim]
    if len(axes) != ndim:
        raise InputError(f"{len(axes)} axis names for {ndim} columns", field="axes")
    u = _chord_parameter(p)
    k = min(3, p.shape[0] - 1)
    s = 0.0 if not smoothing else p.shape[0] * float(smoothing) ** 2
    tck, _ = splprep(list(p.T), u=u, k=k, s=s)
    # arc length of the spline on a fine grid of the parameter, then equal steps of it
    fine_u = np.linspace(0.0, 1.0, _OVERSAMPLE * max(n_out, p.shape[0]) + 1)
    fine = np.column_stack(splev(fine_u, tck))  # type: ignore[call-overload]  # splprep's tck
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(fine, axis=0), axis=1))])
    length = float(cum[-1])
    arc = np.linspace(0.0, length, n_out)
    u_out = np.interp(arc, cum, fine_u)
    out = np.column_stack(splev(u_out, tck))  # type: ignore[call-overload]
    t_out = np.interp(u_out, u, t)
    return xr.DataArray(
        out,
        dims=(ARCLENGTH, dims.AXIS),
        coords={
            ARCLENGTH: (ARCLENGTH, arc, {"units": units, "long_name": "arc length"}),
            dims.AXIS: list(axes),
            dims.NTIME: (ARCLENGTH, t_out, {"units": "1", "long_name": "normalised time"}),
        },
        name="generalized_position",
        attrs={
            "units": units,
            "long_name": "generalized trajectory (spline of the relevant feature points)",
            "length": length,
            "smoothing": float(smoothing) if smoothing else 0.0,
            "n_points": int(p.shape[0]),
        },
    )


def bin_points(
    relevant: pd.DataFrame,
    *,
    n_bins: int = 50,
    kind: str | None = dims.DIRECTION,
    axes: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Mean relevant feature point per normalised-time bin.

    Parameters
    ----------
    relevant : pandas.DataFrame
        :func:`motionpatterns.features.relevance.relevant_points` (columns
        ``trial``, ``step``, ``kind``, axes, ``ntime``).
    n_bins : int
        Equal bins of normalised time on [0, 1].
    kind : str or None
        Feature set whose points are used (``"direction"`` by default); None: the
        points of every kind, each step counted once.
    axes : sequence of str, optional
        Axis columns; default the present ones of ``x, y, z``.

    Returns
    -------
    pandas.DataFrame
        One row per non-empty bin, in time order: ``bin``, axes (mean position),
        ``ntime`` (mean), ``count`` and ``sem`` (root-mean-square distance of the
        bin's points to their mean divided by the square root of the count).
    """
    if int(n_bins) < 1:
        raise InputError(f"must be >= 1, got {n_bins}", field="n_bins")
    n_bins = int(n_bins)
    axes = list(axes) if axes is not None else [a for a in dims.AXES_3D if a in relevant.columns]
    need = [*axes, dims.NTIME]
    missing = [c for c in need if c not in relevant.columns]
    if len(axes) < 2 or missing:
        raise InputError(f"relevant points need columns x, y[, z] and ntime; missing {missing}")
    df = relevant
    if kind is not None and "kind" in df.columns:
        df = df[df["kind"] == kind]
    if {"trial", "step"} <= set(df.columns):
        df = df.drop_duplicates(["trial", "step"])
    df = df[np.all(np.isfinite(df[need].to_numpy(dtype=float)), axis=1)]
    if df.empty:
        raise InputError("no relevant feature point to interpolate", field="relevant")
    nt = np.clip(df[dims.NTIME].to_numpy(dtype=float), 0.0, 1.0)
    b = np.minimum((nt * n_bins).astype(int), n_bins - 1)
    work = df[axes].astype(float).assign(ntime=nt, bin=b)
    g = work.groupby("bin", sort=True)
    means = g[[*axes, dims.NTIME]].mean()
    count = g.size()
    centred = work[axes].to_numpy() - means.loc[work["bin"], axes].to_numpy()
    sq = pd.Series((centred**2).sum(axis=1), index=work.index).groupby(work["bin"]).mean()
    out = means.assign(count=count, sem=np.sqrt(sq / count)).reset_index()
    return out[["bin", *axes, dims.NTIME, "count", "sem"]]


def generalized_from_points(
    relevant: pd.DataFrame,
    *,
    n_bins: int = 50,
    n_out: int = 200,
    smoothing: float | Literal["auto"] | None = "auto",
    kind: str | None = dims.DIRECTION,
    units: str = "",
) -> xr.DataArray:
    """Generalized trajectory of a task from its relevant feature points.

    Parameters
    ----------
    relevant : pandas.DataFrame
        :func:`motionpatterns.features.relevance.relevant_points` of the task's trials.
    n_bins : int
        Normalised-time bins over which the points are averaged (:func:`bin_points`).
    n_out : int
        Output samples of the curve.
    smoothing : float, "auto" or None
        As in :func:`arclength_curve`; ``"auto"``: the root-mean-square standard
        error of the bin means (0 when no bin has two points).
    kind : str or None
        Feature set of the points (see :func:`bin_points`).
    units : str
        Length unit of the positions.

    Returns
    -------
    xarray.DataArray
        :func:`arclength_curve` of the bin means, with their normalised times.
    """
    binned = bin_points(relevant, n_bins=n_bins, kind=kind)
    axes = [a for a in dims.AXES_3D if a in binned.columns]
    if smoothing == "auto":
        smoothing = float(np.sqrt(np.mean(binned["sem"].to_numpy() ** 2)))
    elif isinstance(smoothing, str):
        raise InputError(f"must be a number, 'auto' or None, got {smoothing!r}", field="smoothing")
    return arclength_curve(
        binned[axes].to_numpy(),
        n_out=n_out,
        smoothing=smoothing,
        ntime=binned[dims.NTIME].to_numpy(),
        axes=axes,
        units=units,
    )


def curve_to_position_trial(
    curve: xr.DataArray,
    *,
    task: str = "generalized",
    subject: str = "generalized",
    trial_id: str = "generalized",
) -> xr.Dataset:
    """A position-only trial of a curve, with the normalised time as ``time``.

    Parameters
    ----------
    curve : xarray.DataArray
        Output of :func:`arclength_curve` or :func:`generalized_from_points`.
    task, subject, trial_id : str
        Trial attributes.

    Returns
    -------
    xarray.Dataset
        :func:`motionpatterns.io.format.position_trial`; ``time`` holds the
        normalised time (so a CSV export reads ``time,x,y[,z]`` with time in
        [0, 1]); attribute ``time_meaning = "normalised time"``.

    Raises
    ------
    InputError
        A curve without ``ntime`` coordinate or whose normalised time is not
        strictly increasing.
    """
    if dims.NTIME not in curve.coords or ARCLENGTH not in curve.dims:
        raise InputError("curve needs an 'arclength' dim and an 'ntime' coordinate")
    c = curve.transpose(ARCLENGTH, dims.AXIS)
    t = np.asarray(c[dims.NTIME].values, dtype=float)
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise InputError("normalised time of the curve is not strictly increasing", field="ntime")
    ds = position_trial(
        t,
        c.values,
        task=task,
        subject=subject,
        trial_id=trial_id,
        units=str(curve.attrs.get("units", "")),
    )
    ds.attrs["time_meaning"] = "normalised time"
    ds[dims.TIME].attrs = {"units": "1", "long_name": "normalised time"}
    return ds
