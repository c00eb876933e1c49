"""Helpers shared by the figure modules: figures, hand paths, 3-D axes."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import hand_position
from motionpatterns.plotting.style import label

TrialsLike = xr.Dataset | xr.DataArray | Sequence[xr.Dataset] | Sequence[xr.DataArray]


def new_figure(width: float, height: float) -> Figure:
    """A figure outside pyplot's state (no global registry), constrained layout."""
    return Figure(figsize=(width, height), layout="constrained")


@dataclass(frozen=True)
class HandPath:
    """One hand path: its label, its time values and positions ``(n, axis)``."""

    label: str
    time: NDArray[np.float64]
    position: xr.DataArray

    @property
    def axes(self) -> list[str]:
        return [str(a) for a in self.position[dims.AXIS].values]

    @property
    def units(self) -> str:
        return str(self.position.attrs.get("units", ""))

    def values(self, axes: Sequence[str] | None = None) -> NDArray[np.float64]:
        """Positions ``(n, len(axes))`` (all axes by default)."""
        pos = self.position
        if axes is not None:
            pos = pos.sel({dims.AXIS: list(axes)})
        return np.asarray(pos.values, dtype=float)

    def normalised_time(self) -> NDArray[np.float64]:
        """Time mapped onto [0, 1] (unchanged when already a normalised time)."""
        t = self.time
        if t.size < 2 or t[-1] <= t[0]:
            return np.zeros_like(t)
        return (t - t[0]) / (t[-1] - t[0])


def _one_path(obj: xr.Dataset | xr.DataArray, fallback_label: str) -> list[HandPath]:
    da = hand_position(obj) if isinstance(obj, xr.Dataset) else obj
    if dims.AXIS not in da.dims:
        raise InputError(f"hand path needs an '{dims.AXIS}' dimension, got {da.dims}")
    units = da.attrs.get("units", "")
    if isinstance(obj, xr.Dataset) and not units:
        units = obj.attrs.get("units", "")
    if dims.TRIAL in da.dims:
        ids = [str(v) for v in da[dims.TRIAL].values]
        out = []
        for k, tid in enumerate(ids):
            sub = da.isel({dims.TRIAL: k})
            sub.attrs = {**da.attrs, "units": units}
            out += _one_path(sub, tid)
        return out
    time_dims = [d for d in da.dims if d != dims.AXIS]
    if len(time_dims) != 1:
        raise InputError(f"hand path needs dims (time, axis), got {da.dims}")
    tdim = time_dims[0]
    da = da.transpose(tdim, dims.AXIS)
    if tdim in da.coords:
        t = np.asarray(da[tdim].values, dtype=float)
    else:
        t = np.linspace(0.0, 1.0, da.sizes[tdim])
    da.attrs = {**da.attrs, "units": units}
    name = fallback_label
    if isinstance(obj, xr.Dataset):
        name = str(obj.attrs.get("trial_id", fallback_label))
    elif dims.TRIAL in da.coords and da[dims.TRIAL].ndim == 0:
        name = str(da[dims.TRIAL].values)
    return [HandPath(name, t, da)]


def hand_paths(trials: TrialsLike | None) -> list[HandPath]:
    """The hand paths of trials given in any of the project's forms.

    Parameters
    ----------
    trials : Dataset, DataArray or sequence of them, optional
        Trial Datasets (their :func:`~motionpatterns.io.format.hand_position`), an
        aligned Dataset or DataArray with a ``trial`` dimension, or position
        DataArrays ``(time, axis)`` / ``(ntime, axis)``.

    Returns
    -------
    list of HandPath
        Empty for None.
    """
    if trials is None:
        return []
    if isinstance(trials, xr.Dataset | xr.DataArray):
        return _one_path(trials, "0")
    out: list[HandPath] = []
    items: Sequence[xr.Dataset | xr.DataArray] = trials
    for k, t in enumerate(items):
        out += _one_path(t, str(k))
    return out


def common_units(paths: Sequence[HandPath], default: str = "") -> str:
    """The units shared by all paths (``default`` when none or mixed)."""
    units = {p.units for p in paths if p.units}
    return units.pop() if len(units) == 1 else default


def set_3d_labels(ax: Axes, axes: Sequence[str], units: str) -> None:
    """Label the x, y (and z) axes of a 2-D or 3-D plot with names and units."""
    ax.set_xlabel(label(axes[0], units))
    ax.set_ylabel(label(axes[1], units))
    if len(axes) > 2 and hasattr(ax, "set_zlabel"):
        ax.set_zlabel(label(axes[2], units))


def equal_aspect(ax: Axes, points: NDArray[np.float64]) -> None:
    """Equal data scale on every axis of a 2-D or 3-D plot, fitted to ``points``."""
    pts = np.asarray(points, dtype=float).reshape(-1, points.shape[-1])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return
    if pts.shape[1] == 2 or not hasattr(ax, "set_zlim"):
        ax.set_aspect("equal", adjustable="datalim")
        return
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2.0
    half = max(float(np.max(hi - lo)) / 2.0, 1e-9) * 1.05
    for k, set_lim in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        set_lim(centre[k] - half, centre[k] + half)
    ax.set_box_aspect((1, 1, 1))  # type: ignore[arg-type]  # a 3-D axes takes a 3-tuple
