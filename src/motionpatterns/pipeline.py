"""From trials to the arrays of the task model: segment, describe, align.

One function per level, so that each stage stays usable on its own:

* :func:`describe_trial`: one trial -> its phases and its features per step;
* :func:`prepare_task`: all trials of a task -> the model's input Dataset
  (``counts_dir``, ``counts_ori``, ``position``, ``phase_bounds``; see
  :mod:`motionpatterns.model.data`).

The same settings (:data:`DEFAULT_CONFIG`) must describe the training trials and
any trial that is later classified; they are stored with a fitted model.
"""

from __future__ import annotations

import copy
import functools
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import hand_position, is_position_only

#: names of the per-trial phase times in the output of :func:`prepare_task`
PHASE_START = "phase_start"
PHASE_END = "phase_end"
#: (trial, phase) each trial's phase starts in normalised time
PHASE_START_NTIME = "phase_start_ntime"

#: default settings of every stage; user dicts are merged into a copy
DEFAULT_CONFIG: dict[str, dict[str, Any]] = {
    "segment": {
        "grammar": None,  # a name, a grammar dict, or None: from the trial's task
        "n_phases": None,  # position-only trials: number of phases (default 5)
        "names": None,  # position-only trials: phase names
        # kinematic cuts: "speed_minima" or "arclength"; None: arclength for position-only
        # data, speed minima for multi-sensor recordings that lack the grammar's sensors
        "method": None,
        "rules": None,  # thresholds of the multi-sensor rules (phases.DEFAULT_CONFIG)
    },
    "features": {
        "system": "cylindrical",
        "step": None,  # arc-length step in the data's units; None: from the units
        "fraction": None,  # or a fraction of each trial's path length
        "origin": None,  # None: the tracker origin, or the end point for position-only
    },
    "frame": {
        # "absolute", "translation", "translation+scale" or "similarity" (motionpatterns.frame),
        # or a mapping of task to one of them; None: translation+scale for position-only
        # data, absolute for multi-sensor recordings
        "invariance": None,
        "trim_rest": None,  # cut rest before and after the motion; None: position-only data
        # prior sd, degrees, of a turn of a trial in the x-y plane that the task does not
        # decide (translation and translation+scale tasks; integrated out of the shape
        # evidence), or a mapping of task to it; None: motionpatterns.frame.DEFAULT_TURN_SD
        "turn_sd": None,
    },
    "align": {
        # "medoid" or "dba" (DTW); "time": linear time normalisation, no DTW; "phases": each
        # phase mapped linearly onto the trials' mean phase bounds, as a new trial is read
        # (no DTW; the timing within a phase is kept); None: phases for position-only data,
        # medoid else
        "reference": None,
        "band": None,
        "radius": None,
        "derivative": False,
        "n_samples": 100,  # points of the normalised-time grid of the trajectory
    },
}


#: the alignments of position-only tasks that a library learned together chooses between on
#: held-out trials (:meth:`motionpatterns.recognize.MotionLibrary.fit`); the first is the
#: default where it cannot choose
POSITION_ALIGNMENTS = ("phases", "time")


def alignment_reference(reference: Any, position_only: bool) -> Any:
    """The alignment of a task's trials: the setting ``align.reference``, or by default
    :data:`POSITION_ALIGNMENTS`'s first for position-only data and the DTW medoid else."""
    if reference is not None:
        return reference
    return POSITION_ALIGNMENTS[0] if position_only else "medoid"


