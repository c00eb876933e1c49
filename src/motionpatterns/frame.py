"""Declared invariances: the frame a motion is described in, and rest before and after it.

A task declares what about a motion does not matter (``frame.invariance`` of the
pipeline settings):

``absolute``
    nothing: positions are compared where they were recorded (the tracker or
    table frame; the default for multi-sensor recordings, where the object's
    place is part of the task);
``translation``
    where the motion is made: positions are taken about the motion's centroid;
``translation+scale``
    also how large it is (the normalisation of the reference paper's eqs. 2-4):
    positions about the centroid, divided by the mean distance of the path from
    it (the default for position-only data);
``similarity``
    also how it is turned: in the plane for 2-D data, about the vertical axis for
    3-D data; the chord from the motion's first to its last point is turned onto
    the +x axis.

A ``translation`` or ``translation+scale`` task may also allow a turn that it
does not decide (``frame.turn_sd``, :func:`resolve_turn_sd`): the frame keeps the
turn, and the shape evidence integrates it out over its prior
(:func:`motionpatterns.recognize.shape.turn_laplace`).

The centroid and the mean distance are those of the path resampled at equal
arc-length steps, so they depend on where the hand went, not on how fast it went,
how often it was sampled or how long it rested. Every stage (features, the
trajectory model, the shape evidence, unknown detection) sees the positions in
this frame, so a trial moved, scaled or turned within the declared invariance is
described, and classified, exactly alike.

**Rest.** Position-only recordings often hold the hand at rest before and after
the movement. Rest carries no information about the task, yet sensor noise
during it draws random steps. :func:`motion_span` finds the onset and offset of
the motion, where the hand first leaves and last reaches a ball around its
resting positions after staying in it for at least :data:`MIN_REST_S`; the
ball's radius is :data:`REST_FRACTION` of the path's extent or a multiple of the
noise level, whichever is larger. The test reads the positions averaged over
:data:`~motionpatterns.features.core.SMOOTH_S` either side of each sample
(:func:`~motionpatterns.features.core.local_mean_path`), and the noise level is that of
such an average, so that a noisy sensor does not hide a motion that a clean one
shows. A trial that never leaves the ball did not move.

A trial in progress has no end, so its own centroid and size are not yet those
of the motion: its frame is fitted per task instead (:func:`fit_transform`, a
least-squares similarity within the declared invariance onto the task's expected
path at the same instants).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike, NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.features.core import local_mean_path, path_length

INVARIANCES = ("absolute", "translation", "translation+scale", "similarity")
#: the invariances whose frames divide positions by the motion's size
SCALED_INVARIANCES = ("translation+scale", "similarity")
#: invariance of position-only data and of multi-sensor recordings when none is declared
DEFAULT_POSITION_INVARIANCE = "translation+scale"
DEFAULT_SENSOR_INVARIANCE = "absolute"
#: rest radius as a fraction of the path's extent (:func:`extent`)
REST_FRACTION = 0.02
#: rest radius as a multiple of the noise level (robust sd of sample-to-sample steps)
REST_NOISE_MULTIPLE = 6.0
#: shortest stay within the rest radius that counts as rest, seconds
MIN_REST_S = 0.25
#: units of positions divided by the motion's size
SCALED_UNITS = "1"
#: position variables a frame moves (the hand's and the object's)
POSITION_VARIABLES = (dims.POSITION, dims.FINGER_POSITION, dims.OBJECT_POSITION)


def check_invariance(invariance: str) -> str:
    """``invariance`` if it is one of :data:`INVARIANCES`, else an :class:`InputError`."""
    if invariance not in INVARIANCES:
        raise InputError(
            f"unknown invariance {invariance!r}; use one of {', '.join(INVARIANCES)}",
            field="frame.invariance",
        )
    return invariance


#: prior scale (degrees) of an undeclared turn of a trial when ``frame.turn_sd`` is not set: a
#: sheet, tablet, tracker or body turned by a few degrees between recordings is ordinary (a turn
#: of 10 degrees is 2 scales), one of 30 rare but possible (the prior is a Student-t with
#: ``recognize.shape.TURN_PRIOR_DF`` degrees of freedom, cut at 12 scales)
DEFAULT_TURN_SD = 5.0
#: invariances under which a turn can be integrated out (the frame is centred on the motion)
TURNABLE_INVARIANCES = ("translation", "translation+scale")


def resolve_turn_sd(setting: Any, task: str, invariance: str, *, line: bool = False) -> float:
    """Prior sd (degrees) of an undeclared turn of ``task``'s trials; 0: none.

    ``setting`` (``frame.turn_sd``) is a number, a mapping of task to number, or
    None (:data:`DEFAULT_TURN_SD`). A turn is a nuisance only under the invariances
    of :data:`TURNABLE_INVARIANCES`: ``absolute`` keeps where a motion was made
    (a turn needs a centre) and ``similarity`` already ignores every turn. Paths
    recorded along one axis (``line``, :func:`motionpatterns.io.format.recorded_axes`)
    have none: a turn would take them off their line.
    """
    if isinstance(setting, Mapping):
        setting = setting.get(task)
    if invariance not in TURNABLE_INVARIANCES or line:
        return 0.0
    return DEFAULT_TURN_SD if setting is None else float(setting)


def resolve_invariance(setting: Any, task: str, position_only: bool) -> str:
    """The invariance of ``task``: a name, a mapping of task to name, or None (default)."""
    if isinstance(setting, Mapping):
        setting = setting.get(task)
    if setting is None:
        return DEFAULT_POSITION_INVARIANCE if position_only else DEFAULT_SENSOR_INVARIANCE
    return check_invariance(str(setting))


# -- NumPy core: positions (time, axis) ----------------------------------------------


def extent(positions: NDArray) -> float:
    """Size of a set of points that does not change when they are turned: twice the
    largest distance from their mean."""
    if positions.shape[0] == 0:
        return 0.0
    return 2.0 * float(np.max(np.linalg.norm(positions - positions.mean(axis=0), axis=-1)))


def arclength_points(
    positions: ArrayLike, n: int = 256, times: ArrayLike | None = None
) -> NDArray[np.float64]:
    """``n`` points at equal arc-length steps along a path (time, axis).

    The arc length is :func:`~motionpatterns.features.core.path_length` (with
    ``times``, of the locally averaged path), so that sensor noise on a slow,
    densely sampled stretch does not lengthen it.
    """
    p = np.asarray(positions, dtype=float)
    ok = np.all(np.isfinite(p), axis=-1)
    p = p[ok]
    if p.shape[0] < 2:
        return np.repeat(p[:1], n, axis=0) if p.shape[0] else np.zeros((n, p.shape[-1]))
    s = path_length(p, None if times is None else np.asarray(times, dtype=float)[ok])
    if s[-1] <= 0:
        return np.repeat(p[:1], n, axis=0)
    at = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(at, s, p[:, a]) for a in range(p.shape[-1])], axis=-1)


def motion_span(
    times: ArrayLike, positions: ArrayLike, *, end: bool = True
) -> tuple[int, int] | None:
    """Indices ``[onset, offset)`` of the motion, or None when the hand never moved.

    The hand rests before the motion while it stays within the rest radius of its
    first position for at least :data:`MIN_REST_S`; a shorter stay is part of the
    motion (it starts at once). Likewise at the end.

    Parameters
    ----------
    times : array_like, (time,)
        Sample times, seconds.
    positions : array_like, (time, axis)
        The hand path.
    end : bool
        Also find the offset (False for a trial in progress: its last sample is
        not rest yet).
    """
    t = np.asarray(times, dtype=float)
    p = np.asarray(positions, dtype=float)
    n = p.shape[0]
    ok = np.all(np.isfinite(p), axis=-1)
    if ok.sum() < 2:
        return None
    idx = np.flatnonzero(ok)
    tq = t[ok]
    # where the hand is, not where the sensor's noise put each sample
    q, noise = local_mean_path(tq, p[ok])
    size = extent(q)
    radius = max(REST_FRACTION * size, REST_NOISE_MULTIPLE * noise)
    # a hand held exactly still (a noiseless recording) spreads by rounding alone
    still = size <= 1e-9 * max(1.0, float(np.abs(q).max()))
    if still or radius >= 0.5 * size:
        return None
    away = np.linalg.norm(q - q[0], axis=-1) > radius
    if not away.any():
        return None
    first = int(np.argmax(away))
    onset = int(idx[first - 1]) if tq[first] - tq[0] >= MIN_REST_S else 0
    offset = n
    if end:
        left = np.linalg.norm(q - q[-1], axis=-1) > radius
        last = len(q) - 1 - int(np.argmax(left[::-1]))
        if tq[-1] - tq[last] >= MIN_REST_S:
            offset = int(idx[last + 1]) + 1
    if offset - onset < 2:
        return None
    return onset, offset


@dataclass(frozen=True)
class Frame:
    """A similarity transform to the canonical frame: ``(x - center) @ rotation.T / scale``."""

    invariance: str
    center: NDArray[np.float64]  #: (axis,)
    scale: float
    rotation: NDArray[np.float64]  #: (axis, axis)

    def apply(self, positions: ArrayLike) -> NDArray[np.float64]:
        """Positions (..., axis) in the canonical frame."""
        p = np.asarray(positions, dtype=float)
        return ((p - self.center) @ self.rotation.T) / self.scale

    def invert(self, canonical: ArrayLike) -> NDArray[np.float64]:
        """Canonical positions (..., axis) back in the data's frame."""
        c = np.asarray(canonical, dtype=float)
        return (c * self.scale) @ self.rotation + self.center

    def to_dict(self) -> dict[str, Any]:
        return {
            "invariance": self.invariance,
            "center": [float(v) for v in self.center],
            "scale": float(self.scale),
            "rotation": [[float(v) for v in row] for row in self.rotation],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Frame:
        """The frame written by :meth:`to_dict`."""
        return cls(
            check_invariance(str(d["invariance"])),
            np.asarray(d["center"], dtype=float),
            float(d["scale"]),
            np.asarray(d["rotation"], dtype=float),
        )

    @classmethod
    def identity(cls, ndim: int) -> Frame:
        return cls("absolute", np.zeros(ndim), 1.0, np.eye(ndim))

    def turned(self, theta: float, centre: ArrayLike) -> Frame:
        """This frame followed by a counter-clockwise turn of ``theta`` radians in the x-y
        plane about ``centre`` (in this frame's coordinates), as one frame."""
        c0 = np.asarray(centre, dtype=float)
        turn = _turn(-theta, c0.size)
        # turn (apply(y) - centre) + centre = (y - center') rotation'^T / scale
        rotation = turn @ self.rotation
        center = self.center - self.scale * (c0 - c0 @ turn.T) @ rotation
        return Frame(self.invariance, center, self.scale, rotation)

    def then(self, second: Frame) -> Frame:
        """This frame followed by ``second`` (a frame without a turn), as one frame."""
        # ((y - c) R^T / s - c2) / s2 = (y - c - s c2 R) R^T / (s s2)
        center = self.center + self.scale * (second.center @ self.rotation)
        return Frame(self.invariance, center, self.scale * second.scale, self.rotation)


def _turn(angle: float, ndim: int) -> NDArray[np.float64]:
    """Rotation by ``-angle`` in the x-y plane (turns ``angle`` onto +x)."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.eye(ndim)
    r[:2, :2] = [[c, s], [-s, c]]
    return r


def path_frame(positions: ArrayLike, invariance: str, times: ArrayLike | None = None) -> Frame:
    """The canonical frame of a complete motion (see the module docstring).

    ``times`` (time,), seconds, let the arc length be taken of the locally averaged
    path (:func:`arclength_points`).
    """
    check_invariance(invariance)
    p = np.asarray(positions, dtype=float)
    ndim = p.shape[-1]
    if invariance == "absolute":
        return Frame.identity(ndim)
    pts = arclength_points(p, times=times)
    center = pts.mean(axis=0)
    scale = 1.0
    rotation = np.eye(ndim)
    if invariance in SCALED_INVARIANCES:
        size = float(np.linalg.norm(pts - center, axis=-1).mean())
        scale = size if size > 0 else 1.0
    if invariance == "similarity":
        chord = pts[-1, :2] - pts[0, :2]
        if np.linalg.norm(chord) <= 1e-9 * scale:
            chord = pts[-1, :2] - center[:2]  # a closed path: centroid to end point
        rotation = _turn(float(np.arctan2(chord[1], chord[0])), ndim)
    return Frame(invariance, center, scale, rotation)


def fit_transform(points: ArrayLike, target: ArrayLike, invariance: str) -> Frame:
    """Least-squares transform within ``invariance`` taking ``points`` onto ``target``.

    Both (point, axis). The frame found maps ``points`` so that
    ``frame.apply(points)`` is as close as the invariance allows to ``target``
    (rotation in the x-y plane only). Where the least-squares scale would mirror
    the points (they run against the target), the scale that gives them the
    target's spread is used instead, so that the frame still moves with the
    points: a trial scaled by ``c`` gets a frame of ``c`` times the scale.
    """
    return fit_transforms(points, np.asarray(target, dtype=float)[None], invariance)[0]


def fit_transforms(points: ArrayLike, targets: ArrayLike, invariance: str) -> list[Frame]:
    """:func:`fit_transform` of ``points`` (point, axis) onto each of ``targets``
    (target, point, axis), in one pass."""
    check_invariance(invariance)
    x = np.asarray(points, dtype=float)
    y = np.asarray(targets, dtype=float)
    n, ndim = y.shape[0], x.shape[-1]
    if invariance == "absolute" or x.shape[0] == 0:
        return [Frame.identity(ndim) for _ in range(n)]
    center, scale, rotation = fit_transform_arrays(x, y, invariance)
    return [Frame(invariance, center[k], float(scale[k]), np.array(rotation[k])) for k in range(n)]


def fit_transform_arrays(
    points: ArrayLike, targets: ArrayLike, invariance: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The frames of :func:`fit_transforms` as arrays: center (target, axis), scale (target,)
    and rotation (target, axis, axis), for an invariance other than ``absolute`` and points."""
    x = np.asarray(points, dtype=float)
    y = np.asarray(targets, dtype=float)
    n, ndim = y.shape[0], x.shape[-1]
    mx, my = x.mean(axis=0), y.mean(axis=1)  # (axis,), (target, axis)
    xc, yc = x - mx, y - my[:, None, :]
    rotation = np.broadcast_to(np.eye(ndim), (n, ndim, ndim))
    if invariance == "similarity":
        a = np.mean(xc[:, 0] * yc[..., 1] - xc[:, 1] * yc[..., 0], axis=-1)
        b = np.mean(xc[:, 0] * yc[..., 0] + xc[:, 1] * yc[..., 1], axis=-1)
        rotation = np.stack(
            [_turn(-float(np.arctan2(ak, bk)), ndim) for ak, bk in zip(a, b, strict=True)]
        )
    xr_ = xc @ np.swapaxes(rotation, -1, -2)  # (target, point, axis)
    inv_scale = np.ones(n)
    if invariance in SCALED_INVARIANCES:
        num = np.sum(xr_ * yc, axis=(-2, -1))
        den = np.sum(xr_ * xr_, axis=(-2, -1))
        mirror = (den > 0) & (num <= 0)
        num = np.where(mirror, np.sqrt(np.sum(yc * yc, axis=(-2, -1)) * den), num)
        ok = (den > 0) & (num > 0)
        inv_scale = np.where(ok, num / np.where(ok, den, 1.0), 1.0)
    # apply(x) = (x - center) R' / scale = (x - mx) R' * inv_scale + my
    center = mx - (my[:, None, :] @ rotation)[:, 0] / inv_scale[:, None]
    return center, 1.0 / inv_scale, np.asarray(rotation)


# -- xarray layer ------------------------------------------------------------------


def frame_dataset(ds: xr.Dataset, frame: Frame) -> xr.Dataset:
    """``ds`` with every position variable in ``frame`` (attrs ``frame``: JSON)."""
    import json

    if frame.invariance == "absolute":
        return ds
    # new values for the position variables, the others' own: a copy that neither
    # aligns nor merges
    data: dict[Any, Any] = {}
    for name, da in ds.data_vars.items():
        if name in POSITION_VARIABLES:
            a = da.dims.index(dims.AXIS)
            data[name] = np.moveaxis(frame.apply(np.moveaxis(da.values, a, -1)), -1, a)
        else:
            data[name] = da.variable.data
    out = ds.copy(deep=False, data=data)
    if frame.invariance in SCALED_INVARIANCES:
        for name in POSITION_VARIABLES:
            if name in out.data_vars:
                out.variables[name].attrs["units"] = SCALED_UNITS
    out.attrs["frame"] = json.dumps(frame.to_dict())
    return out


def trim_rest(ds: xr.Dataset, *, end: bool = True) -> xr.Dataset | None:
    """``ds`` cut to its motion (:func:`motion_span`), or None when the hand never moved."""
    from motionpatterns.io.format import hand_position

    pos = hand_position(ds).transpose(dims.TIME, ...).values
    span = motion_span(ds[dims.TIME].values, pos, end=end)
    if span is None:
        return None
    if span == (0, ds.sizes[dims.TIME]):
        return ds
    return ds.isel({dims.TIME: slice(*span)})
