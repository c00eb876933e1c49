"""Phase segmentation of trials (xarray layer over :mod:`motionpatterns.phases.rules`).

:func:`segment` cuts a multi-sensor trial into the action phases of a
:class:`~motionpatterns.phases.grammar.PhaseGrammar` from its tactile force and
object tracker; a position-only trial (or one missing a sensor the grammar
needs) goes to the kinematic fallback :func:`segment_kinematic`.

The result is a Dataset on the trial's ``time`` with

- ``phase_code`` (time,) int16 codes (index into the ``phase`` coordinate), with
  CF ``flag_values`` / ``flag_meanings``; the name ``phase`` is taken by the
  dimension of the boundaries;
- ``phase_start``, ``phase_end`` (phase,) seconds, coordinate ``phase`` holding
  the phase names. ``phase_end`` of a phase is ``phase_start`` of the next; an
  empty (optional) phase has ``phase_start == phase_end``; the last phase ends
  at the last sample.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import hand_position, is_position_only
from motionpatterns.phases import rules
from motionpatterns.phases.grammar import GRAMMARS, PhaseGrammar, get_grammar

KINEMATIC_METHODS = ("speed_minima", "arclength")
#: name of the per-sample phase variable (``phase`` itself is the dimension of the boundaries)
PHASE_CODE = "phase_code"


def _times(ds: xr.Dataset) -> np.ndarray:
    if dims.TIME not in ds.coords:
        raise InputError("missing time coordinate", path=ds.attrs.get("source"), field=dims.TIME)
    t = np.asarray(ds[dims.TIME].values, dtype=float)
    if t.size == 0:
        raise InputError("trial has no samples", path=ds.attrs.get("source"), field=dims.TIME)
    return t


def phase_times(t: np.ndarray, boundaries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (seconds) of each phase from sample boundaries (phase + 1,): (phase,) each.

    A phase starts at its first sample and ends at the next phase's first sample
    (the last phase at the last sample).
    """
    b = np.asarray(boundaries, dtype=int)
    n = t.size
    start = t[np.minimum(b[:-1], n - 1)]
    end = np.where(b[1:] < n, t[np.minimum(b[1:], n - 1)], t[-1])
    return start, end


def kinematic_boundaries(
    t: np.ndarray, position: np.ndarray, n_phases: int, method: str, config: Mapping[str, float]
) -> np.ndarray:
    """Sample boundaries (phase + 1,) of the kinematic cuts of a hand path (time, axis).

    ``method`` and ``config`` (merged, :func:`~motionpatterns.phases.rules.make_config`)
    as in :func:`segment_kinematic`.
    """
    if method == "speed_minima":
        return rules.speed_minima_cuts(
            t, position, n_phases, config["kinematic_smoothing_s"], config["min_prominence"]
        )
    if method == "arclength":
        return rules.arclength_cuts(position, n_phases, t)
    raise InputError(f"unknown method {method!r}; use one of {KINEMATIC_METHODS}", field="method")


def phases_dataset(
    t: np.ndarray,
    boundaries: np.ndarray,
    names: Sequence[str],
    attrs: Mapping[str, Any] | None = None,
) -> xr.Dataset:
    """The output Dataset of a segmentation from sample boundaries.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times, seconds.
    boundaries : ndarray of int, shape (len(names) + 1,)
        As in :func:`motionpatterns.phases.rules.fit_boundaries`.
    names : sequence of str
        Phase names.
    attrs : mapping, optional
        Dataset attributes.
    """
    b = np.asarray(boundaries, dtype=int)
    names = [str(x) for x in names]
    codes = rules.labels_from_boundaries(b)
    start, end = phase_times(t, b)
    flag_attrs = {
        "long_name": "action phase",
        "flag_values": np.arange(len(names), dtype=np.int16),
        "flag_meanings": " ".join(names),
    }
    return xr.Dataset(
        {
            PHASE_CODE: ((dims.TIME,), codes, flag_attrs),
            "phase_start": ((dims.PHASE,), start, {"units": "s", "long_name": "phase start"}),
            "phase_end": ((dims.PHASE,), end, {"units": "s", "long_name": "phase end"}),
        },
        coords={dims.TIME: (dims.TIME, t, {"units": "s"}), dims.PHASE: names},
        attrs=dict(attrs or {}),
    )


