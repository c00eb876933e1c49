"""The generalized trajectory of a task over its demonstrations (paper Fig. 9)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.plotting._common import (
    HandPath,
    TrialsLike,
    common_units,
    hand_paths,
    new_figure,
)
from motionpatterns.plotting.style import (
    BAND_COLOR,
    DEMO_COLOR,
    MEAN_COLOR,
    label,
    pretty,
    styled,
)

View = tuple[str, str]


def _curve(da: xr.DataArray, what: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(ntime values, positions (n, axis))`` of a curve DataArray."""
    if dims.AXIS not in da.dims or da.ndim != 2:
        raise InputError(f"{what} needs dims (ntime, axis), got {da.dims}", field=what)
    tdim = next(d for d in da.dims if d != dims.AXIS)
    da = da.transpose(tdim, dims.AXIS)
    if tdim in da.coords and np.issubdtype(da[tdim].dtype, np.number):
        t = np.asarray(da[tdim].values, dtype=float)
    else:
        t = np.linspace(0.0, 1.0, da.sizes[tdim])
    return t, np.asarray(da.values, dtype=float)


def _matching(mean: xr.DataArray, other: xr.DataArray | None, what: str) -> xr.DataArray | None:
    if other is None:
        return None
    if set(other.dims) != set(mean.dims) or other.sizes != mean.sizes:
        raise InputError(
            f"{what} has sizes {dict(other.sizes)}, the mean {dict(mean.sizes)}", field=what
        )
    return other.transpose(*mean.dims)