def merge_config(config: Mapping[str, Mapping[str, Any]] | None) -> dict[str, dict[str, Any]]:
    """:data:`DEFAULT_CONFIG` updated with the user's sections.

    Raises
    ------
    InputError
        An unknown section or key, or a value of the wrong type or out of its
        range (see :func:`check_setting`), naming ``section.key``.
    """
    out = copy.deepcopy(DEFAULT_CONFIG)
    for section, values in (config or {}).items():
        if section not in out:
            raise InputError(f"unknown section; known: {', '.join(out)}", field=section)
        if not isinstance(values, Mapping):
            raise InputError("must be a JSON object", field=section)
        for key, value in values.items():
            if key not in out[section]:
                known = ", ".join(out[section])
                raise InputError(f"unknown key; known: {known}", field=f"{section}.{key}")
            check_setting(section, key, value)
            out[section][key] = value
    f = out["features"]
    if f["step"] is not None and f["fraction"] is not None:
        raise InputError(
            "give features.step or features.fraction, not both", field="features.fraction"
        )
    return out


def _is_number(value: Any) -> bool:
    return (
        isinstance(value, numbers.Real)
        and not isinstance(value, bool | np.bool_)
        and math.isfinite(value)
    )


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def _is_turn_sd(value: Any) -> bool:
    return value is None or (_is_number(value) and 0 <= value <= 90)


def _is_grammar(value: Any) -> bool:
    from motionpatterns.phases.grammar import PhaseGrammar

    return value is None or isinstance(value, str | Mapping | PhaseGrammar)


@functools.cache
def _choices() -> dict[tuple[str, str], tuple[Any, ...]]:
    """The allowed names of the settings that are names (made once: a library's load checks
    every task's settings; the dict is shared and must not be changed)."""
    from motionpatterns.features.core import ORIGINS, SYSTEMS
    from motionpatterns.frame import INVARIANCES
    from motionpatterns.phases.segment import KINEMATIC_METHODS

    return {
        ("segment", "method"): (None, *KINEMATIC_METHODS),
        ("features", "system"): SYSTEMS,
        ("features", "origin"): (None, *ORIGINS),
        ("frame", "invariance"): (None, *INVARIANCES),
        ("align", "reference"): (None, "medoid", "dba", "time", "phases"),
        ("align", "band"): (None, "sakoe_chiba", "itakura"),
    }


def _problem(section: str, key: str, value: Any) -> str | None:
    """What is wrong with ``value`` as ``section.key``, or None."""
    choices = _choices().get((section, key), ())
    shown = ", ".join("null" if c is None else str(c) for c in choices)
    checks: dict[tuple[str, str], tuple[Callable[[Any], bool], str]] = {
        ("segment", "grammar"): (_is_grammar, "a grammar name, a grammar object or null"),
        ("segment", "n_phases"): (
            lambda v: v is None or (_is_int(v) and 1 <= v <= 1000),
            "an integer from 1 to 1000 or null",
        ),
        ("segment", "names"): (
            lambda v: (
                v is None
                or (
                    isinstance(v, list | tuple)
                    and 0 < len(v) <= 1000
                    and all(isinstance(n, str) and n for n in v)
                    and len(set(v)) == len(v)
                )
            ),
            "a list of distinct phase names or null",
        ),
        ("segment", "rules"): (lambda v: v is None or isinstance(v, Mapping), "an object or null"),
        ("features", "step"): (
            lambda v: v is None or (_is_number(v) and v > 0),
            "a positive number (in the data's units) or null",
        ),
        ("features", "fraction"): (
            lambda v: v is None or (_is_number(v) and 0 < v <= 1),
            "a number in (0, 1] or null",
        ),
        ("features", "origin"): (
            lambda v: (
                (isinstance(v, str | type(None)) and v in choices)
                or (
                    isinstance(v, list | tuple | np.ndarray)
                    and np.ndim(v) == 1
                    and len(v) in (2, 3)
                    and all(map(_is_number, v))
                )
            ),
            f"one of {shown}, or a point [x, y] or [x, y, z]",
        ),
        ("frame", "invariance"): (
            lambda v: (
                v in choices
                or (
                    isinstance(v, Mapping)
                    and all(isinstance(t, str) and i in choices for t, i in v.items())
                )
            ),
            f"one of {shown}, or an object of task to one of them",
        ),
        ("frame", "trim_rest"): (lambda v: v is None or isinstance(v, bool), "true, false or null"),
        ("frame", "turn_sd"): (
            lambda v: (
                _is_turn_sd(v)
                or (
                    isinstance(v, Mapping)
                    and all(isinstance(t, str) and _is_turn_sd(x) for t, x in v.items())
                )
            ),
            "a number of degrees from 0 to 90, null, or an object of task to one of them",
        ),
        ("align", "reference"): (
            lambda v: v in choices or (_is_int(v) and v >= 0),
            f"one of {shown}, or the index of a trial",
        ),
        ("align", "radius"): (
            lambda v: v is None or (_is_int(v) and v >= 0),
            "a non-negative integer or null",
        ),
        ("align", "derivative"): (lambda v: isinstance(v, bool), "true or false"),
        ("align", "n_samples"): (
            lambda v: _is_int(v) and 2 <= v <= 100_000,
            "an integer from 2 to 100000",
        ),
    }
    check, wanted = checks.get((section, key), (lambda v: v in choices, f"one of {shown}"))
    try:
        ok = bool(check(value))
    except (TypeError, ValueError):  # an array or object where a name is expected
        ok = False
    if not ok:
        text = repr(value)
        return f"must be {wanted}, got {text if len(text) <= 40 else text[:37] + '...'}"
    return None


