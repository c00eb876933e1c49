"""Feature points of all trials, before and after relevance selection (Figs. 7 and 8)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.features import dataset as fds
from motionpatterns.features.relevance import relevant_points, steps_frame
from motionpatterns.plotting._common import equal_aspect, new_figure, set_3d_labels
from motionpatterns.plotting.style import (
    MISSING_CLASS_LABEL,
    VERTICAL_MARKERS,
    ClassStyle,
    class_styles,
    pretty,
    styled,
)

FeaturesLike = Mapping[str, xr.Dataset] | Sequence[xr.Dataset]
RelevanceLike = pd.DataFrame | xr.Dataset | Mapping[str, xr.Dataset]


def points_frame(features_per_trial: FeaturesLike, kind: str = "direction") -> pd.DataFrame:
    """Every feature point of every trial as a frame like :func:`relevant_points`.

    Parameters
    ----------
    features_per_trial : mapping of str to xarray.Dataset, or sequence of them
        Outputs of :func:`motionpatterns.features.trial_features`.
    kind : {"direction", "orientation"}
        Feature set giving the ``feature`` column (class names; missing classes
        are named :data:`~motionpatterns.plotting.style.MISSING_CLASS_LABEL`).

    Returns
    -------
    pandas.DataFrame
        Columns ``trial``, ``step``, ``kind``, ``phase``, ``feature``, one column
        per axis, ``time`` and ``ntime``.
    """
    frames = []
    for trial, feat in fds.trial_items(features_per_trial):
        if kind not in feat.data_vars:
            raise InputError(f"features of trial {trial!r} have no '{kind}' variable", field=kind)
        frames.append(steps_frame(feat, kind, str(trial), missing=MISSING_CLASS_LABEL))
    if not frames:
        raise InputError("no trials given", field=dims.TRIAL)
    return pd.concat(frames, ignore_index=True)


def _relevant_frame(
    features_per_trial: FeaturesLike, relevance: RelevanceLike, kind: str
) -> pd.DataFrame:
    if isinstance(relevance, pd.DataFrame) and {"trial", "step"} <= set(relevance.columns):
        frame = relevance
    else:
        frame = relevant_points(features_per_trial, relevance)
    if "kind" in frame.columns:
        frame = frame[frame["kind"] == kind]
    return frame


def _vocabulary(features_per_trial: FeaturesLike, kind: str) -> list[str]:
    items = fds.trial_items(features_per_trial)
    if not items or kind not in items[0][1].data_vars:
        return []
    return list(fds.flag_meanings(items[0][1][kind]))


def _axes_of(frame: pd.DataFrame) -> list[str]:
    return [a for a in dims.AXES_3D if a in frame.columns]


def _units(features_per_trial: FeaturesLike) -> str:
    items = fds.trial_items(features_per_trial)
    if not items:
        return ""
    return str(items[0][1][fds.POINT_POSITION].attrs.get("units", ""))


def _draw(
    ax: Axes,
    frame: pd.DataFrame,
    background: pd.DataFrame | None,
    axes: list[str],
    styles: dict[str, ClassStyle],
) -> list[str]:
    """Scatter ``frame`` by class over faint per-trial paths; the classes drawn."""
    three_d = len(axes) > 2
    if background is not None:
        for _, g in background.groupby("trial", sort=False):
            ax.plot(*g[axes].to_numpy(dtype=float).T, color="#b0b0b0", lw=0.5, alpha=0.6)
    drawn = []
    for name, style in styles.items():
        g = frame[frame["feature"] == name]
        if g.empty:
            continue
        extra: dict[str, Any] = {"depthshade": False} if three_d else {}
        ax.scatter(  # type: ignore[misc]  # x, y (and z) are unpacked
            *g[axes].to_numpy(dtype=float).T,
            s=14 if style.marker == "o" else 18,
            marker=style.marker,
            color=style.color,
            edgecolors="none",
            alpha=0.9,
            **extra,
        )
        drawn.append(name)
    return drawn


def _styles(features_per_trial: FeaturesLike, kind: str, frame: pd.DataFrame) -> dict:
    counts = {str(k): int(v) for k, v in frame["feature"].value_counts().items()}
    return class_styles(_vocabulary(features_per_trial, kind), counts)


def legend_handles(names: Sequence[str], styles: dict[str, ClassStyle]) -> list[Line2D]:
    """Legend entries of the classes ``names``: one per colour, then one per marker."""
    handles: list[Line2D] = []
    seen: set[str] = set()
    for n in names:
        st = styles[n]
        if st.group not in seen:
            seen.add(st.group)
            handles.append(
                Line2D(
                    [], [], ls="", marker="o", markersize=6, color=st.color, label=pretty(st.group)
                )
            )
    drawn_shapes = {styles[n].shape for n in names}
    for marker, shape in VERTICAL_MARKERS.values():
        if shape not in drawn_shapes:
            continue
        handles.append(
            Line2D([], [], ls="", marker=marker, markersize=6, color="#404040", label=shape)
        )
    return handles


def _legend(fig: Figure, names: list[str], styles: dict[str, ClassStyle], kind: str) -> None:
    handles = legend_handles(names, styles)
    handles.append(Line2D([], [], color="#b0b0b0", lw=1.0, label="trial path"))
    title = f"{kind} class"
    if any(styles[n].shape for n in names):
        title = f"{kind}: colour horizontal,\nmarker vertical"
    fig.legend(
        handles=handles,
        loc="outside right upper",
        ncol=1 if len(handles) <= 16 else 2,
        title=title,
    )


def _task_of(features_per_trial: FeaturesLike) -> str:
    tasks = sorted({str(f.attrs.get("task", "")) for _, f in fds.trial_items(features_per_trial)})
    tasks = [t for t in tasks if t]
    return ", ".join(pretty(t) for t in tasks)


@styled
def plot_feature_points(
    features_per_trial: FeaturesLike,
    relevance: RelevanceLike | None = None,
    *,
    kind: str = "direction",
    title: str | None = None,
) -> Figure:
    """Feature points of all trials coloured by class (Fig. 7), or the relevant ones (Fig. 8).

    Parameters
    ----------
    features_per_trial : mapping of str to xarray.Dataset, or sequence of them
        Outputs of :func:`motionpatterns.features.trial_features` (the step's
        ``point_position`` locates each point).
    relevance : pandas.DataFrame, xarray.Dataset or mapping, optional
        :func:`~motionpatterns.features.relevance_table` (or the outputs of
        :func:`~motionpatterns.features.relevance`), or the frame of
        :func:`~motionpatterns.features.relevant_points`; when given, only the
        relevant points are drawn.
    kind : {"direction", "orientation"}
        Feature set whose classes colour the points.
    title : str, optional
        Axes title.

    Returns
    -------
    matplotlib.figure.Figure
        One 3-D axes (2-D for planar trials); every trial's points joined by a
        faint line; a legend of the classes drawn.
    """
    everything = points_frame(features_per_trial, kind)
    frame = (
        everything if relevance is None else _relevant_frame(features_per_trial, relevance, kind)
    )
    axes = _axes_of(everything)
    styles = _styles(features_per_trial, kind, frame)
    fig = new_figure(9.5, 6.5)
    ax = fig.add_subplot(projection="3d" if len(axes) > 2 else None)
    drawn = _draw(ax, frame, everything, axes, styles)
    set_3d_labels(ax, axes, _units(features_per_trial))
    equal_aspect(ax, everything[axes].to_numpy(dtype=float))
    if title is None:
        task = _task_of(features_per_trial)
        what = "Feature points" if relevance is None else "Relevant feature points"
        n_trials = everything["trial"].nunique()
        title = f"{what} ({kind}, {len(frame)} points, {n_trials} trials)"
        if task:
            title += f"\n{task}"
    ax.set_title(title)
    _legend(fig, drawn, styles, kind)
    return fig


@styled
def plot_feature_selection(
    features_per_trial: FeaturesLike,
    relevance: RelevanceLike,
    *,
    kind: str = "direction",
    title: str | None = None,
) -> Figure:
    """All feature points beside the relevant ones, on the same axes limits (Figs. 7 and 8).

    Parameters
    ----------
    features_per_trial : mapping of str to xarray.Dataset, or sequence of them
        Outputs of :func:`motionpatterns.features.trial_features`.
    relevance : pandas.DataFrame, xarray.Dataset or mapping
        As in :func:`plot_feature_points`.
    kind : {"direction", "orientation"}
        Feature set whose classes colour the points.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes (3-D for 3-D trials): all points, relevant points; one legend.
    """
    everything = points_frame(features_per_trial, kind)
    chosen = _relevant_frame(features_per_trial, relevance, kind)
    axes = _axes_of(everything)
    styles = _styles(features_per_trial, kind, everything)
    units = _units(features_per_trial)
    fig = new_figure(15.0, 6.5)
    projection = "3d" if len(axes) > 2 else None
    drawn: list[str] = []
    for k, (frame, what) in enumerate(((everything, "all"), (chosen, "relevant"))):
        ax = fig.add_subplot(1, 2, k + 1, projection=projection)
        drawn += [n for n in _draw(ax, frame, everything, axes, styles) if n not in drawn]
        set_3d_labels(ax, axes, units)
        equal_aspect(ax, everything[axes].to_numpy(dtype=float))
        ax.set_title(f"{what} feature points ({len(frame)})")
    order = [n for n in styles if n in drawn]
    _legend(fig, order, styles, kind)
    if title is None:
        task = _task_of(features_per_trial)
        title = f"Relevant feature selection: {kind}" + (f", {task}" if task else "")
    fig.suptitle(title)
    return fig


__all__ = ["plot_feature_points", "plot_feature_selection", "points_frame"]
