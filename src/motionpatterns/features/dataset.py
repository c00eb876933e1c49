"""Discrete features of trial Datasets, addressed by dimension name.

The xarray layer over :mod:`motionpatterns.features.core`. Class variables are
categorical: integer codes (``int8``) with the CF attributes ``flag_values`` and
``flag_meanings`` (space-separated class names, the vocabulary in code order)
and ``missing_code`` (:data:`~motionpatterns.features.core.MISSING`, -1) for
steps or samples that cannot be classified.

Feature Dataset (:func:`trial_features`)
----------------------------------------
Dimension ``step`` (:data:`motionpatterns.dims.STEP`): the steps of the hand path
resampled at a fixed arc-length step. Step ``k`` joins resampled points ``k``
and ``k + 1`` and is stamped with its *end* point, where its class becomes known
(an online recogniser can use it at that moment). Per step:

``direction`` (step)
    direction code, vocabulary :func:`~motionpatterns.features.core.direction_vocabulary`.
``orientation`` (step)
    hand-orientation code at the step's time (multi-sensor trials only).
``phase`` (step)
    phase code of the sample nearest in time (when phase labels are given), with
    the labels' ``flag_values`` and ``flag_meanings``.
coordinates ``point_position`` (step, axis), ``point_time`` (step, seconds from the
trial start, interpolated between samples) and ``point_ntime`` (step, the fraction
``(t - t_0) / (t_end - t_0)`` of the trial's duration, in [0, 1]).

Default step: 0.25 in (:data:`~motionpatterns.features.core.DEFAULT_STEP_IN`,
converted for ``cm``, ``mm`` and ``m``) when the positions' ``units`` attribute is a
known length unit, else the scale-free 1/200 of the path length. Default origin:
the tracker's origin (the emitter) for multi-sensor trials, the end point of the
motion for position-only trials.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import Literal, TypeGuard

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike, NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.features import core
from motionpatterns.io.format import hand_position, is_position_only

#: coordinate: position of a step's feature point, (step, axis)
POINT_POSITION = "point_position"
#: coordinate: time of a step's feature point, seconds, (step,)
POINT_TIME = "point_time"
#: coordinate: time of a step's feature point as a fraction of the trial duration, (step,)
POINT_NTIME = "point_ntime"
#: name of the single phase used when a trial has no phase labels
WHOLE_TRIAL_PHASE = "all"

Kind = Literal["direction", "orientation"]
KINDS: tuple[str, ...] = (dims.DIRECTION, dims.ORIENTATION)

#: arc-length step equivalent to 0.25 in, per length unit
_STEP_BY_UNIT = {
    "in": core.DEFAULT_STEP_IN,
    "inch": core.DEFAULT_STEP_IN,
    "inches": core.DEFAULT_STEP_IN,
    "cm": core.DEFAULT_STEP_IN * 2.54,
    "mm": core.DEFAULT_STEP_IN * 25.4,
    "m": core.DEFAULT_STEP_IN * 0.0254,
    # positions divided by the motion's mean distance from its centroid (motionpatterns.frame)
    "1": core.DEFAULT_STEP_SCALED,
}


# -- categorical helpers ------------------------------------------------------------


def categorical(
    codes: ArrayLike,
    vocabulary: Sequence[str],
    *,
    dim: str,
    name: str,
    long_name: str = "",
    coords: Mapping[Hashable, object] | None = None,
    flag_values: ArrayLike | None = None,
) -> xr.DataArray:
    """A categorical DataArray: integer codes with CF flag attributes.

    Parameters
    ----------
    codes : array_like of int, shape (n,)
        Class codes; :data:`~motionpatterns.features.core.MISSING` for none.
    vocabulary : sequence of str
        Class names, without spaces.
    dim : str
        Dimension of the codes.
    name : str
        Name of the DataArray.
    long_name : str
        CF ``long_name``.
    coords : mapping, optional
        Coordinates along ``dim``.
    flag_values : array_like of int, optional
        Code of each name; default ``0, 1, ..., len(vocabulary) - 1``.

    Returns
    -------
    xarray.DataArray of int8
    """
    values = np.arange(len(vocabulary)) if flag_values is None else np.asarray(flag_values)
    attrs = {
        "flag_values": values.astype(np.int8),
        "flag_meanings": " ".join(vocabulary),
        "missing_code": np.int8(core.MISSING),
    }
    if long_name:
        attrs["long_name"] = long_name
    return xr.DataArray(
        np.asarray(codes, dtype=np.int8), dims=(dim,), coords=coords, name=name, attrs=attrs
    )


def _name(da: xr.DataArray) -> str | None:
    """A variable's name for an error's field."""
    return None if da.name is None else str(da.name)


def flag_meanings(da: xr.DataArray) -> tuple[str, ...]:
    """Class names of a categorical DataArray, in ``flag_values`` order.

    Raises
    ------
    InputError
        When ``da`` has no ``flag_meanings`` attribute.
    """
    if "flag_meanings" not in da.attrs:
        raise InputError("categorical variable has no 'flag_meanings' attribute", field=_name(da))
    return tuple(str(da.attrs["flag_meanings"]).split())


def flag_values(da: xr.DataArray) -> NDArray[np.int64]:
    """Codes of the classes of a categorical DataArray (default ``0, 1, ...``)."""
    names = flag_meanings(da)
    values = np.asarray(da.attrs.get("flag_values", np.arange(len(names))), dtype=np.int64)
    values = values.reshape(-1)
    if values.shape != (len(names),):
        raise InputError(
            f"{values.size} flag_values for {len(names)} flag_meanings", field=_name(da)
        )
    return values


def class_index(da: xr.DataArray) -> NDArray[np.int64]:
    """Position of each code of ``da`` in its vocabulary; -1 for codes outside it."""
    return core.code_index(da.values, flag_values(da))


def decode(da: xr.DataArray, missing: str = "") -> xr.DataArray:
    """Class names of a categorical DataArray (``missing`` for codes outside it)."""
    names = core.class_names(class_index(da), flag_meanings(da), missing=missing)
    return da.copy(data=names).assign_attrs(
        {k: v for k, v in da.attrs.items() if not k.startswith(("flag_", "missing_"))}
    )


# -- per-trial features ---------------------------------------------------------------


def default_step(units: str) -> tuple[float | None, float | None]:
    """Default ``(step, fraction)`` for positions in ``units``.

    A known length unit (``in``, ``cm``, ``mm``, ``m``) gives the length of 0.25 in
    in that unit and no fraction; ``"1"`` (positions divided by the motion's size,
    :mod:`motionpatterns.frame`) gives :data:`~motionpatterns.features.core.DEFAULT_STEP_SCALED`;
    anything else gives no step and the scale-free
    fraction :data:`~motionpatterns.features.core.DEFAULT_STEP_FRACTION`.
    """
    step = _STEP_BY_UNIT.get(str(units).strip().lower())
    return (step, None) if step is not None else (None, core.DEFAULT_STEP_FRACTION)


def _time_of(da: xr.DataArray) -> NDArray[np.float64]:
    if dims.TIME not in da.coords:
        raise InputError("missing time coordinate", field=dims.TIME)
    return np.asarray(da[dims.TIME].values, dtype=float)


def step_directions(
    positions: xr.DataArray,
    *,
    system: core.System = "cylindrical",
    step: float | None = None,
    fraction: float | None = None,
    n_steps: int | None = None,
    origin: core.OriginSpec = "end",
    dead_zone: float | None = None,
    time_range: tuple[float, float] | None = None,
) -> xr.Dataset:
    """Direction classes of a trajectory over the steps of its arc-length resampling.

    Parameters
    ----------
    positions : xarray.DataArray
        Dims ``(time, axis)`` with a ``time`` coordinate in seconds and 2 or 3 axes.
    system : {"cylindrical", "spherical"}
        Coordinate system about the origin.
    step, fraction, n_steps : optional
        Arc-length step (:func:`motionpatterns.features.core.resample_arclength`);
        default from the ``units`` attribute, see :func:`default_step`.
    origin : {"tracker", "start", "end", "centroid"} or array_like
        Reference origin (:func:`motionpatterns.features.core.resolve_origin`).
    dead_zone : float, optional
        In length units; default ``DEAD_ZONE_FRACTION`` times the step.
    time_range : (float, float), optional
        Times mapped to 0 and 1 by ``point_ntime``; default the first and last
        time of ``positions``.

    Returns
    -------
    xarray.Dataset
        Variable ``direction`` (step, int8 codes; attributes ``system``, ``step``,
        ``dead_zone``, ``origin``, ``origin_mode`` and ``units_of_length``) with
        coordinates ``point_position`` (step, axis), ``point_time`` and
        ``point_ntime``.
    """
    for d in (dims.TIME, dims.AXIS):
        if d not in positions.dims:
            raise InputError(f"positions need a '{d}' dimension", field=_name(positions))
    pos = positions.transpose(dims.TIME, dims.AXIS)
    t = _time_of(pos)
    units = str(pos.attrs.get("units", ""))
    if step is None and fraction is None and n_steps is None:
        step, fraction = default_step(units)
    res = core.path_directions(
        pos.values,
        system=system,
        step=step,
        fraction=fraction,
        n_steps=n_steps,
        origin=origin,
        dead_zone=dead_zone,
        time=t,
    )
    ndim = pos.sizes[dims.AXIS]
    vocab = core.direction_vocabulary(ndim, system)
    t0, t1 = time_range if time_range is not None else (t[0], t[-1]) if t.size else (0.0, 1.0)
    span = t1 - t0 if t1 > t0 else 1.0
    end_points = res.points[1:]
    end_times = res.time[1:]
    coords = {
        dims.STEP: np.arange(res.codes.size),
        dims.AXIS: pos[dims.AXIS].values,
        POINT_POSITION: ((dims.STEP, dims.AXIS), end_points, {"units": units}),
        POINT_TIME: (dims.STEP, end_times, {"units": "s"}),
        POINT_NTIME: (dims.STEP, (end_times - t0) / span, {"units": "1"}),
    }
    da = categorical(res.codes, vocab, dim=dims.STEP, name=dims.DIRECTION)
    da.attrs.update(
        long_name=f"movement direction ({system})",
        system=system,
        step=res.step,
        dead_zone=res.dead_zone,
        origin=res.origin,
        units_of_length=units,
    )
    if isinstance(origin, str):
        da.attrs["origin_mode"] = origin
    return xr.Dataset({dims.DIRECTION: da}, coords=coords)


def sample_orientations(
    finger_position: xr.DataArray,
    *,
    top_deg: float = 30.0,
    side_deg: float = 60.0,
    collinear_tol: float = 1e-3,
) -> xr.DataArray:
    """Hand orientation of every sample from the index, middle and ring fingertips.

    Parameters
    ----------
    finger_position : xarray.DataArray
        Dims ``(time, finger, axis)`` (any order) with fingers ``index``,
        ``middle``, ``ring`` and axes ``x, y, z`` in the tracker frame.
    top_deg, side_deg, collinear_tol : float
        See :func:`motionpatterns.features.core.orientation_codes`.

    Returns
    -------
    xarray.DataArray of int8
        Dims of ``finger_position`` without ``finger`` and ``axis``; codes into
        :data:`~motionpatterns.features.core.ORIENTATIONS`.
    """
    index, middle, ring = _fingertips(finger_position)
    codes = core.orientation_codes(
        index.values,
        middle.values,
        ring.values,
        top_deg=top_deg,
        side_deg=side_deg,
        collinear_tol=collinear_tol,
    )
    out = index.isel({dims.AXIS: 0}, drop=True).copy(data=codes).rename(dims.ORIENTATION)
    out.attrs = categorical([], core.ORIENTATIONS, dim=dims.TIME, name="").attrs
    out.attrs.update(long_name="hand orientation", top_deg=top_deg, side_deg=side_deg)
    return out


def _fingertips(fp: xr.DataArray) -> tuple[xr.DataArray, xr.DataArray, xr.DataArray]:
    for d in (dims.FINGER, dims.AXIS):
        if d not in fp.dims:
            raise InputError(f"finger positions need a '{d}' dimension", field=_name(fp))
    fp = fp.sel({dims.AXIS: list(dims.AXES_3D)}).transpose(..., dims.AXIS)
    try:
        return (
            fp.sel({dims.FINGER: "index"}, drop=True),
            fp.sel({dims.FINGER: "middle"}, drop=True),
            fp.sel({dims.FINGER: "ring"}, drop=True),
        )
    except KeyError as err:
        raise InputError("needs the index, middle and ring fingertips", field=_name(fp)) from err


def step_orientations(
    finger_position: xr.DataArray,
    point_time: ArrayLike,
    *,
    top_deg: float = 30.0,
    side_deg: float = 60.0,
    collinear_tol: float = 1e-3,
) -> NDArray[np.int8]:
    """Hand-orientation codes at given times (fingertips interpolated linearly).

    Parameters
    ----------
    finger_position : xarray.DataArray
        Dims ``(time, finger, axis)``.
    point_time : array_like, shape (m,)
        Times in seconds, e.g. the ``point_time`` of the steps.
    top_deg, side_deg, collinear_tol : float
        See :func:`motionpatterns.features.core.orientation_codes`.

    Returns
    -------
    numpy.ndarray of int8, shape (m,)
        Missing where a neighbouring sample is missing or the plane degenerate.
    """
    t = _time_of(finger_position)
    tq = np.asarray(point_time, dtype=float)
    tips = []
    for tip in _fingertips(finger_position):
        v = tip.transpose(dims.TIME, dims.AXIS).values
        tips.append(np.column_stack([np.interp(tq, t, v[:, k]) for k in range(3)]))
    return core.orientation_codes(
        *tips, top_deg=top_deg, side_deg=side_deg, collinear_tol=collinear_tol
    )


def step_phases(phase_labels: xr.DataArray, point_time: ArrayLike) -> NDArray[np.int8]:
    """Phase code of the sample nearest in time to each point.

    Parameters
    ----------
    phase_labels : xarray.DataArray
        Dim ``time``; integer phase codes.
    point_time : array_like, shape (m,)
        Times in seconds.

    Returns
    -------
    numpy.ndarray of int8, shape (m,)
    """
    if phase_labels.dims != (dims.TIME,):
        raise InputError(
            f"phase labels must have dims ('time',), got {phase_labels.dims}",
            field=_name(phase_labels),
        )
    t = _time_of(phase_labels)
    tq = np.asarray(point_time, dtype=float)
    if tq.size == 0:
        return np.empty(0, dtype=np.int8)
    if t.size == 0:
        return np.full(tq.shape, core.MISSING, dtype=np.int8)
    nearest = core.nearest_sample(t, tq)
    labels = np.asarray(phase_labels.values)
    out = labels[nearest]
    if np.issubdtype(out.dtype, np.floating):
        out = np.where(np.isfinite(out), out, core.MISSING)
    return out.astype(np.int8)


def trial_features(
    ds: xr.Dataset,
    *,
    system: core.System = "cylindrical",
    step: float | None = None,
    fraction: float | None = None,
    n_steps: int | None = None,
    origin: core.OriginSpec | None = None,
    dead_zone: float | None = None,
    phase_labels: xr.DataArray | str | None = None,
    top_deg: float = 30.0,
    side_deg: float = 60.0,
    collinear_tol: float = 1e-3,
) -> xr.Dataset:
    """Direction, orientation and phase of every arc-length step of a trial.

    Parameters
    ----------
    ds : xarray.Dataset
        A trial (:mod:`motionpatterns.io.format`); its hand trajectory is
        :func:`motionpatterns.io.format.hand_position`.
    system : {"cylindrical", "spherical"}
        Coordinate system of the direction classes.
    step, fraction, n_steps : optional
        Arc-length step; default from the positions' units (:func:`default_step`).
    origin : {"tracker", "start", "end", "centroid"} or array_like, optional
        Default ``"tracker"`` for multi-sensor trials, ``"end"`` for position-only.
    dead_zone : float, optional
        In length units; default ``DEAD_ZONE_FRACTION`` times the step.
    phase_labels : xarray.DataArray or str, optional
        Per-sample phase codes over ``time`` with ``flag_meanings`` (and
        optionally ``flag_values``), or the name of such a variable of ``ds``.
    top_deg, side_deg, collinear_tol : float
        Hand-orientation thresholds (multi-sensor trials).

    Returns
    -------
    xarray.Dataset
        Dim ``step``; variables ``direction``, ``orientation`` (multi-sensor
        only), ``phase`` (with labels); coordinates ``point_position``,
        ``point_time``, ``point_ntime``; the trial's ``task``, ``subject`` and
        ``trial_id`` attributes. See the module docstring.
    """
    position_only = is_position_only(ds)
    if origin is None:
        origin = "end" if position_only else "tracker"
    t = np.asarray(ds[dims.TIME].values, dtype=float)
    time_range = (float(t[0]), float(t[-1])) if t.size else None
    out = step_directions(
        hand_position(ds),
        system=system,
        step=step,
        fraction=fraction,
        n_steps=n_steps,
        origin=origin,
        dead_zone=dead_zone,
        time_range=time_range,
    )
    point_time = out[POINT_TIME].values
    if not position_only:
        codes = step_orientations(
            ds[dims.FINGER_POSITION],
            point_time,
            top_deg=top_deg,
            side_deg=side_deg,
            collinear_tol=collinear_tol,
        )
        out[dims.ORIENTATION] = categorical(
            codes, core.ORIENTATIONS, dim=dims.STEP, name=dims.ORIENTATION
        ).assign_attrs(long_name="hand orientation", top_deg=top_deg, side_deg=side_deg)
    if isinstance(phase_labels, str):
        phase_labels = ds[phase_labels]
    if phase_labels is not None:
        out = with_phases(out, phase_labels)
    out.attrs = {k: ds.attrs[k] for k in ("task", "subject", "trial_id") if k in ds.attrs}
    return out


def with_phases(features: xr.Dataset, phase_labels: xr.DataArray) -> xr.Dataset:
    """``features`` (of :func:`trial_features`) with the phase of each step from per-sample labels.

    A new Dataset (``features`` is not changed): its ``phase`` variable, replaced
    if present, holds the label of the sample nearest in time to each step's end
    (:func:`step_phases`), so one trial's steps can be labelled by several
    segmentations.
    """
    out = features.copy()
    out[dims.PHASE] = categorical(
        step_phases(phase_labels, features[POINT_TIME].values),
        flag_meanings(phase_labels),
        dim=dims.STEP,
        name=dims.PHASE,
        flag_values=flag_values(phase_labels),
        long_name=str(phase_labels.attrs.get("long_name", "action phase")),
    )
    return out


# -- counts and frequencies ---------------------------------------------------------------


def is_kind(kind: str) -> TypeGuard[Kind]:
    """True for a feature kind (``"direction"`` or ``"orientation"``)."""
    return kind in KINDS


def as_kind(kind: str) -> Kind:
    """``kind`` checked to be a feature kind (:class:`InputError` naming the kinds if not)."""
    if not is_kind(kind):
        raise InputError(f"unknown feature kind {kind!r}; use one of {KINDS}")
    return kind


def _step_phase(features: xr.Dataset, phases: xr.DataArray | None) -> xr.DataArray | None:
    if phases is None:
        return features[dims.PHASE] if dims.PHASE in features.data_vars else None
    if dims.TIME in phases.dims:
        codes = step_phases(phases, features[POINT_TIME].values)
        return categorical(
            codes,
            flag_meanings(phases),
            dim=dims.STEP,
            name=dims.PHASE,
            flag_values=flag_values(phases),
        )
    if phases.dims != (dims.STEP,):
        raise InputError(f"phases must be over 'time' or 'step', got {phases.dims}")
    return phases


def phase_counts(
    features: xr.Dataset,
    phases: xr.DataArray | None = None,
    *,
    kind: Kind = "direction",
) -> xr.DataArray:
    """Number of steps of each class in each phase of one trial.

    Parameters
    ----------
    features : xarray.Dataset
        Output of :func:`trial_features`.
    phases : xarray.DataArray, optional
        Phase codes over ``time`` (per sample) or over ``step``, with
        ``flag_meanings``. Default: the ``phase`` variable of ``features``; without
        one, the whole trial is one phase named :data:`WHOLE_TRIAL_PHASE`.
    kind : {"direction", "orientation"}
        Feature set.

    Returns
    -------
    xarray.DataArray of int64
        Dims ``(phase, kind)``: every phase of the labels' vocabulary and every
        class of the feature's vocabulary, zeros included. Steps with a missing
        class or phase are not counted.
    """
    as_kind(kind)
    if kind not in features.data_vars:
        raise InputError(f"features have no '{kind}' variable", field=kind)
    feat = features[kind]
    names = flag_meanings(feat)
    cls = class_index(feat)
    ph = _step_phase(features, phases)
    if ph is None:
        phase_names: tuple[str, ...] = (WHOLE_TRIAL_PHASE,)
        pidx = np.zeros(cls.shape, dtype=np.int64)
    else:
        phase_names = flag_meanings(ph)
        pidx = class_index(ph)
    counts = core.count_classes(pidx, cls, len(phase_names), len(names))
    return xr.DataArray(
        counts,
        dims=(dims.PHASE, kind),
        coords={dims.PHASE: list(phase_names), kind: list(names)},
        name=f"{kind}_count",
        attrs={"long_name": f"number of steps per {kind} class and phase", "kind": kind},
    )


def trial_items(
    features_per_trial: Mapping[str, xr.Dataset] | Sequence[xr.Dataset],
) -> list[tuple[str, xr.Dataset]]:
    """``(trial id, features)`` pairs: a mapping's keys, else ``trial_id`` attributes.

    Positions ``"0"``, ``"1"``, ... replace the ids when any is missing or repeated.
    """
    if isinstance(features_per_trial, Mapping):
        return [(str(k), v) for k, v in features_per_trial.items()]
    items = [(str(f.attrs.get("trial_id", "")), f) for f in features_per_trial]
    ids = [k for k, _ in items]
    if "" in ids or len(set(ids)) != len(ids):
        items = [(str(i), f) for i, (_, f) in enumerate(items)]
    return items


def trials_phase_counts(
    features_per_trial: Mapping[str, xr.Dataset] | Sequence[xr.Dataset],
    phases: Mapping[str, xr.DataArray] | Sequence[xr.DataArray] | None = None,
    *,
    kind: Kind = "direction",
) -> xr.DataArray:
    """Class counts per trial and phase.

    Parameters
    ----------
    features_per_trial : mapping of str to xarray.Dataset, or sequence of them
        Outputs of :func:`trial_features`. Trial ids are the mapping's keys, else
        the ``trial_id`` attributes (positions when missing or repeated).
    phases : mapping or sequence of xarray.DataArray, optional
        Phase labels per trial, as in :func:`phase_counts` (same keys or order).
    kind : {"direction", "orientation"}
        Feature set.

    Returns
    -------
    xarray.DataArray of int64
        Dims ``(trial, phase, kind)``; phases missing from a trial's labels count 0.
    """
    items = trial_items(features_per_trial)
    if not items:
        raise InputError("no trials given", field=dims.TRIAL)
    if phases is None:
        per_trial: list[xr.DataArray | None] = [None] * len(items)
    elif isinstance(phases, Mapping):
        per_trial = [phases[k] for k, _ in items]
    else:
        per_trial = list(phases)
        if len(per_trial) != len(items):
            raise InputError(f"{len(per_trial)} phase labels for {len(items)} trials")
    counts = [
        phase_counts(f, p, kind=kind).expand_dims({dims.TRIAL: [k]})
        for (k, f), p in zip(items, per_trial, strict=True)
    ]
    out = xr.concat(counts, dim=dims.TRIAL, join="outer", fill_value=0)
    return out.astype(np.int64)


def frequencies(counts: xr.DataArray) -> xr.DataArray:
    """Class frequencies ``P(C)`` (or ``P(O)``) per trial and phase.

    Parameters
    ----------
    counts : xarray.DataArray
        Output of :func:`phase_counts` or :func:`trials_phase_counts`; the class
        dimension is ``direction`` or ``orientation``.

    Returns
    -------
    xarray.DataArray of float
        Counts divided by their sum over the class dimension; NaN where a phase
        has no step.
    """
    kind = _class_dim(counts)
    total = counts.sum(kind)
    out = (counts / total.where(total > 0)).rename(f"{kind}_frequency")
    out.attrs = {"long_name": f"frequency of each {kind} class per phase", "kind": kind}
    return out


def _class_dim(counts: xr.DataArray) -> str:
    found = [d for d in counts.dims if d in KINDS]
    if len(found) != 1:
        raise InputError(f"counts need one class dimension of {KINDS}, got {counts.dims}")
    return str(found[0])