def check_setting(section: str, key: str, value: Any) -> None:
    """InputError naming ``section.key`` when ``value`` has the wrong type or range.

    Numbers must be finite JSON numbers (not strings or booleans), names one of
    the known choices; ``segment.rules`` is checked key by key
    (:func:`motionpatterns.phases.rules.make_config`).
    """
    problem = _problem(section, key, value)
    if problem is not None:
        raise InputError(problem, field=f"{section}.{key}")
    if (section, key) == ("segment", "rules") and value is not None:
        from motionpatterns.phases.rules import make_config

        try:
            make_config(value)
        except InputError as exc:
            raise InputError(exc.problem, field=f"segment.rules.{exc.field}") from None


#: trial attribute marking a trial already cut to its motion and put in its frame
FRAMED_ATTR = "mp_frame"


def trim_setting(config: Mapping[str, Mapping[str, Any]], ds: xr.Dataset) -> bool:
    """Whether rest is cut from ``ds`` under ``config`` (None: position-only data)."""
    trim = config["frame"]["trim_rest"]
    return is_position_only(ds) if trim is None else bool(trim)


def prepare_trial(
    ds: xr.Dataset,
    config: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    task: str | None = None,
) -> xr.Dataset:
    """The trial cut to its motion and put in its task's frame (:mod:`motionpatterns.frame`).

    A trial prepared already (attribute ``mp_frame``) is returned as it is.

    Raises
    ------
    InputError
        The hand never moves (naming the trial's file).
    """
    import json

    from motionpatterns.frame import frame_dataset

    if FRAMED_ATTR in ds.attrs:
        return ds
    cfg = merge_config(config)
    name = task if task is not None else str(ds.attrs.get("task", ""))
    t = np.asarray(ds[dims.TIME].values, dtype=float)
    pos = np.asarray(hand_position(ds).transpose(dims.TIME, ...).values, dtype=float)
    found = motion_frame(t, pos, cfg, task=name, position_only=is_position_only(ds))
    if found is None:
        raise InputError(NEVER_MOVES, path=ds.attrs.get("source"), field=dims.POSITION)
    span, frame = found
    moving = ds if span == (0, t.size) else ds.isel({dims.TIME: slice(*span)})
    out = frame_dataset(moving, frame)
    out.attrs[FRAMED_ATTR] = json.dumps(frame.to_dict())
    return out


#: the problem of a trial whose hand never leaves its rest position
NEVER_MOVES = "the hand never moves (every sample is within the rest radius of the first)"


