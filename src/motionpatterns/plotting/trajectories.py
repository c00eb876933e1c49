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
from motionpatterns.plotting.style import label, listed_colors, pretty, styled

#: colours of the start, end and object-start markers
START_COLOR = "#2ca02c"
END_COLOR = "#d62728"
OBJECT_COLOR = "#ffbf00"
#: colour map of trials coloured by their order
TRIAL_CMAP = "viridis"
_GROUP_PALETTE = listed_colors("Dark2")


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
        values = obj.transpose(dims.TIME, dims.AXIS).values
        ok = np.all(np.isfinite(values), axis=1)
        if ok.any():
            out.append(np.asarray(values[np.argmax(ok)], dtype=float))
    return out


def _subjects(trials: TrialsLike, n_paths: int) -> list[str] | None:
    """The subject of each hand path, when every trial names one (else None)."""
    items = [trials] if isinstance(trials, xr.Dataset | xr.DataArray) else list(trials)
    if len(items) != n_paths or not all("subject" in t.attrs for t in items):
        return None
    return [str(t.attrs["subject"]) for t in items]


#: most groups given one legend entry each; more are coloured by trial order
MAX_GROUPS = 8


def _path_colors(
    subjects: list[str] | None, n: int
) -> tuple[list[str], list[tuple[str, str, int]] | None]:
    """A colour per path and legend groups ``(name, colour, count)``; None: a colour bar."""
    if subjects is not None and 1 < len(set(subjects)) <= MAX_GROUPS:
        order = list(dict.fromkeys(subjects))
        palette = {s: _GROUP_PALETTE[k % len(_GROUP_PALETTE)] for k, s in enumerate(order)}
        groups = [(f"subject {s}", palette[s], subjects.count(s)) for s in order]
        return [palette[s] for s in subjects], groups
    cmap = _trial_cmap()
    values = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(n)
    return [mpl.colors.to_hex(cmap(v)) for v in values], None


def _trial_cmap() -> mpl.colors.Colormap:
    """:data:`TRIAL_CMAP` without its lightest tenth (pale on white)."""
    base = mpl.colormaps[TRIAL_CMAP]
    return mpl.colors.ListedColormap(base(np.linspace(0.0, 0.9, 256)), name="trials")


