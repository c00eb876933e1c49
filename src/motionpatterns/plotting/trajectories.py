"""Raw hand trajectories (paper Fig. 5) and arc-length interpolation (Fig. 10)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d.art3d import Line3DCollection
from numpy.typing import ArrayLike, NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.plotting._common import (
    TrialsLike,
    common_units,
    equal_aspect,
    hand_paths,
    new_figure,
    set_3d_labels,
)
from motionpatterns.plotting.style import label, pretty


def _tasks_title(trials: TrialsLike) -> str:
    items = [trials] if isinstance(trials, xr.Dataset | xr.DataArray) else list(trials)
    tasks = sorted({str(t.attrs["task"]) for t in items if "task" in t.attrs})
    return ", ".join(pretty(t) for t in tasks)


def _object_start(trials: TrialsLike) -> list[NDArray[np.float64]]:
    items = [trials] if isinstance(trials, xr.Dataset) else list(trials)
    out = []
    for t in items:
        if not isinstance(t, xr.Dataset) or dims.OBJECT_POSITION not in t.data_vars:
            continue
        obj = t[dims.OBJECT_POSITION]
        if dims.TRIAL in obj.dims:
            continue
        xyz = obj.transpose(dims.TIME, dims.AXIS).values
        ok = np.all(np.isfinite(xyz), axis=1)
        if ok.any():
            out.append(np.asarray(xyz[np.argmax(ok)], dtype=float))
    return out


def plot_trajectories_3d(trials: TrialsLike, *, title: str | None = None) -> Figure:
    """Raw hand trajectories of a set of trials, one line per trial (paper Fig. 5).

    Parameters
    ----------
    trials : Dataset or sequence of Dataset (or position DataArrays)
        Trials of the recording format; the hand path of each is
        :func:`~motionpatterns.io.format.hand_position`. An aligned Dataset or a
        DataArray with a ``trial`` dimension is accepted as well.
    title : str, optional
        Figure title; default names the tasks of the trials.

    Returns
    -------
    matplotlib.figure.Figure
        One 3-D axes (a 2-D axes for 2-D position-only trials) with a line per
        trial, a start (circle) and end (square) marker per trial and, for
        trials with an object tracker, the object's start position (triangle).
    """
    paths = hand_paths(trials)
    if not paths:
        raise InputError("no trials given", field=dims.TRIAL)
    axes = paths[0].axes
    three_d = len(axes) >= 3
    units = common_units(paths)
    fig = new_figure(9.0, 6.5 if three_d else 5.5)
    ax: Any = fig.add_subplot(projection="3d" if three_d else None)  # Axes or Axes3D
    shown = axes[:3] if three_d else axes[:2]
    colors = mpl.colormaps["viridis"](np.linspace(0.0, 0.9, len(paths)))
    everything = []
    for k, p in enumerate(paths):
        v = p.values(shown)
        everything.append(v)
        ax.plot(*v.T, color=colors[k], lw=1.3, label=p.label)
    ok = [v[np.all(np.isfinite(v), axis=1)] for v in everything]
    starts = np.array([v[0] for v in ok if len(v)])
    ends = np.array([v[-1] for v in ok if len(v)])
    extra: dict[str, Any] = {"depthshade": False} if three_d else {}
    ax.scatter(*starts.T, marker="o", s=40, c="#2ca02c", edgecolor="k", label="start", **extra)
    ax.scatter(*ends.T, marker="s", s=40, c="#d62728", edgecolor="k", label="end", **extra)
    objects = _object_start(trials)
    if objects:
        obj = np.array(objects)[:, : len(shown)]
        ax.scatter(
            *obj.T, marker="^", s=70, c="#ffbf00", edgecolor="k", label="object start", **extra
        )
        everything.append(obj)
    set_3d_labels(ax, shown, units)
    equal_aspect(ax, np.concatenate(everything))
    if not title:
        tasks = _tasks_title(trials)
        title = (
            f"Hand trajectories: {tasks} ({len(paths)} trials)" if tasks else "Hand trajectories"
        )
    ax.set_title(title)
    ncol = 1 if len(paths) <= 14 else 2
    fig.legend(loc="outside right upper", fontsize="small", ncol=ncol, title="trial")
    return fig


def _points_array(points: pd.DataFrame | xr.DataArray | ArrayLike) -> tuple[np.ndarray, list[str]]:
    if isinstance(points, pd.DataFrame):
        axes = [a for a in dims.AXES_3D if a in points.columns]
        return points[axes].to_numpy(dtype=float), axes
    if isinstance(points, xr.DataArray):
        if dims.AXIS not in points.dims:
            raise InputError(f"points need an '{dims.AXIS}' dimension, got {points.dims}")
        da = points.transpose(..., dims.AXIS)
        return np.asarray(da.values, dtype=float).reshape(-1, da.sizes[dims.AXIS]), [
            str(a) for a in da[dims.AXIS].values
        ]
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise InputError(f"points must have shape (n, 2) or (n, 3), got {arr.shape}")
    return arr, list(dims.AXES_3D[: arr.shape[1]])


def _arclength(curve: xr.DataArray | ArrayLike) -> tuple[np.ndarray, np.ndarray, list[str], str]:
    """Curve positions, arc length, axis names and the units of the curve."""
    if isinstance(curve, xr.DataArray):
        if dims.AXIS not in curve.dims or curve.ndim != 2:
            raise InputError(f"curve needs dims (s, axis), got {curve.dims}")
        sdim = next(d for d in curve.dims if d != dims.AXIS)
        da = curve.transpose(sdim, dims.AXIS)
        pos = np.asarray(da.values, dtype=float)
        axes = [str(a) for a in da[dims.AXIS].values]
        units = str(curve.attrs.get("units", ""))
        if sdim in da.coords and np.issubdtype(da[sdim].dtype, np.number):
            s = np.asarray(da[sdim].values, dtype=float)
            return pos, s, axes, units
    else:
        pos, axes = _points_array(curve)
        units = ""
    seg = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(np.nan_to_num(seg))])
    return pos, s, axes, units


def plot_arclength_interpolation(
    points: pd.DataFrame | xr.DataArray | ArrayLike,
    curve: xr.DataArray | ArrayLike,
    *,
    units: str | None = None,
    title: str | None = None,
) -> Figure:
    """Feature points and a space curve through them, coloured by arc length (Fig. 10).

    Parameters
    ----------
    points : pandas.DataFrame, xarray.DataArray or array_like
        Feature points: a frame with columns ``x``, ``y`` (, ``z``) such as
        :func:`~motionpatterns.features.relevant_points`, a DataArray with an
        ``axis`` dimension, or an array ``(n, 2 or 3)``.
    curve : xarray.DataArray or array_like
        The interpolating curve, dims ``(s, axis)``; a numeric coordinate on the
        first dimension is taken as its arc length, else the arc length is
        measured along the curve.
    units : str, optional
        Length units of the axes; default the curve's ``units`` attribute.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A 3-D axes (2-D for planar data) and a colour bar of the arc length.
    """
    pts, p_axes = _points_array(points)
    pos, s, c_axes, c_units = _arclength(curve)
    units = c_units if units is None else units
    axes: Sequence[str] = c_axes
    if list(p_axes) != list(c_axes):
        raise InputError(f"points have axes {p_axes} but the curve has {c_axes}", field="axis")
    three_d = len(axes) >= 3
    fig = new_figure(8.0, 6.5 if three_d else 5.5)
    ax: Any = fig.add_subplot(projection="3d" if three_d else None)  # Axes or Axes3D
    seg = np.stack([pos[:-1], pos[1:]], axis=1)
    norm = mpl.colors.Normalize(float(np.nanmin(s)), float(np.nanmax(s)))
    cmap = mpl.colormaps["plasma"]
    if three_d:
        lc = Line3DCollection(seg, cmap=cmap, norm=norm, linewidths=2.5)
        lc.set_array(0.5 * (s[:-1] + s[1:]))
        ax.add_collection3d(lc)
    else:
        lc = mpl.collections.LineCollection(seg, cmap=cmap, norm=norm, linewidths=2.5)  # type: ignore[arg-type]
        lc.set_array(0.5 * (s[:-1] + s[1:]))
        ax.add_collection(lc)
    extra: dict[str, Any] = {"depthshade": False} if three_d else {}
    ax.scatter(
        *pts.T,
        s=28,
        facecolors="none",
        edgecolors="#1b1b1b",
        lw=0.9,
        label="feature points",
        **extra,
    )
    set_3d_labels(ax, axes, units)
    equal_aspect(ax, np.concatenate([pos, pts]))
    cb = fig.colorbar(lc, ax=ax, shrink=0.7, pad=0.08)
    cb.set_label(label("arc length", units))
    ax.set_title(title or "Interpolation of the feature points along a space curve")
    handles = [
        Line2D([], [], color=cmap(0.6), lw=2.5, label="interpolating curve"),
        Line2D([], [], ls="", marker="o", mfc="none", mec="#1b1b1b", label="feature points"),
    ]
    ax.legend(handles=handles, loc="upper left", fontsize="small")
    return fig


__all__ = ["plot_arclength_interpolation", "plot_trajectories_3d"]
