"""Sensor signals of one trial over its detected action phases (paper Fig. 6)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import hand_position
from motionpatterns.plotting._common import new_figure
from motionpatterns.plotting.style import PHASE_ALPHA, label, phase_color, pretty, styled

HAND_COLOR = "#1f3b73"
OBJECT_COLOR = "#b8860b"


def _smooth(da: xr.DataArray, seconds: float) -> xr.DataArray:
    t = np.asarray(da[dims.TIME].values, dtype=float)
    if seconds <= 0 or t.size < 3:
        return da
    dt = float(np.median(np.diff(t)))
    window = round(seconds / dt) if dt > 0 else 1
    if window < 2:
        return da
    return da.rolling({dims.TIME: window}, center=True, min_periods=1).mean()


def _speed(pos: xr.DataArray, smooth_s: float) -> xr.DataArray:
    p = pos.transpose(dims.TIME, dims.AXIS)
    t = np.asarray(p[dims.TIME].values, dtype=float)
    if t.size < 2:
        return xr.zeros_like(p.isel({dims.AXIS: 0}, drop=True))
    vel = p.copy(data=np.gradient(np.asarray(p.values, dtype=float), t, axis=0))
    vel = _smooth(vel, smooth_s)
    return xr.DataArray(
        np.linalg.norm(np.asarray(vel.values), axis=1), dims=(dims.TIME,), coords={dims.TIME: t}
    )


def _z(pos: xr.DataArray) -> tuple[xr.DataArray, str]:
    axes = [str(a) for a in pos[dims.AXIS].values]
    name = "z" if "z" in axes else axes[-1]
    return pos.sel({dims.AXIS: name}), name


def _shade(ax: Axes, segmentation: xr.Dataset) -> None:
    for name, start, end in zip(
        segmentation[dims.PHASE].values,
        segmentation["phase_start"].values,
        segmentation["phase_end"].values,
        strict=True,
    ):
        if end > start:
            ax.axvspan(start, end, color=phase_color(str(name)), alpha=PHASE_ALPHA, lw=0)


def _true_boundaries(ds: xr.Dataset) -> np.ndarray:
    t0 = float(ds[dims.TIME].values[0])
    b = np.asarray(ds[dims.PHASE_START_TRUE].values, dtype=float)
    if dims.PHASE_END_TRUE in ds.data_vars:
        b = np.concatenate([b, np.asarray(ds[dims.PHASE_END_TRUE].values, dtype=float)[-1:]])
    b = np.unique(b[np.isfinite(b)])
    t1 = float(ds[dims.TIME].values[-1])
    return b[(b > t0 + 1e-9) & (b < t1 - 1e-9)]


@styled
def plot_sensors_with_phases(  # noqa: C901  (one figure, panel by panel)
    ds: xr.Dataset,
    segmentation: xr.Dataset | None = None,
    *,
    truth: bool = True,
    joints: Sequence[str] | None = None,
    smooth_s: float = 0.05,
    title: str | None = None,
) -> Figure:
    """Stacked sensor signals of one trial on the background of its phases (Fig. 6).

    Panels, each drawn when the trial has the sensors: speed (hand and object,
    length units per second), height ``z`` (hand and object), total tactile force
    (N) and glove flexure (mean over the joints, deg, plus the joints named in
    ``joints``). Position-only trials show the hand speed and every position axis.

    Parameters
    ----------
    ds : xarray.Dataset
        One trial of the recording format.
    segmentation : xarray.Dataset, optional
        Output of :func:`motionpatterns.phases.segment.segment` for ``ds``
        (``phase_start``, ``phase_end`` on dim ``phase``); by default computed
        with :func:`~motionpatterns.phases.segment.segment`. Each phase is shaded
        in its colour (:func:`~motionpatterns.plotting.style.phase_color`).
    truth : bool
        Draw the true phase boundaries (``phase_start_true``, when the trial has
        them) as dashed vertical lines.
    joints : sequence of str, optional
        Glove joints drawn individually besides the mean flexure.
    smooth_s : float
        Width in seconds of the centred moving average applied to positions
        to the velocities before taking their norm (0: none).
    title : str, optional
        Figure title; default names the trial (and its task, when the trial's
        name does not).

    Returns
    -------
    matplotlib.figure.Figure
        One axes per panel sharing the time axis; a legend of the phases below.
    """
    if dims.TIME not in ds.coords:
        raise InputError("missing time coordinate", path=ds.attrs.get("source"), field=dims.TIME)
    if segmentation is None:
        from motionpatterns.phases.segment import segment

        segmentation = segment(ds)
    for v in ("phase_start", "phase_end"):
        if v not in segmentation.data_vars:
            raise InputError("segmentation lacks phase boundaries", field=v)
    hand = hand_position(ds).transpose(dims.TIME, dims.AXIS)
    units = str(hand.attrs.get("units", ""))
    obj = ds[dims.OBJECT_POSITION] if dims.OBJECT_POSITION in ds.data_vars else None
    t = np.asarray(ds[dims.TIME].values, dtype=float)

    panels: list[str] = ["speed", "height" if "z" in hand[dims.AXIS].values else "position"]
    if dims.TACTILE_FORCE in ds.data_vars:
        panels.append("force")
    if dims.GLOVE_FLEXURE in ds.data_vars:
        panels.append("flexure")
    fig = new_figure(10.0, 1.9 * len(panels) + 1.2)
    axs = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, panel in zip(axs, panels, strict=True):
        _shade(ax, segmentation)
        if panel == "speed":
            speeds = [_speed(hand, smooth_s).values]
            ax.plot(t, speeds[0], color=HAND_COLOR, lw=1.2, label="hand")
            if obj is not None:
                speeds.append(_speed(obj, smooth_s).values)
                ax.plot(t, speeds[1], color=OBJECT_COLOR, lw=1.2, label="object")
            top = float(np.nanmax(np.concatenate(speeds))) if np.isfinite(speeds).any() else 0.0
            ax.set_ylim(0.0, 1.08 * top if top > 0 else 1.0)
            ax.set_ylabel(label("speed", f"{units}/s" if units else ""))
        elif panel == "height":
            hz, name = _z(hand)
            ax.plot(t, hz.values, color=HAND_COLOR, lw=1.2, label="hand")
            if obj is not None:
                oz, _ = _z(obj)
                ax.plot(t, oz.values, color=OBJECT_COLOR, lw=1.2, label="object")
            ax.set_ylabel(label(f"height {name}", units))
        elif panel == "position":
            styles = ("-", "--", ":")
            for k, a in enumerate(hand[dims.AXIS].values):
                ax.plot(
                    t,
                    hand.sel({dims.AXIS: a}).values,
                    color=HAND_COLOR,
                    ls=styles[k % 3],
                    lw=1.2,
                    label=f"hand {a}",
                )
            ax.set_ylabel(label("position", units))
        elif panel == "force":
            f = ds[dims.TACTILE_FORCE].transpose(dims.TIME, ...)
            vals = np.asarray(f.values, dtype=float).reshape(t.size, -1)
            allnan = ~np.isfinite(vals).any(axis=1)
            total = np.where(allnan, np.nan, np.nansum(vals, axis=1))
            ax.plot(t, total, color="#6a3d9a", lw=1.2, label="total force")
            ax.set_ylabel(label("tactile force", f.attrs.get("units", "N")))
        elif panel == "flexure":
            g = ds[dims.GLOVE_FLEXURE]
            gunits = g.attrs.get("units", "deg")
            ax.plot(t, g.mean(dims.JOINT).values, color="#333333", lw=1.6, label="mean of joints")
            for j in joints or ():
                ax.plot(t, g.sel({dims.JOINT: j}).values, lw=1.0, label=str(j).replace("_", " "))
            ax.set_ylabel(label("flexure", gunits))
        ax.grid(alpha=0.3, lw=0.5)
        if panel not in ("speed", "height", "position") or len(ax.get_lines()) > 1:
            ax.legend(loc="upper right", framealpha=0.85)
    if truth and dims.PHASE_START_TRUE in ds.data_vars:
        for b in _true_boundaries(ds):
            for ax in axs:
                ax.axvline(b, color="k", ls="--", lw=1.0, alpha=0.8)
    axs[-1].set_xlabel("time (s)")
    axs[-1].set_xlim(t[0], t[-1])

    names = [str(n) for n in segmentation[dims.PHASE].values]
    handles: list[Patch | Line2D] = [
        Patch(facecolor=phase_color(n), alpha=min(1.0, 2.5 * PHASE_ALPHA), label=n) for n in names
    ]
    if truth and dims.PHASE_START_TRUE in ds.data_vars:
        handles.append(Line2D([], [], color="k", ls="--", lw=1.0, label="true boundary"))
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncol=len(handles),
        frameon=False,
    )
    if title is None:
        tid = ds.attrs.get("trial_id", "")
        method = segmentation.attrs.get("segmentation", "")
        task = str(ds.attrs.get("task", ""))
        what = ", ".join(x for x in (pretty(task) if task and task not in tid else "", tid) if x)
        title = f"Sensors and detected phases: {what}" if what else "Sensors and detected phases"
        if method:
            title += f" (segmentation: {method})"
    fig.suptitle(title)
    return fig


__all__ = ["plot_sensors_with_phases"]