@styled
def plot_trajectories_3d(trials: TrialsLike, *, title: str | None = None) -> Figure:
    """Raw hand trajectories of a set of trials, one line per trial (paper Fig. 5).

    Lines are coloured by subject (one legend entry per subject) when every trial
    names its ``subject`` and there are 2 to :data:`MAX_GROUPS` of them, else by
    trial order with a colour bar: the legend never lists trials one by one.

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
    fig = new_figure(8.5, 6.5 if three_d else 5.5)
    ax: Any = fig.add_subplot(projection="3d" if three_d else None)  # Axes or Axes3D
    shown = axes[:3] if three_d else axes[:2]
    colors, groups = _path_colors(_subjects(trials, len(paths)), len(paths))
    everything = []
    for k, p in enumerate(paths):
        v = p.values(shown)
        everything.append(v)
        ax.plot(*v.T, color=colors[k], lw=1.1, alpha=0.85)
    ok = [v[np.all(np.isfinite(v), axis=1)] for v in everything]
    starts = np.array([v[0] for v in ok if len(v)])
    ends = np.array([v[-1] for v in ok if len(v)])
    extra: dict[str, Any] = {"depthshade": False} if three_d else {}
    marks: dict[str, Any] = {"s": 28, "edgecolor": "k", "linewidths": 0.6, **extra}
    ax.scatter(*starts.T, marker="o", c=START_COLOR, **marks)
    ax.scatter(*ends.T, marker="s", c=END_COLOR, **marks)
    objects = _object_start(trials)
    handles: list[Line2D] = [
        Line2D([], [], color=c, lw=1.6, label=f"{name} ({n})") for name, c, n in groups or ()
    ]
    if groups is None:
        handles.append(
            Line2D([], [], color=_trial_cmap()(0.5), lw=1.6, label=f"trials ({len(paths)})")
        )
    handles += [
        Line2D([], [], ls="", marker="o", mfc=START_COLOR, mec="k", label="start"),
        Line2D([], [], ls="", marker="s", mfc=END_COLOR, mec="k", label="end"),
    ]
    if objects:
        obj = np.array(objects)[:, : len(shown)]
        ax.scatter(*obj.T, marker="^", c=OBJECT_COLOR, **{**marks, "s": 50})
        everything.append(obj)
        handles.append(
            Line2D([], [], ls="", marker="^", mfc=OBJECT_COLOR, mec="k", label="object start")
        )
    set_3d_labels(ax, shown, units)
    equal_aspect(ax, np.concatenate(everything))
    if not title:
        tasks = _tasks_title(trials)
        title = (
            f"Hand trajectories: {tasks} ({len(paths)} trials)" if tasks else "Hand trajectories"
        )
    ax.set_title(title)
    if groups is None and len(paths) > 1:
        sm = mpl.cm.ScalarMappable(mpl.colors.Normalize(1, len(paths)), _trial_cmap())
        cb = fig.colorbar(sm, ax=ax, shrink=0.6, pad=0.1)
        cb.set_label("trial number (in the order given)")
    fig.legend(handles=handles, loc="outside right upper")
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


#: most feature points drawn behind the curve of :func:`plot_arclength_interpolation`
MAX_POINTS = 800
#: drawing order: markers below the curve
POINTS_ZORDER = 1.0
CURVE_ZORDER = 3.0
POINTS_COLOR = "#6b6b6b"


def _thin(pts: NDArray[np.float64], most: int) -> NDArray[np.float64]:
    """At most ``most`` rows of ``pts``, evenly spread over their order."""
    if len(pts) <= most:
        return pts
    return pts[np.unique(np.linspace(0, len(pts) - 1, most).round().astype(int))]


@styled
def plot_arclength_interpolation(
    points: pd.DataFrame | xr.DataArray | ArrayLike,
    curve: xr.DataArray | ArrayLike,
    *,
    units: str | None = None,
    task: str | None = None,
    max_points: int = MAX_POINTS,
    title: str | None = None,
) -> Figure:
    """Feature points and a space curve through them, coloured by arc length (Fig. 10).

    The curve is drawn above the points (``zorder``; on 3-D axes matplotlib's
    depth ordering is turned off so that it holds), the points small, grey and
    translucent, and at most ``max_points`` of them (evenly spread over their order).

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
    task : str, optional
        Task named in the default title; default the curve's ``task`` attribute.
    max_points : int
        Most feature points drawn.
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
    if task is None and isinstance(curve, xr.DataArray) and "task" in curve.attrs:
        task = str(curve.attrs["task"])
    axes: Sequence[str] = c_axes
    if list(p_axes) != list(c_axes):
        raise InputError(f"points have axes {p_axes} but the curve has {c_axes}", field="axis")
    three_d = len(axes) >= 3
    fig = new_figure(8.0, 6.5 if three_d else 5.5)
    ax: Any = fig.add_subplot(projection="3d" if three_d else None)  # Axes or Axes3D
    if three_d:
        ax.computed_zorder = False
    shown = _thin(pts, max(int(max_points), 1))
    extra: dict[str, Any] = {"depthshade": False} if three_d else {}
    ax.scatter(
        *shown.T,
        s=5,
        color=POINTS_COLOR,
        alpha=0.35,
        edgecolors="none",
        zorder=POINTS_ZORDER,
        **extra,
    )
    seg = np.stack([pos[:-1], pos[1:]], axis=1)
    norm = mpl.colors.Normalize(float(np.nanmin(s)), float(np.nanmax(s)))
    cmap = mpl.colormaps["plasma"]
    kw: dict[str, Any] = {"cmap": cmap, "norm": norm, "linewidths": 3.0, "zorder": CURVE_ZORDER}
    if three_d:
        lc = Line3DCollection(seg, **kw)
        lc.set_array(0.5 * (s[:-1] + s[1:]))
        ax.add_collection3d(lc)
    else:
        lc = mpl.collections.LineCollection(list(seg), **kw)
        lc.set_array(0.5 * (s[:-1] + s[1:]))
        ax.add_collection(lc)
    set_3d_labels(ax, axes, units)
    equal_aspect(ax, np.concatenate([pos, pts]))
    cb = fig.colorbar(lc, ax=ax, shrink=0.7, pad=0.08)
    cb.set_label(label("arc length", units))
    if not title:
        title = "Arc-length interpolation of the feature points"
        if task:
            title = f"{pretty(task)}: {title[0].lower()}{title[1:]}"
    ax.set_title(title)
    what = (
        f"feature points ({len(shown)} of {len(pts)})"
        if len(shown) < len(pts)
        else ("feature points")
    )
    handles = [
        Line2D([], [], color=cmap(0.6), lw=3.0, label="interpolating curve"),
        Line2D([], [], ls="", marker="o", ms=4, color=POINTS_COLOR, alpha=0.6, label=what),
    ]
    ax.legend(handles=handles, loc="upper left")
    return fig


__all__ = ["plot_arclength_interpolation", "plot_trajectories_3d"]