def motion_frame(
    times: NDArray[np.float64],
    positions: NDArray[np.float64],
    config: Mapping[str, Mapping[str, Any]],
    *,
    task: str,
    position_only: bool,
) -> tuple[tuple[int, int], Any] | None:
    """The samples ``[onset, offset)`` of a trial's motion and its frame, in NumPy.

    ``times`` (time,) and the hand path ``positions`` (time, axis) of the trial as
    recorded; ``config`` merged (:func:`merge_config`). Rest is cut where the
    settings say (:func:`trim_setting`, :func:`motionpatterns.frame.motion_span`); the
    frame is that of the motion within ``task``'s invariance
    (:func:`motionpatterns.frame.path_frame`). None when rest is cut and nothing
    else is left.
    """
    from motionpatterns.frame import motion_span, path_frame, resolve_invariance

    invariance = resolve_invariance(config["frame"]["invariance"], task, position_only)
    trim = config["frame"]["trim_rest"]
    span: tuple[int, int] | None = (0, times.size)
    if position_only if trim is None else bool(trim):
        span = motion_span(times, positions)
    if span is None:
        return None
    a, b = span
    return span, path_frame(positions[a:b], invariance, times[a:b])


@dataclass
class TrialDescription:
    """A trial cut into phases and described by its features.

    ``trial`` is the trial as given; ``framed`` the same cut to its motion and
    in its frame (:func:`prepare_trial`), which the features describe.
    """

    trial: xr.Dataset
    segmentation: xr.Dataset  #: output of :func:`motionpatterns.phases.segment`
    features: xr.Dataset  #: output of :func:`motionpatterns.features.trial_features`
    framed: xr.Dataset  #: output of :func:`prepare_trial`

    @property
    def phase_names(self) -> list[str]:
        return [str(p) for p in self.segmentation[dims.PHASE].values]


def describe_trial(
    ds: xr.Dataset,
    config: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    shared: dict[str, Any] | None = None,
) -> TrialDescription:
    """Segment one trial and compute its features per arc-length step.

    ``shared`` (a dict the caller keeps for one trial) lets descriptions of the
    same trial under several settings share what does not depend on the
    segmentation: the framed trial and its step features, computed once per
    frame and feature settings, then labelled by each segmentation.
    """
    import json

    from motionpatterns.features import trial_features
    from motionpatterns.features.dataset import with_phases
    from motionpatterns.phases import segment

    cfg = merge_config(config)
    key = json.dumps([cfg["frame"], cfg["features"]], sort_keys=True, default=str)
    if shared is not None and key in shared:
        framed, steps = shared[key]
    else:
        framed = prepare_trial(ds, cfg)
        f = cfg["features"]
        steps = trial_features(
            framed, system=f["system"], step=f["step"], fraction=f["fraction"], origin=f["origin"]
        )
        if shared is not None:
            shared[key] = (framed, steps)
    s = cfg["segment"]
    # multi-sensor rules have thresholds in the sensors' units: they read the trial as recorded
    seg = segment(
        framed if is_position_only(ds) else ds,
        grammar=s["grammar"],
        config=s["rules"],
        n_phases=s["n_phases"],
        names=s["names"],
        method=s["method"] or ("arclength" if is_position_only(ds) else "speed_minima"),
    )
    return TrialDescription(ds, seg, with_phases(steps, seg["phase_code"]), framed)