def kinematic_names(
    n_phases: int | None,
    names: Sequence[str] | None,
    default_n: int = 5,
    *,
    grammar: PhaseGrammar | None = None,
) -> list[str]:
    """The phase names of kinematic cuts: ``names`` checked, else the phases of ``grammar``
    (when ``n_phases`` is not given either), else ``phase_1`` .. ``phase_<n>``."""
    if names is None and n_phases is None and grammar is not None:
        names = grammar.phase_names
    if names is not None:
        names = [str(x) for x in names]
        if n_phases is not None and n_phases != len(names):
            raise InputError(
                f"n_phases is {n_phases} but {len(names)} names were given", field="names"
            )
        if len(set(names)) != len(names) or any(not x for x in names):
            raise InputError("phase names must be unique and non-empty", field="names")
        if not names:
            raise InputError("at least one phase name is needed", field="names")
        return names
    k = default_n if n_phases is None else int(n_phases)
    if k < 1:
        raise InputError(f"must be >= 1, got {n_phases}", field="n_phases")
    return [f"phase_{i + 1}" for i in range(k)]


def segment_kinematic(
    ds: xr.Dataset,
    n_phases: int | None = None,
    names: Sequence[str] | None = None,
    method: str = "speed_minima",
    config: Mapping[str, float] | None = None,
) -> xr.Dataset:
    """Segment a trial from its hand trajectory alone.

    Parameters
    ----------
    ds : xarray.Dataset
        A trial; :func:`~motionpatterns.io.format.hand_position` gives the path
        (``position`` of a position-only trial, else the grasp centre).
    n_phases : int, optional
        Number of phases (default 5, or ``len(names)``).
    names : sequence of str, optional
        Phase names (default ``phase_1`` .. ``phase_<n>``).
    method : {"speed_minima", "arclength"}
        ``"speed_minima"`` cuts at the ``n - 1`` most prominent minima of the
        smoothed speed (then at curvature maxima if there are too few minima);
        ``"arclength"`` cuts into ``n`` pieces of equal path length.
    config : mapping, optional
        Overrides of :data:`~motionpatterns.phases.rules.DEFAULT_CONFIG`
        (``kinematic_smoothing_s``, ``min_prominence``).

    Returns
    -------
    xarray.Dataset
        ``phase_code``, ``phase_start``, ``phase_end`` as described in the module.
    """
    cfg = rules.make_config(config)
    names = kinematic_names(n_phases, names)
    t = _times(ds)
    pos = np.asarray(hand_position(ds).transpose(dims.TIME, ...).values, dtype=float)
    b = kinematic_boundaries(t, pos, len(names), method, cfg)
    return phases_dataset(
        t, b, names, {"segmentation": f"kinematic:{method}", "grammar": "", "events": ""}
    )


def missing_variables(ds: xr.Dataset, grammar: PhaseGrammar) -> list[str]:
    """Variables a grammar needs that the trial lacks (or holds only as NaN)."""
    out = []
    for v in grammar.required_variables:
        if v not in ds.data_vars or not np.isfinite(np.asarray(ds[v].values, dtype=float)).any():
            out.append(v)
    return out


def _resolve(ds: xr.Dataset, grammar: str | PhaseGrammar | Mapping[str, Any] | None):
    if grammar is None:
        task = str(ds.attrs.get("task", ""))
        return GRAMMARS.get(task, GRAMMARS["default"])
    return get_grammar(grammar)


def signals_of(ds: xr.Dataset, config: Mapping[str, float] | None = None) -> rules.Signals:
    """:class:`~motionpatterns.phases.rules.Signals` of a multi-sensor trial."""
    cfg = rules.make_config(config)
    t = _times(ds)
    force = obj = None
    if dims.TACTILE_FORCE in ds.data_vars:
        f = ds[dims.TACTILE_FORCE].transpose(dims.TIME, ...)
        vals = np.asarray(f.values, dtype=float).reshape(t.size, -1)
        allnan = ~np.isfinite(vals).any(axis=1)
        force = np.where(allnan, np.nan, np.nansum(vals, axis=1))
    if dims.OBJECT_POSITION in ds.data_vars:
        o = ds[dims.OBJECT_POSITION]
        if dims.AXIS in o.dims:
            axes = [str(a) for a in o[dims.AXIS].values]
            if all(a in axes for a in dims.AXES_3D):
                o = o.sel({dims.AXIS: list(dims.AXES_3D)})
        obj = np.asarray(o.transpose(dims.TIME, ...).values, dtype=float)
    return rules.Signals(
        t, force, obj, cfg["smoothing_s"], cfg["velocity_smoothing_s"], cfg["median_s"]
    )