def _hull(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Convex hull of 2-D points (monotone chain), counter-clockwise."""
    pts = np.unique(points, axis=0)
    if len(pts) <= 2:
        return pts

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[np.ndarray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def band_polygons(low: NDArray[np.float64], high: NDArray[np.float64]) -> list[NDArray]:
    """Polygons whose union is the band swept by the boxes ``[low_i, high_i]`` in 2-D.

    Parameters
    ----------
    low, high : ndarray, shape (n, 2)
        Corners of the credible box at each sample.

    Returns
    -------
    list of ndarray
        The convex hull of each pair of consecutive boxes (one box alone for
        ``n == 1``); samples with a NaN are skipped.
    """
    lo = np.minimum(low, high)
    hi = np.maximum(low, high)
    ok = np.all(np.isfinite(lo) & np.isfinite(hi), axis=1)
    corners = np.stack(
        [lo, np.column_stack([lo[:, 0], hi[:, 1]]), hi, np.column_stack([hi[:, 0], lo[:, 1]])],
        axis=1,
    )
    if len(lo) == 1:
        return [corners[0]] if ok[0] else []
    polys = []
    for i in range(len(lo) - 1):
        if ok[i] and ok[i + 1]:
            polys.append(_hull(np.concatenate([corners[i], corners[i + 1]])))
    return polys


def _points_xy(points: pd.DataFrame | xr.DataArray, view: View) -> NDArray[np.float64] | None:
    if isinstance(points, pd.DataFrame):
        if not set(view) <= set(points.columns):
            return None
        return points[list(view)].to_numpy(dtype=float)
    if dims.AXIS not in points.dims:
        raise InputError(f"feature points need an '{dims.AXIS}' dimension, got {points.dims}")
    axes = [str(a) for a in points[dims.AXIS].values]
    if not set(view) <= set(axes):
        return None
    da = points.sel({dims.AXIS: list(view)}).transpose(..., dims.AXIS)
    return np.asarray(da.values, dtype=float).reshape(-1, 2)


def _title(what: str, task: str | None, mean: xr.DataArray) -> str:
    task = task if task is not None else mean.attrs.get("task")
    return f"{pretty(str(task))}: {what[0].lower()}{what[1:]}" if task else what


def _band_label(low: xr.DataArray | None) -> str:
    if low is not None and "credible_mass" in low.attrs:
        return f"{100 * float(low.attrs['credible_mass']):.0f}% credible band"
    return "credible band"


@styled
def plot_generalized(
    trials_xy: TrialsLike | None,
    mean: xr.DataArray,
    band_low: xr.DataArray | None = None,
    band_high: xr.DataArray | None = None,
    *,
    views: Sequence[View] = (("x", "y"), ("x", "z")),
    feature_points: pd.DataFrame | xr.DataArray | None = None,
    units: str | None = None,
    task: str | None = None,
    title: str | None = None,
) -> Figure:
    """The generalized trajectory over the demonstrations, in 2-D views (Fig. 9).

    Parameters
    ----------
    trials_xy : Dataset, DataArray or sequence of them, optional
        The demonstrations: trial Datasets, an aligned Dataset or DataArray with a
        ``trial`` dimension, or position DataArrays ``(time, axis)``.
    mean : xarray.DataArray
        The generalized trajectory, dims ``(ntime, axis)``.
    band_low, band_high : xarray.DataArray, optional
        Lower and upper credible bounds, same dims as ``mean``; drawn in each view
        as the region swept by the credible box of each normalised time.
    views : sequence of (str, str)
        Pairs of axis names, one panel each; views naming an axis the mean lacks
        are left out.
    feature_points : pandas.DataFrame or xarray.DataArray, optional
        Feature points to overlay (e.g. :func:`~motionpatterns.features.relevant_points`,
        columns per axis, or a DataArray with an ``axis`` dimension).
    units : str, optional
        Length units; default the mean's ``units`` attribute, else the trials'.
    task : str, optional
        Task named in the default title; default the mean's ``task`` attribute.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per view, equal scales, one legend.
    """
    _curve(mean, "mean")
    low = _matching(mean, band_low, "band_low")
    high = _matching(mean, band_high, "band_high")
    if (low is None) != (high is None):
        raise InputError("give both band_low and band_high, or neither", field="band_low")
    tdim = next(d for d in mean.dims if d != dims.AXIS)
    mean = mean.transpose(tdim, dims.AXIS)
    axes = [str(a) for a in mean[dims.AXIS].values]
    shown = [tuple(v) for v in views if set(v) <= set(axes)]
    if not shown:
        raise InputError(f"no view of {list(views)} fits the mean's axes {axes}", field="views")
    paths = hand_paths(trials_xy)
    if units is None:
        units = str(mean.attrs.get("units", "")) or common_units(paths)
    fig = new_figure(5.2 * len(shown) + 1.8, 5.0)
    axs = fig.subplots(1, len(shown), squeeze=False)[0]
    for ax, (a, b) in zip(axs, shown, strict=True):
        _draw_view(ax, paths, mean, low, high, feature_points, (a, b))
        ax.set_xlabel(label(a, units))
        ax.set_ylabel(label(b, units))
        ax.set_title(f"{a}-{b} view")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3, lw=0.5)
    handles: list[Line2D | Patch] = []
    if paths:
        handles.append(
            Line2D([], [], color=DEMO_COLOR, lw=0.9, label=f"demonstrations ({len(paths)})")
        )
    if low is not None:
        handles.append(Patch(facecolor=BAND_COLOR, label=_band_label(band_low)))
    handles.append(Line2D([], [], color=MEAN_COLOR, lw=2.2, label="generalized trajectory"))
    handles.append(Line2D([], [], ls="", marker="o", color="#2ca02c", mec="k", label="start"))
    if feature_points is not None:
        handles.append(Line2D([], [], ls="", marker=".", color="#d62728", label="feature points"))
    fig.legend(handles=handles, loc="outside right upper")
    fig.suptitle(title or _title("Generalized trajectory", task, mean))
    return fig


def _draw_view(
    ax: Axes,
    paths: list[HandPath],
    mean: xr.DataArray,
    low: xr.DataArray | None,
    high: xr.DataArray | None,
    feature_points: pd.DataFrame | xr.DataArray | None,
    view: View,
) -> None:
    sel = {dims.AXIS: list(view)}
    for p in paths:
        if set(view) <= set(p.axes):
            ax.plot(*p.values(view).T, color=DEMO_COLOR, lw=0.8, alpha=0.9, zorder=2.5)
    if low is not None and high is not None:
        polys = band_polygons(
            np.asarray(low.sel(sel).values, dtype=float), np.asarray(high.sel(sel).values, float)
        )
        ax.add_collection(
            PolyCollection(polys, facecolors=BAND_COLOR, edgecolors=BAND_COLOR, lw=0.3, zorder=1.5)
        )
    m = np.asarray(mean.sel(sel).values, dtype=float)
    if feature_points is not None:
        pts = _points_xy(feature_points, view)
        if pts is not None:
            ax.scatter(*pts.T, s=6, color="#d62728", alpha=0.6, zorder=3, edgecolors="none")  # type: ignore[misc]
    ax.plot(*m.T, color=MEAN_COLOR, lw=2.2, zorder=4)
    ax.plot(*m[0], ls="", marker="o", color="#2ca02c", mec="k", zorder=5)
    ax.autoscale_view()


@styled
def plot_generalized_time(
    mean: xr.DataArray,
    low: xr.DataArray | None = None,
    high: xr.DataArray | None = None,
    trials: TrialsLike | None = None,
    *,
    units: str | None = None,
    task: str | None = None,
    title: str | None = None,
) -> Figure:
    """Each axis of the generalized trajectory against normalised time, with its band.

    Parameters
    ----------
    mean : xarray.DataArray
        Dims ``(ntime, axis)``; the ``ntime`` coordinate (else ``0 .. 1``) is the
        horizontal axis.
    low, high : xarray.DataArray, optional
        Credible bounds, same dims as ``mean``, filled between.
    trials : Dataset, DataArray or sequence of them, optional
        Demonstrations drawn in grey: aligned data (``ntime`` dimension, drawn
        against it) or trials in seconds (rescaled onto ``[0, 1]``).
    units : str, optional
        Length units; default the mean's ``units`` attribute, else the trials'.
    task : str, optional
        Task named in the default title; default the mean's ``task`` attribute.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per Cartesian axis, sharing the normalised-time axis.
    """
    t, m = _curve(mean, "mean")
    low = _matching(mean, low, "low")
    high = _matching(mean, high, "high")
    if (low is None) != (high is None):
        raise InputError("give both low and high, or neither", field="low")
    tdim = next(d for d in mean.dims if d != dims.AXIS)
    axes = [str(a) for a in mean.transpose(tdim, dims.AXIS)[dims.AXIS].values]
    paths = hand_paths(trials)
    if units is None:
        units = str(mean.attrs.get("units", "")) or common_units(paths)
    fig = new_figure(9.0, 2.2 * len(axes) + 1.0)
    axs = fig.subplots(len(axes), 1, sharex=True, squeeze=False)[:, 0]
    for k, (ax, a) in enumerate(zip(axs, axes, strict=True)):
        for p in paths:
            if a in p.axes:
                ax.plot(
                    p.normalised_time(), p.values([a])[:, 0], color=DEMO_COLOR, lw=0.8, zorder=2.5
                )
        if low is not None and high is not None:
            lo = np.asarray(low.transpose(tdim, dims.AXIS).values[:, k], dtype=float)
            hi = np.asarray(high.transpose(tdim, dims.AXIS).values[:, k], dtype=float)
            ax.fill_between(t, lo, hi, color=BAND_COLOR, lw=0, zorder=1.5)
        ax.plot(t, m[:, k], color=MEAN_COLOR, lw=2.0, zorder=3)
        ax.set_ylabel(label(a, units))
        ax.grid(alpha=0.3, lw=0.5)
    axs[-1].set_xlabel("normalised time")
    axs[-1].set_xlim(float(np.nanmin(t)), float(np.nanmax(t)))
    handles: list[Line2D | Patch] = []
    if paths:
        handles.append(
            Line2D([], [], color=DEMO_COLOR, lw=0.9, label=f"demonstrations ({len(paths)})")
        )
    if low is not None:
        handles.append(Patch(facecolor=BAND_COLOR, label=_band_label(low)))
    handles.append(Line2D([], [], color=MEAN_COLOR, lw=2.0, label="generalized trajectory"))
    fig.legend(handles=handles, loc="outside right upper")
    fig.suptitle(title or _title("Generalized trajectory against normalised time", task, mean))
    return fig


__all__ = ["band_polygons", "plot_generalized", "plot_generalized_time"]