@dataclass(frozen=True)
class PathDescription:
    """A position-only trial described in NumPy alone (:func:`describe_path`).

    The arrays of :class:`TrialDescription` that classifying a trial reads: the
    trial cut to its motion and in its frame, its kinematic phases and the
    direction class and phase of each arc-length step.
    """

    times: NDArray[np.float64]  #: (time,) seconds, of the motion
    positions: NDArray[np.float64]  #: (time, axis) the hand path in its frame
    phase_names: tuple[str, ...]
    phase_code: NDArray[np.int16]  #: (time,) phase of each sample
    phase_start: NDArray[np.float64]  #: (phase,) seconds
    phase_end: NDArray[np.float64]  #: (phase,) seconds
    step_phase: NDArray[np.int64]  #: (step,) phase of each step (the sample nearest its end)
    step_class: NDArray[np.int64]  #: (step,) direction class index, -1 for none
    n_classes: int  #: classes of the direction vocabulary
    segmentation: str  #: as the ``segmentation`` attribute of a segmentation

    def counts(self, phases: Sequence[str]) -> NDArray[np.int64]:
        """Steps per (phase, class) for the phases named ``phases``: (phase, class)."""
        from motionpatterns.features.core import count_classes

        c = count_classes(self.step_phase, self.step_class, len(self.phase_names), self.n_classes)
        return c[[self.phase_names.index(p) for p in phases]]

    def bounds(self, phases: Sequence[str]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Start and end (seconds) of the phases named ``phases``."""
        idx = [self.phase_names.index(p) for p in phases]
        return self.phase_start[idx], self.phase_end[idx]


def describes_as_path(ds: xr.Dataset) -> bool:
    """Whether :func:`describe_path` describes ``ds`` as :func:`describe_trial` does: a
    trial of positions alone (no hand sensors, no object tracker), cut kinematically."""
    return is_position_only(ds) and dims.OBJECT_POSITION not in ds.data_vars


def describe_path(
    ds: xr.Dataset,
    config: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    shared: dict[Any, Any] | None = None,
) -> PathDescription | None:
    """:func:`describe_trial` of a position-only trial (:func:`describes_as_path`) in NumPy.

    The same cores on the trial's arrays, with no Dataset built: the motion and
    its frame (:func:`motion_frame`), the direction classes of the arc-length
    steps (:func:`motionpatterns.features.core.path_directions`, the step from the
    positions' units as :func:`motionpatterns.features.trial_features` takes it),
    the kinematic cuts (:func:`motionpatterns.phases.segment.kinematic_boundaries`)
    and each step's phase (the sample nearest its end). None when rest is cut and
    nothing else is left (:func:`prepare_trial` raises then). ``shared`` as in
    :func:`describe_trial`.

    Raises
    ------
    InputError
        Settings or data the description cannot take, naming the trial's file.
    """
    import json

    from motionpatterns.features import core as fcore
    from motionpatterns.phases import rules
    from motionpatterns.phases.grammar import get_grammar
    from motionpatterns.phases.segment import (
        kinematic_boundaries,
        kinematic_names,
        naming_trial,
        phase_times,
    )

    cfg = merge_config(config)
    key = ("path", json.dumps([cfg["frame"], cfg["features"]], sort_keys=True, default=str))
    if shared is not None and key in shared:
        moved = shared[key]
    else:
        moved = _path_steps(ds, cfg)
        if shared is not None:
            shared[key] = moved
    if moved is None:
        return None
    t, pos, res = moved
    s = cfg["segment"]
    method = s["method"] or "arclength"
    with naming_trial(ds):
        g = get_grammar(s["grammar"]) if s["grammar"] is not None else None
        names = kinematic_names(s["n_phases"], s["names"], grammar=g)
        b = kinematic_boundaries(t, pos, len(names), method, rules.make_config(s["rules"]))
    codes = rules.labels_from_boundaries(b)
    start, end = phase_times(t, b)
    step_t = res.time[1:]
    step_phase = codes[fcore.nearest_sample(t, step_t)] if step_t.size else np.zeros(0, int)
    vocab = fcore.direction_vocabulary(pos.shape[-1], cfg["features"]["system"])
    return PathDescription(
        times=t,
        positions=pos,
        phase_names=tuple(names),
        phase_code=codes,
        phase_start=start,
        phase_end=end,
        step_phase=step_phase.astype(np.int64),
        step_class=fcore.code_index(res.codes, np.arange(len(vocab))),
        n_classes=len(vocab),
        segmentation=f"kinematic:{method}",
    )


def _path_steps(ds: xr.Dataset, cfg: Mapping[str, Mapping[str, Any]]) -> Any:
    """The motion's times, framed positions and steps (:func:`describe_path`); None: rest only."""
    from motionpatterns.features import core as fcore
    from motionpatterns.features.dataset import default_step
    from motionpatterns.frame import SCALED_INVARIANCES, SCALED_UNITS

    hand = hand_position(ds).transpose(dims.TIME, ...)
    t = np.asarray(ds[dims.TIME].values, dtype=float)
    pos = np.asarray(hand.values, dtype=float)
    task = str(ds.attrs.get("task", ""))
    found = motion_frame(t, pos, cfg, task=task, position_only=True)
    if found is None:
        return None
    (a, b), frame = found
    t, pos = t[a:b], pos[a:b]
    units = str(hand.attrs.get("units", ""))
    if frame.invariance != "absolute":
        pos = frame.apply(pos)
        if frame.invariance in SCALED_INVARIANCES:
            units = SCALED_UNITS
    f = cfg["features"]
    step, fraction = f["step"], f["fraction"]
    if step is None and fraction is None:
        step, fraction = default_step(units)
    res = fcore.path_directions(
        pos,
        system=f["system"],
        step=step,
        fraction=fraction,
        origin="end" if f["origin"] is None else f["origin"],
        time=t,
    )
    return t, pos, res


def _trial_bounds(
    aligned: xr.Dataset, described: Sequence[TrialDescription]
) -> NDArray[np.float64]:
    """Each trial's inner phase boundaries in normalised time: (trial, phase - 1)."""
    from motionpatterns.align.dataset import to_ntime

    edges = []
    for k, d in enumerate(described):
        starts = d.segmentation["phase_start"].values
        edges.append(to_ntime(aligned, k, starts[1:]))
    return np.asarray(edges, dtype=float).reshape(len(described), -1)


def prepare_task(
    trials: Sequence[xr.Dataset],
    config: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    task: str | None = None,
    trajectory: bool = True,
) -> xr.Dataset:
    """The model's input Dataset for the trials of one task.

    Parameters
    ----------
    trials : sequence of xarray.Dataset
        At least two trials of the task (multi-sensor or position-only, not mixed).
    config : dict, optional
        Sections ``segment``, ``features`` and ``align`` merged into
        :data:`DEFAULT_CONFIG`.
    task : str, optional
        Task name; default: the trials' common ``task`` attribute.
    trajectory : bool
        Align the trials and include ``position`` and ``phase_bounds`` (default
        True); without it only the counts are computed.

    Returns
    -------
    xarray.Dataset
        ``counts_dir`` (trial, phase, direction), ``counts_ori`` (trial, phase,
        orientation; multi-sensor trials only), ``position`` (trial, ntime, axis):
        the hand trajectories after DTW alignment, ``phase_bounds``
        (phase_edge,) in normalised time (the mean of ``phase_start_ntime``
        (trial, phase), each trial's phase starts there), ``phase_start`` and
        ``phase_end`` (trial, phase) in each trial's own seconds; attrs ``task``,
        ``config`` (JSON), and ``segmentation`` and ``grammar`` of the first trial's segmentation.
    """
    import json

    from motionpatterns.align import align_trials
    from motionpatterns.align.core import increasing_bounds
    from motionpatterns.align.dataset import PHASE_BOUNDS_ATTR
    from motionpatterns.features import trials_phase_counts
    from motionpatterns.model.data import COUNTS_DIR, COUNTS_ORI, PHASE_BOUNDS, PHASE_EDGE

    if len(trials) < 2:
        raise InputError(f"a task needs at least 2 trials, got {len(trials)}", field="trials")
    kinds = {is_position_only(ds) for ds in trials}
    if len(kinds) > 1:
        raise InputError("mix of position-only and multi-sensor trials", field="trials")
    if task is None:
        names = {str(ds.attrs.get("task", "")) for ds in trials}
        if len(names) != 1:
            raise InputError(f"trials of several tasks: {sorted(names)}", field="task")
        task = names.pop()
    cfg = merge_config(config)
    from motionpatterns._progress import progress

    described = [describe_trial(ds, cfg) for ds in progress(trials, desc=f"{task}: trials")]
    phase_names = described[0].phase_names
    for d in described[1:]:
        if d.phase_names != phase_names:
            raise InputError(
                f"phases {d.phase_names} differ from {phase_names}",
                path=d.trial.attrs.get("source"),
                field=dims.PHASE,
            )
    ids = [str(d.trial.attrs.get("trial_id", k)) for k, d in enumerate(described)]
    feats = dict(zip(ids, (d.features for d in described), strict=True))
    labels = dict(zip(ids, (d.segmentation["phase_code"] for d in described), strict=True))
    out = xr.Dataset()
    out[COUNTS_DIR] = trials_phase_counts(feats, labels, kind="direction").sel(
        {dims.PHASE: phase_names}
    )
    position_only = kinds.pop()
    if not position_only:
        out[COUNTS_ORI] = trials_phase_counts(feats, labels, kind="orientation").sel(
            {dims.PHASE: phase_names}
        )
    if trajectory:
        a = cfg["align"]
        aligned = align_trials(
            [d.framed for d in described],
            reference=alignment_reference(a["reference"], position_only),
            band=a["band"],
            radius=a["radius"],
            derivative=a["derivative"],
            n_samples=a["n_samples"],
            phase_starts=[d.segmentation["phase_start"].values for d in described],
        )
        pos = hand_position(aligned).transpose(dims.TRIAL, dims.NTIME, dims.AXIS)
        out[dims.POSITION] = pos.assign_coords({dims.TRIAL: ids}).drop_vars(
            [c for c in pos.coords if c not in (dims.TRIAL, dims.NTIME, dims.AXIS)]
        )
        if PHASE_BOUNDS_ATTR in aligned.attrs:  # registered: every trial's are these exactly
            registered = np.asarray(aligned.attrs[PHASE_BOUNDS_ATTR], dtype=float)[1:-1]
            inner = np.tile(registered, (len(described), 1))
        else:
            inner = _trial_bounds(aligned, described)
        out[PHASE_BOUNDS] = xr.DataArray(increasing_bounds(inner.mean(axis=0)), dims=(PHASE_EDGE,))
        out[PHASE_START_NTIME] = xr.DataArray(
            np.concatenate([np.zeros((len(ids), 1)), inner], axis=1),
            dims=(dims.TRIAL, dims.PHASE),
            coords={dims.TRIAL: ids, dims.PHASE: phase_names},
            attrs={"long_name": "phase start in normalised time (the alignment's)"},
        )
    out[PHASE_START] = xr.DataArray(
        np.stack([d.segmentation["phase_start"].values for d in described]),
        dims=(dims.TRIAL, dims.PHASE),
        coords={dims.TRIAL: ids, dims.PHASE: phase_names},
        attrs={"units": "s", "long_name": "phase start in the trial's own time"},
    )
    out[PHASE_END] = xr.DataArray(
        np.stack([d.segmentation["phase_end"].values for d in described]),
        dims=(dims.TRIAL, dims.PHASE),
        coords={dims.TRIAL: ids, dims.PHASE: phase_names},
        attrs={"units": "s", "long_name": "phase end in the trial's own time"},
    )
    first = described[0].segmentation.attrs
    out.attrs = {
        "task": task,
        "config": json.dumps(cfg),
        "segmentation": str(first.get("segmentation", "")),
        "grammar": str(first.get("grammar", "")),
    }
    return out