@contextlib.contextmanager
def naming_trial(ds: xr.Dataset) -> Iterator[None]:
    """An InputError about the trial's data that names no file names the trial's file."""
    try:
        yield
    except InputError as e:
        source = ds.attrs.get("source")
        if e.path is not None or not source:
            raise
        raise InputError(e.problem, path=source, line=e.line, field=e.field) from None


def segment(
    ds: xr.Dataset,
    grammar: str | PhaseGrammar | Mapping[str, Any] | None = None,
    config: Mapping[str, float] | None = None,
    *,
    n_phases: int | None = None,
    names: Sequence[str] | None = None,
    method: str = "speed_minima",
    fallback: bool = True,
) -> xr.Dataset:
    """Segment a trial into action phases.

    Multi-sensor trials are cut at the grammar's events, each located from the
    tactile force and the object tracker (first contact, lift-off, end of the
    rise, set-down, let-go; see :data:`~motionpatterns.phases.grammar.PREDICATES`)
    and refined to the onset by a hinge fit; the detections are then projected
    onto the nearest boundaries the grammar allows, so the output never has a
    phase out of order, repeated, or a required phase empty.

    Parameters
    ----------
    ds : xarray.Dataset
        A trial of the recording format.
    grammar : str, PhaseGrammar or dict, optional
        A built-in grammar name, a grammar, or its dict form. By default the
        built-in grammar of ``ds.attrs["task"]``, else ``"default"``.
    config : mapping, optional
        Overrides of :data:`~motionpatterns.phases.rules.DEFAULT_CONFIG`.
    n_phases, names : optional
        Phases of the kinematic fallback. For a position-only trial with no
        grammar given the default is 5 phases ``phase_1`` .. ``phase_5``; when a
        grammar is given, its phase names.
    method : {"speed_minima", "arclength"}
        Method of the kinematic fallback.
    fallback : bool
        Use the kinematic fallback for position-only trials and for trials
        missing a sensor the grammar needs; when False such trials raise.

    Returns
    -------
    xarray.Dataset
        ``phase_code`` (time,), ``phase_start`` and ``phase_end`` (phase,) in
        seconds; attributes ``segmentation`` (``"rules"`` or
        ``"kinematic:<method>"``), ``grammar``, ``events`` (event names) and, for
        rule-based segmentation, ``event_time`` (seconds of each event, in
        order) and ``rule_agreement`` (fraction of samples whose phase's sensor
        states hold).

    Raises
    ------
    InputError
        For a bad grammar or config, a trial without time or samples, or a
        missing sensor with ``fallback=False``.
    """
    position_only = is_position_only(ds) and dims.OBJECT_POSITION not in ds.data_vars
    if position_only:
        g = get_grammar(grammar) if grammar is not None else None
    else:
        g = _resolve(ds, grammar)
    missing = ["tactile_force/object_position"] if g is None else missing_variables(ds, g)
    if missing:
        if not fallback:
            raise InputError(
                "trial lacks a sensor the grammar needs",
                path=ds.attrs.get("source"),
                field=missing[0],
            )
        with naming_trial(ds):
            names = kinematic_names(n_phases, names, grammar=g)
            out = segment_kinematic(ds, None, names, method, config)
        if g is not None:
            out.attrs["grammar"] = g.name
        return out
    assert g is not None  # without a grammar, a sensor is missing
    cfg = rules.make_config(config)
    with naming_trial(ds):
        sig = signals_of(ds, cfg)
        b, _ = rules.segment_signals(sig, g, cfg)
    t = sig.t
    labels = rules.labels_from_boundaries(b)
    ev = np.where(b[1:-1] < t.size, t[np.minimum(b[1:-1], t.size - 1)], t[-1])
    attrs = {
        "segmentation": "rules",
        "grammar": g.name,
        "events": " ".join(g.event_names),
        "event_time": ev.astype(float),
        "rule_agreement": rules.rule_agreement(sig, g, labels, cfg),
    }
    return phases_dataset(t, b, g.phase_names, attrs)


__all__ = [
    "KINEMATIC_METHODS",
    "PHASE_CODE",
    "kinematic_boundaries",
    "kinematic_names",
    "missing_variables",
    "naming_trial",
    "phase_times",
    "phases_dataset",
    "segment",
    "segment_kinematic",
]
