"""A library of learned tasks: the fitted model plus how its trials were described.

:class:`MotionLibrary` chains :func:`motionpatterns.pipeline.prepare_task` and the
hierarchical model (:class:`motionpatterns.model.TaskLibrary`). It keeps what a
new trial needs to be described exactly as the training trials were: the
pipeline configuration and, per task, its phase names and phase grammar.

Tasks with different phase structures (a push has no lift) share one model: the
``phase`` coordinate of the model is the union of the tasks' phases, merged in
grammar order, and a task's trials have zero counts in the phases it does not
have (a Dirichlet-multinomial with ``n = 0`` contributes nothing), so those
parameters keep their prior and are never used for that task. The trajectory
part needs the same number of pieces for every task: a task with fewer phases
has its longest pieces halved until it has as many knots as the union.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError, ModelFileError, MotionPatternsError
from motionpatterns.io.format import RECORDED_AXES
from motionpatterns.model.methods import DEFAULT_METHOD, check_method
from motionpatterns.pipeline import merge_config, prepare_task
from motionpatterns.recognize.core import DEFAULT_MAX_DRAWS, draw_indices
from motionpatterns.recognize.shape import DEFAULT_SHAPE_TEMPER

if TYPE_CHECKING:
    from motionpatterns.model import TaskLibrary
    from motionpatterns.model.data import PackedData

#: posterior attributes holding the library's description settings
LIBRARY_ATTR = "mp_library"
LIBRARY_HASH_ATTR = "mp_library_sha256"


def merge_phase_orders(orders: Sequence[Sequence[str]]) -> list[str]:
    """Union of phase sequences that keeps every sequence's order.

    A phase seen for the first time is placed right after the phase that
    precedes it in its own sequence. Raises when two sequences order two phases
    in opposite ways.
    """
    out: list[str] = []
    for seq in orders:
        prev = -1
        for name in seq:
            if name in out:
                i = out.index(name)
                if i < prev:
                    raise InputError(
                        f"phase orders conflict at '{name}': {list(seq)} vs {out}", field=dims.PHASE
                    )
                prev = i
            else:
                out.insert(prev + 1, name)
                prev += 1
    return out


def _knots(bounds: np.ndarray, n_pieces: int) -> np.ndarray:
    """Phase bounds with the longest pieces halved until there are ``n_pieces``."""
    b = np.asarray(bounds, dtype=float)
    while b.size - 1 < n_pieces:
        i = int(np.argmax(np.diff(b)))
        b = np.insert(b, i + 1, 0.5 * (b[i] + b[i + 1]))
    return b


def _to_union(data: xr.Dataset, phases: list[str]) -> xr.Dataset:
    from motionpatterns.model.data import COUNTS_DIR, COUNTS_ORI, PHASE_BOUNDS, PHASE_EDGE

    counts = [v for v in (COUNTS_DIR, COUNTS_ORI) if v in data]
    out = data.reindex({dims.PHASE: phases}, fill_value=dict.fromkeys(counts, 0))
    if PHASE_BOUNDS in out:
        knots = _knots(out[PHASE_BOUNDS].values, len(phases))
        out = out.drop_vars(PHASE_BOUNDS)
        out[PHASE_BOUNDS] = xr.DataArray(knots, dims=(PHASE_EDGE,))
    return out


def task_datasets(packed) -> dict[str, xr.Dataset]:
    """The model inputs of each task, rebuilt from the packed arrays of a fit."""
    from motionpatterns.model.data import COUNT_KINDS, PHASE_BOUNDS, PHASE_EDGE

    c = packed.coords
    out: dict[str, xr.Dataset] = {}
    for g, task in enumerate(c[dims.TASK]):
        rows = np.flatnonzero(packed.task_of_trial == g)
        labels = [c[dims.TRIAL][r].split("/", 1)[-1] for r in rows]
        ds = xr.Dataset()
        for kind, (name, fdim) in COUNT_KINDS.items():
            if kind in packed.counts:
                ds[name] = xr.DataArray(
                    packed.counts[kind][rows],
                    dims=(dims.TRIAL, dims.PHASE, fdim),
                    coords={dims.TRIAL: labels, dims.PHASE: c[dims.PHASE], fdim: c[fdim]},
                )
        if packed.has_trajectory:
            grid = np.unique(packed.t_obs[np.isin(packed.trial_of_obs, rows)])
            pos = np.full((rows.size, grid.size, packed.y.shape[1]), np.nan)
            for k, r in enumerate(rows):
                sel = packed.trial_of_obs == r
                pos[k, np.searchsorted(grid, packed.t_obs[sel])] = packed.y[sel]
            ds[dims.POSITION] = xr.DataArray(
                pos,
                dims=(dims.TRIAL, dims.NTIME, dims.AXIS),
                coords={dims.TRIAL: labels, dims.NTIME: grid, dims.AXIS: c[dims.AXIS]},
            )
            ds[PHASE_BOUNDS] = xr.DataArray(packed.phase_bounds[g], dims=(PHASE_EDGE,))
        out[str(task)] = ds
    return out


def _timing(trials: Sequence[xr.Dataset], data: xr.Dataset) -> dict[str, Any]:
    """Mean duration (and spread of its log), end point and phase bounds of a task's trials.

    ``bounds`` are the phase bounds of the trajectory model (normalised time of
    the alignment); ``time_bounds`` the same from each trial's clock time
    normalised by its duration, which places the phases of a trial in progress;
    ``phase_times`` each trial's seconds from its first sample to each of its
    phases and to its end (the timings a trial in progress is read at under a
    task registered phase by phase, :func:`~motionpatterns.recognize.classify.phase_times`).
    """
    from motionpatterns.io.format import hand_position
    from motionpatterns.model.data import PHASE_BOUNDS
    from motionpatterns.pipeline import PHASE_START

    t0 = np.array([float(ds[dims.TIME].values[0]) for ds in trials])
    t1 = np.array([float(ds[dims.TIME].values[-1]) for ds in trials])
    dur = np.maximum(t1 - t0, 1e-9)
    since = np.asarray(data[PHASE_START].values) - t0[:, None]  # (trial, phase) seconds
    starts = since / dur[:, None]
    time_bounds = np.concatenate([[0.0], np.mean(starts[:, 1:], axis=0), [1.0]])
    time_bounds = np.maximum.accumulate(np.clip(time_bounds, 0.0, 1.0))
    end = np.mean([hand_position(ds).isel({dims.TIME: -1}).values for ds in trials], axis=0)
    bounds = np.asarray(data[PHASE_BOUNDS].values) if PHASE_BOUNDS in data else time_bounds
    log_sd = float(np.std(np.log(dur), ddof=1)) if dur.size > 1 else 0.0
    seconds = np.clip(since[:, 1:], 0.0, dur[:, None])
    phase_times = np.concatenate([np.zeros((dur.size, 1)), seconds, dur[:, None]], axis=1)
    return {
        "duration": float(dur.mean()),
        "log_duration_sd": log_sd,
        "end": [float(v) for v in end],
        "bounds": [float(v) for v in bounds],
        "time_bounds": [float(v) for v in time_bounds],
        "phase_times": np.maximum.accumulate(phase_times, axis=1).round(6).tolist(),
    }


def _mode_bounds(data: xr.Dataset, modes: NDArray[np.int64]) -> list[list[float]]:
    """The phase bounds (normalised time) of each mode of a task: its trials' mean."""
    from motionpatterns.align.core import increasing_bounds
    from motionpatterns.pipeline import PHASE_START_NTIME

    starts = np.asarray(data[PHASE_START_NTIME].values, dtype=float)
    return [
        [float(v) for v in increasing_bounds(starts[modes == m, 1:].mean(axis=0))]
        for m in range(int(modes.max()) + 1)
    ]


def mode_bounds(library: MotionLibrary, task: str) -> list[NDArray[np.float64]]:
    """The phase bounds a task's shape is read with, per mode (normalised time).

    A task with several modes (:mod:`motionpatterns.recognize.modes`) reads each
    mode at its own trials' mean phase bounds: its ways of moving pass their
    phases at their own times, and a trial of one way is read where that way's
    trials were. A task of one mode (or a file without them) reads all at the
    task's bounds.
    """
    timing = library.task_timing_[task]
    n_modes = max(library.task_modes_.get(task, [0])) + 1
    bounds = np.asarray(timing["bounds"], dtype=float)
    stored = timing.get("mode_bounds")
    if n_modes == 1 or stored is None:
        return [bounds] * n_modes
    out = [np.asarray(b, dtype=float) for b in stored]
    if len(out) != n_modes or any(
        b.shape != bounds.shape or np.any(np.diff(b) <= 0) or b[0] != 0.0 or b[-1] != 1.0
        for b in out
    ):
        raise ValueError(
            f"task '{task}': task_timing mode_bounds must hold {n_modes} increasing rows "
            f"of {bounds.size} bounds from 0 to 1"
        )
    return out


def _training_points(
    trials: Sequence[xr.Dataset],
    data: xr.Dataset,
    bounds: Sequence[NDArray[np.float64]],
) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """Each training trial read at the task's shape comparison points of each mode's
    bounds (:func:`mode_bounds`): per trial, (u, positions) per mode."""
    from motionpatterns.io.format import hand_position
    from motionpatterns.pipeline import PHASE_END, PHASE_START
    from motionpatterns.recognize.shape import full_positions

    out = []
    for r, ds in enumerate(trials):
        pos = hand_position(ds).transpose(dims.TIME, ...).values
        per_mode = []
        for b in bounds:
            u, _, pts = full_positions(
                ds[dims.TIME].values,
                pos,
                b,
                data[PHASE_START].values[r],
                data[PHASE_END].values[r],
            )
            per_mode.append((u, pts))
        out.append(per_mode)
    return out


def _trial_frames(framed: Sequence[xr.Dataset]) -> list[dict[str, Any]]:
    """The frame of each prepared trial (:func:`motionpatterns.pipeline.prepare_trial`)."""
    from motionpatterns.pipeline import FRAMED_ATTR

    return [json.loads(ds.attrs[FRAMED_ATTR]) for ds in framed]


def _mean_frame(frames: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The mean of trials' frames: where, how large and how turned they were made.

    It maps the task's curves, learned in the canonical frame, back to the data's
    units for display (:meth:`MotionLibrary.generalized`).
    """
    rot = np.mean([np.asarray(f["rotation"], dtype=float) for f in frames], axis=0)
    u, _, vt = np.linalg.svd(rot)  # the rotation nearest to the mean
    return {
        "invariance": frames[0]["invariance"],
        "center": np.mean([f["center"] for f in frames], axis=0).tolist(),
        "scale": float(np.exp(np.mean([np.log(f["scale"]) for f in frames]))),
        "rotation": (u @ vt).tolist(),
    }


#: pieces per phase of the trajectory of position-only data (handwriting, pointing): its
#: phases are equal arc-length pieces, each with several turns
POSITION_SEGMENTS_PER_PHASE = 3


def _model_settings(
    model_config: Mapping[str, Any] | None, trials_by_task: Mapping[str, Sequence[xr.Dataset]]
) -> dict[str, Any]:
    """The model settings given, with the pieces per phase of position-only data by default."""
    from motionpatterns.io.format import is_position_only

    out = dict(model_config or {})
    first = next((ts[0] for ts in trials_by_task.values() if len(ts)), None)
    if "segments_per_phase" not in out and first is not None and is_position_only(first):
        out["segments_per_phase"] = POSITION_SEGMENTS_PER_PHASE
    return out


#: the frame of tasks in files without one: positions as recorded, rest kept
_ABSOLUTE = {"invariance": "absolute", "trim_rest": False}
#: the estimator's hyperparameters (``__init__``'s arguments), not fitted state
_HYPERPARAMETERS = ("config", "model_config", "sampler_config", "trajectory", "method", "max_modes")


class MotionLibrary:
    """Learned tasks that new trials are matched against and classified into.

    Parameters
    ----------
    config : dict, optional
        Pipeline settings (:data:`motionpatterns.pipeline.DEFAULT_CONFIG`).
    model_config, sampler_config : dict, optional
        Settings of :class:`motionpatterns.model.TaskLibrary`.
    trajectory : bool
        Include the piecewise-quadratic trajectory in the model (default True).
    method : {"nuts", "fast"}
        ``"nuts"`` (default): the hierarchical model sampled with NUTS (seconds to
        minutes); ``"fast"``: the empirical-Bayes approximation of
        :mod:`motionpatterns.model.fast` (about a second), labelled approximate.

    Attributes
    ----------
    model_ : motionpatterns.model.TaskLibrary
        The fitted model.
    task_phases_ : dict of str to list of str
        Each task's phases, in order.
    task_grammar_ : dict of str to dict or None
        Each task's phase grammar (``PhaseGrammar.to_dict()``), None for tasks
        segmented kinematically (position-only trials).
    data_ : dict of str to xarray.Dataset
        The model inputs of each task, in the task's own phases.
    train_groups_ : dict of str to list of str or None
        The subject of each training trial of a task whose trials name several
        subjects: a new trial is then predicted, and held out for calibration,
        as a new subject's (:func:`motionpatterns.recognize.shape.trial_spread`).
        None where each trial is held out alone.
    """

    # caches of :mod:`motionpatterns.recognize.classify`, set when first needed
    _count_cache: tuple[tuple[Any, ...], dict[str, dict[str, np.ndarray]]]
    _shape_cache: tuple[tuple[Any, ...], dict[str, Any]]
    _count_tables: tuple[Any, Any]
    _config_cache: tuple[tuple[Any, ...], dict[str, Any]]
    _threshold_cache: tuple[tuple[Any, ...], dict[str, dict[str, float]]]
    _stack_cache: tuple[Any, Any]
    _edges_cache: tuple[Any, list[np.ndarray]]
    _spread_cache: tuple[Any, dict[str, int], np.ndarray, np.ndarray]

    #: whether ``fit`` chooses the evidence weights and tempers on held-out trials (a library
    #: learned only to serve a sampled one's choice takes that one's: ``weights``)
    _choose_weights: bool = True

    def __init__(
        self,
        config: Mapping[str, Mapping[str, Any]] | None = None,
        model_config: Mapping[str, Any] | None = None,
        sampler_config: Mapping[str, Any] | None = None,
        trajectory: bool = True,
        method: str = DEFAULT_METHOD,
        max_modes: int = 3,
    ) -> None:
        self.config = config
        self.model_config = model_config
        self.sampler_config = sampler_config
        self.trajectory = trajectory
        self.method = method
        self.max_modes = max_modes

    # -- learning ---------------------------------------------------------------
    def _prepare(self, task: str, trials: Sequence[xr.Dataset]) -> xr.Dataset:
        from motionpatterns.frame import resolve_invariance, resolve_turn_sd
        from motionpatterns.io.format import hand_position, is_position_only, recorded_axes
        from motionpatterns.pipeline import alignment_reference, prepare_trial, trim_setting

        cfg = merge_config(self.config)
        position_only = bool(trials) and is_position_only(trials[0])
        # a learned task is described again as it was aligned; a new one as the setting, the
        # library's choice (fit) or the library's other tasks (all alike) say
        reference = self.task_align_.get(task)
        if reference is None:
            reference = cfg["align"]["reference"]
        choice = getattr(self, "alignment_choice_", None)
        if reference is None and choice is not None:
            reference = choice["reference"]
        others = {v for t, v in self.task_align_.items() if t != task and v is not None}
        if reference is None and len(others) == 1:
            reference = others.pop()
        cfg["align"]["reference"] = alignment_reference(reference, position_only)
        self.task_align_[task] = cfg["align"]["reference"]
        invariance = resolve_invariance(cfg["frame"]["invariance"], task, position_only)
        line = bool(trials) and all(recorded_axes(ds) == 1 for ds in trials)
        cfg["frame"] = {
            "invariance": invariance,
            "trim_rest": bool(trials) and trim_setting(cfg, trials[0]),
            "turn_sd": resolve_turn_sd(cfg["frame"]["turn_sd"], task, invariance, line=line),
        }
        framed = [prepare_trial(ds, cfg, task=task) for ds in trials]
        data = prepare_task(framed, cfg, task=task, trajectory=self.trajectory)
        if data.attrs["segmentation"].startswith("kinematic"):
            grammar = None
        else:
            from motionpatterns.phases import get_grammar

            grammar = get_grammar(data.attrs["grammar"]).to_dict()
        self.units_ = str(hand_position(trials[0]).attrs.get("units", ""))
        self.task_phases_[task] = [str(p) for p in data[dims.PHASE].values]
        self.task_grammar_[task] = grammar
        frames = _trial_frames(framed)
        self.task_frame_[task] = {**cfg["frame"], "mean": _mean_frame(frames), "trials": frames}
        if line:  # paths along one axis: the task's curve and band are given on it alone
            self.task_frame_[task][RECORDED_AXES] = dims.AXES_2D[0]
        self.data_[task] = data
        self.task_timing_[task] = _timing(framed, data)
        if dims.POSITION in data:
            from motionpatterns.recognize.modes import split_modes

            modes = split_modes(data[dims.POSITION].values, max_modes=int(self.max_modes))
            self.task_modes_[task] = [int(m) for m in modes]
            if modes.max() > 0:
                self.task_timing_[task]["mode_bounds"] = _mode_bounds(data, modes)
        self._train_points[task] = _training_points(framed, data, mode_bounds(self, task))
        from motionpatterns.recognize.unknown import held_out_groups

        self.train_groups_[task] = held_out_groups([ds.attrs.get("subject", "") for ds in trials])
        return data

    def _trial_curves(self, task: str):
        """Basis edges, continuity, training-trial coefficients and noise of a task."""
        from motionpatterns.model.basis import trial_coefficients
        from motionpatterns.recognize.shape import NOISE_FLOOR

        packed = self.model_.packed
        g = list(packed.coords[dims.TASK]).index(task)
        cache = getattr(self, "_edges_cache", None)
        if cache is None or cache[0] is not packed:
            cache = (packed, self.model_.edges(packed))  # every task's at once
            self._edges_cache = cache
        edges = cache[1][g]
        cont = str(self.model_.model_config["continuity"])
        rows = np.flatnonzero(packed.task_of_trial == g)
        sel = np.isin(packed.trial_of_obs, rows)
        coefs = trial_coefficients(
            packed.t_obs[sel], packed.y[sel], packed.trial_of_obs[sel], edges, cont
        )
        at, noise_sd, trial_var = self._spread_means()
        y = np.asarray(packed.y[sel], dtype=float)
        size = float(np.sqrt(((y - y.mean(axis=0)) ** 2).sum(axis=1).mean()))
        noise = np.maximum(noise_sd[at[task]], NOISE_FLOOR * size)
        return edges, cont, coefs, noise, trial_var[at[task]]

    def _spread_means(self) -> tuple[dict[str, int], np.ndarray, np.ndarray]:
        """Every task's posterior mean noise sd and trial variance (task, axis), and each
        task's row; computed once per posterior (a library's first query reads every task)."""
        post = self.model_.posterior
        cache = getattr(self, "_spread_cache", None)
        if cache is None or cache[0] is not post:
            noise = post["traj_noise_sd"].mean(("chain", "draw")).transpose(dims.TASK, ...)
            var = (post["traj_trial_sd"] ** 2).mean(("chain", "draw")).transpose(dims.TASK, ...)
            at = {str(t): i for i, t in enumerate(noise[dims.TASK].values)}
            cache = (post, at, noise.values, var.values)
            self._spread_cache = cache
        return cache[1], cache[2], cache[3]

    def shape_terms(
        self, task: str, max_draws: int | None = DEFAULT_MAX_DRAWS, random_seed: int = 0
    ) -> tuple[list[Any], np.ndarray]:
        """The task's shape predictive per mode and the modes' weights.

        A single-mode task uses the posterior draws of the model's task curve
        (the subsample of ``max_draws`` draws with ``random_seed``); a task with
        several modes uses each mode's mean-curve posterior
        (:mod:`motionpatterns.recognize.modes`).

        Returns
        -------
        (list of :class:`~motionpatterns.recognize.shape.ShapeTerms`, ndarray (mode,))
        """
        from motionpatterns.recognize.modes import (
            mode_deviations,
            mode_mean_draws,
            within_mode_prior,
        )
        from motionpatterns.recognize.shape import shape_terms, subject_groups

        edges, cont, coefs, noise, trial_var = self._trial_curves(task)
        bounds = self.task_timing_[task]["bounds"]
        # a new subject's predictive (shape module)
        subjects = subject_groups(self.train_groups_.get(task))
        modes = self.task_modes_.get(task, [0] * coefs.shape[0])
        if max(modes) == 0:
            draws = self.model_.posterior["traj_task_coef"].sel({dims.TASK: task})
            draws = draws.transpose("chain", "draw", ...).values  # rows as stacked
            draws = draws.reshape(-1, *draws.shape[2:])
            coef = draws[draw_indices(draws.shape[0], max_draws, random_seed)]
            one = shape_terms(
                bounds,
                edges,
                cont,
                coef,
                coefs,
                noise,
                groups=subjects,
                prior_var=trial_var,
            )
            return [one], np.ones(1)
        post = self.model_.posterior
        n_draws = post.sizes["chain"] * post.sizes["draw"]
        n_draws = n_draws if max_draws is None else min(int(max_draws), n_draws)
        rng = np.random.default_rng([random_seed, 7])
        lab = np.asarray(modes)
        means, dev, weights = mode_deviations(coefs, lab)
        prior = within_mode_prior(trial_var, coefs, dev, means.shape[0])
        terms = []
        for m, b in enumerate(mode_bounds(self, task)):  # each mode's own spread and timing
            own = lab == m
            groups = None if subjects is None else [subjects[i] for i in np.flatnonzero(own)]
            tm = shape_terms(
                b,
                edges,
                cont,
                means[m][None],
                coefs[own],
                noise,
                groups=groups,
                prior_var=prior,
            )
            draws = mode_mean_draws(means[m], tm.spread, int(own.sum()), n_draws, rng)
            terms.append(dataclasses.replace(tm, coef=draws))
        return terms, weights

    def _calibrate(self, tasks: Sequence[str], random_seed: int | None) -> None:
        """Held-out scores of the given tasks' training trials (unknown detection)."""
        from motionpatterns.model.data import COUNT_KINDS
        from motionpatterns.recognize import unknown
        from motionpatterns.recognize.classify import turn_sd
        from motionpatterns.recognize.shape import complete_point_weight

        packed = self.model_.packed
        shared = self.model_.shared_posterior_means()
        n_steps = max(len(p) for p in self.task_phases_.values())

        def point_weight(task: str) -> float:
            return complete_point_weight(n_steps, len(self.task_phases_[task]))

        for task in tasks:
            data = self.data_[task]
            counts = {
                kind: np.asarray(data[name].values)
                for kind, (name, _) in COUNT_KINDS.items()
                if name in data
            }
            groups = self.train_groups_.get(task)
            steps = unknown.loo_feature_steps(
                counts, random_seed=random_seed, shared=shared, groups=groups
            )
            cal: dict[str, list[float]] = {"features": unknown.feature_scores_of(steps, counts)}
            # the held-out evidence phase by phase, for the feature weight (not saved)
            self._loo_steps[task] = {"features": steps}
            if packed.has_trajectory and task in self._train_points:
                edges, cont, coefs, noise, trial_var = self._trial_curves(task)
                scores, sums, _ = unknown.loo_shape_steps(
                    self._train_points[task],
                    coefs,
                    noise,
                    mode_bounds(self, task),
                    edges,
                    cont,
                    modes=self.task_modes_.get(task),
                    groups=groups,
                    turn=(np.radians(turn_sd(self, task)), point_weight(task)),
                    prior_var=trial_var,
                )
                cal["shape"] = [float(v) for v in scores]
                self._loo_steps[task]["shape"] = sums
            self.calibration_[task] = cal
            self.calibration_held_out_[task] = "trial" if groups is None else "subject"

    def fit(
        self,
        trials_by_task: Mapping[str, Sequence[xr.Dataset]],
        random_seed: int | None = None,
    ) -> MotionLibrary:
        """Describe the trials of every task and fit the model; returns ``self``.

        Position-only tasks learned together, without an ``align.reference``
        setting, are aligned as the held-out training trials choose
        (:meth:`_choose_alignment`): phase by phase onto the tasks' mean phase
        bounds, or linearly in time.
        """
        check_method(self.method)
        if not trials_by_task:
            raise InputError("no task given", field=dims.TASK)
        #: the choice of the alignment of position-only tasks on held-out trials, or None
        self.alignment_choice_: dict[str, Any] | None = None
        options = self._alignment_options(trials_by_task)
        complete = None
        if options:
            complete = self._choose_alignment(trials_by_task, options, random_seed)
        else:
            self._fit_tasks(trials_by_task, random_seed)
        self.prototypes_ = {
            str(t): self._learn_prototype(str(t), ts) for t, ts in trials_by_task.items()
        }
        if self._choose_weights:
            self._choose(trials_by_task, random_seed, complete=complete)
        return self

    def _fit_tasks(
        self,
        trials_by_task: Mapping[str, Sequence[xr.Dataset]],
        random_seed: int | None,
        align: Mapping[str, str | int | None] | None = None,
    ) -> None:
        """Describe every task's trials, fit the model and compute the held-out calibration;
        ``align``: the alignment of some tasks, given."""
        from motionpatterns.model import TaskLibrary

        self.task_phases_: dict[str, list[str]] = {}
        self.task_grammar_: dict[str, dict[str, Any] | None] = {}
        self.task_timing_: dict[str, dict[str, Any]] = {}
        self.task_modes_: dict[str, list[int]] = {}
        self.task_frame_: dict[str, dict[str, Any]] = {}
        #: per task, how its trials were aligned (``align.reference``)
        self.task_align_: dict[str, str | int | None] = dict(align or {})
        self.calibration_: dict[str, dict[str, list[float]]] = {}
        #: per task, what was held out together for its calibration: "subject" or "trial"
        self.calibration_held_out_: dict[str, str] = {}
        #: per task, the subject of each training trial when a new trial is predicted as a
        #: new subject's (:func:`motionpatterns.recognize.unknown.held_out_groups`), else None
        self.train_groups_: dict[str, list[str] | None] = {}
        self._loo_steps: dict[str, dict[str, np.ndarray]] = {}
        self.feature_weight_: float = 1.0
        self.shape_temper_: float = DEFAULT_SHAPE_TEMPER
        #: the temper of a trial in progress's shape: one, or one per fraction of the tasks'
        #: mean duration read (:func:`motionpatterns.recognize.weights.fit_partial_temper`)
        self.partial_temper_: float | dict[float, float] = 1.0
        #: the weight of a trial in progress's feature counts, per fraction read (the same
        #: choice; None: the complete trials' ``feature_weight_``)
        self.partial_feature_weight_: float | dict[float, float] | None = None
        self.feature_weight_choice_: dict[str, Any] | None = None
        self.data_: dict[str, xr.Dataset] = {}
        self._train_points: dict[str, list[list[tuple[np.ndarray, np.ndarray]]]] = {}
        for task, trials in trials_by_task.items():
            self._prepare(str(task), trials)
        self.phases_ = merge_phase_orders(list(self.task_phases_.values()))
        union = {t: _to_union(d, self.phases_) for t, d in self.data_.items()}
        self.model_ = TaskLibrary(
            _model_settings(self.model_config, trials_by_task), self.sampler_config, name="library"
        )
        self.model_.fit(union, random_seed=random_seed, method=self.method)
        self._calibrate(list(self.task_phases_), random_seed)

    def _alignment_options(self, trials_by_task: Mapping[str, Sequence[xr.Dataset]]) -> tuple:
        """The alignments :meth:`fit` chooses between: position-only tasks with trajectories
        learned together (two or more, weights chosen) and no ``align.reference`` set."""
        from motionpatterns.io.format import is_position_only
        from motionpatterns.pipeline import POSITION_ALIGNMENTS

        if (
            not self.trajectory
            or not self._choose_weights
            or len(trials_by_task) < 2
            or merge_config(self.config)["align"]["reference"] is not None
            or not all(ts and is_position_only(ts[0]) for ts in trials_by_task.values())
        ):
            return ()
        return POSITION_ALIGNMENTS

    def _choose_alignment(
        self,
        trials_by_task: Mapping[str, Sequence[xr.Dataset]],
        options: Sequence[str],
        random_seed: int | None,
    ) -> dict[str, Any] | None:
        """Fit the tasks under each alignment and keep the one whose held-out training trials
        are best predicted; returns the complete trials' weight choice of the kept fit (None
        where the library is fitted again with its own method).

        Each alignment is fitted with the fast approximation and scored as the weights of the
        evidence are chosen (:func:`motionpatterns.recognize.weights.fit_feature_weight`: the
        summed log belief in the true task after every phase of each held-out trial, at the
        best feature weight and shape temper). Ties keep the first of ``options``. A library
        of another method is then fitted with it under the chosen alignment.
        """
        from motionpatterns.model.methods import FAST
        from motionpatterns.recognize.weights import fit_feature_weight

        fitted: dict[str, tuple[MotionLibrary, dict[str, Any]]] = {}
        for reference in options:
            config = merge_config(self.config)
            config["align"]["reference"] = reference
            candidate = MotionLibrary(
                config,
                self.model_config,
                self.sampler_config,
                self.trajectory,
                FAST,
                max_modes=self.max_modes,
            )
            candidate._fit_tasks(trials_by_task, random_seed)
            fitted[reference] = (candidate, fit_feature_weight(candidate, trials_by_task))
        scores = {r: c.get("score") for r, (_, c) in fitted.items()}
        scored = {r: v for r, v in scores.items() if v is not None}
        chosen = options[0]
        if scored:
            best = max(scored.values())
            chosen = next(r for r in options if r in scored and scored[r] >= best - 1e-9)
        record = {
            "reference": chosen,
            "scores": scores,
            "trials": int(fitted[chosen][1]["trials"]),
            "method": FAST,
        }
        if self.method == FAST:
            candidate, complete = fitted[chosen]
            for name, value in vars(candidate).items():
                if name not in _HYPERPARAMETERS:
                    setattr(self, name, value)
            self.alignment_choice_ = record
            return complete
        self.alignment_choice_ = record
        self._fit_tasks(trials_by_task, random_seed)
        return None

    def _choose(
        self,
        trials_by_task: Mapping[str, Sequence[xr.Dataset]],
        random_seed: int | None,
        complete: dict[str, Any] | None = None,
    ) -> dict[str, Any]:
        """Choose the evidence weights on the tasks' held-out training trials (the library's
        held-out steps made); ``complete``: the complete trials' choice, already made."""
        from motionpatterns.recognize.weights import fit_feature_weight, fit_partial_temper

        choice = complete if complete is not None else fit_feature_weight(self, trials_by_task)
        choice["partial"] = fit_partial_temper(
            self, trials_by_task, random_seed=0 if random_seed is None else int(random_seed)
        )
        self.feature_weight_choice_ = choice
        return choice

    def choose_weights(
        self,
        trials_by_task: Mapping[str, Sequence[xr.Dataset]],
        random_seed: int | None = None,
    ) -> MotionLibrary:
        """Choose the weights of the evidence on the training trials of every task; returns
        ``self``.

        :meth:`fit` chooses them when it learns the tasks together
        (:mod:`motionpatterns.recognize.weights`); a library joined from tasks learned
        apart (:func:`merge_libraries` of one-task libraries: ``batch learn``) has none
        chosen. Given each task's training trials again, as they were learned, the
        tasks are described anew, their held-out evidence computed (the unknown
        calibration with it, as :meth:`fit` computes it) and the weights chosen as
        :meth:`fit` chooses them. The posteriors are not changed.

        Raises
        ------
        InputError
            Trials of tasks the library does not hold, or a task without trials.
        """
        self._require_fit()
        given = [str(t) for t in trials_by_task]
        extra = sorted(set(given) - set(self.tasks))
        missing = sorted(set(self.tasks) - set(given))
        if extra or missing:
            what = f"not in the library: {', '.join(extra)}" if extra else ""
            what += ("; " if extra and missing else "") + (
                f"without trials: {', '.join(missing)}" if missing else ""
            )
            raise InputError(f"the trials must be those of the library's tasks ({what})")
        self.data_, self._train_points, self._loo_steps = {}, {}, {}
        for task, trials in trials_by_task.items():
            self._prepare(str(task), trials)
        self._calibrate(given, random_seed)
        self._choose(trials_by_task, random_seed)
        return self

    def add_task(
        self, task: str, trials: Sequence[xr.Dataset], random_seed: int | None = None
    ) -> MotionLibrary:
        """Learn one more task without refitting the others (shared hyperparameters fixed).

        The feature weight (:mod:`motionpatterns.recognize.weights`) stays the one
        chosen when the library was learned: the other tasks' trials are not kept.
        """
        self._require_fit()
        if task in self.task_phases_:
            raise InputError(f"task '{task}' is already in the library", field=dims.TASK)
        data = self._prepare(task, trials)
        missing = [str(p) for p in data[dims.PHASE].values if p not in self.phases_]
        if missing and self.method == "nuts":
            for d in (
                self.task_phases_,
                self.task_grammar_,
                self.data_,
                self.task_timing_,
                self.task_frame_,
                self.task_align_,
            ):
                del d[task]
            self._train_points.pop(task, None)
            self.train_groups_.pop(task, None)
            raise InputError(
                f"phases {missing} are not in the library's phases {self.phases_}; "
                "learn the tasks together instead",
                field=dims.PHASE,
            )
        self.prototypes_[task] = self._learn_prototype(task, trials)
        if missing:
            # new phases: redraw every task over the extended phase set with the same
            # approximation (the shared hyperparameters are estimated anew)
            old = task_datasets(self.model_.packed)
            self.phases_ = merge_phase_orders([self.phases_, list(self.task_phases_[task])])
            union_all = {t: _to_union(d, self.phases_) for t, d in old.items()}
            union_all[task] = _to_union(data, self.phases_)
            draws = self.model_.posterior.sizes["draw"]
            self.model_.fit(union_all, random_seed=random_seed, method="fast", draws=draws)
        else:
            union = _to_union(data, self.phases_)
            self.model_.add_task(task, union, random_seed=random_seed, method=self.method)
        self._calibrate([task], random_seed)
        return self

    # -- state ------------------------------------------------------------------
    def _require_fit(self) -> None:
        if not hasattr(self, "model_"):
            raise MotionPatternsError("the library is not fitted yet: call fit() or load()")

    @property
    def tasks(self) -> list[str]:
        """Names of the learned tasks, in model order."""
        self._require_fit()
        return self.model_.tasks

    def sampler_diagnostics(self) -> dict[str, Any] | None:
        """The NUTS fit's convergence summary (max r-hat, min bulk and tail ESS with their
        variables, divergences, chains, draws), or None for the closed-form posterior, to
        which chain diagnostics do not apply (one chain of independent draws)."""
        from motionpatterns.model.config import DIAGNOSTICS_ATTR

        self._require_fit()
        text = self.model_.posterior.attrs.get(DIAGNOSTICS_ATTR)
        return None if text is None else dict(json.loads(str(text)))

    def describe_frames(self) -> str:
        """One line saying in which frame each task reads a trial and what turn it allows."""
        self._require_fit()
        from motionpatterns.recognize.classify import turn_sd

        groups: dict[str, list[str]] = {}
        for task in self.tasks:
            frame = self.task_frame_.get(task, _ABSOLUTE)
            text = str(frame["invariance"])
            sd = turn_sd(self, task)
            if sd > 0:
                text += f", a turn integrated over a Student-t prior of scale {sd:g} degrees"
            groups.setdefault(text, []).append(task)
        parts = [f"{text} ({', '.join(tasks)})" for text, tasks in groups.items()]
        if len(groups) == 1:
            parts = list(groups)
        return "frame: " + "; ".join(parts)

    def describe_alignment(self) -> str:
        """One line saying how each task's trials were aligned, and how it was chosen."""
        self._require_fit()
        words = {
            "phases": "phase by phase onto the mean phase bounds, as a new trial is read",
            "time": "linearly in time",
            "medoid": "by DTW onto the medoid trial",
            "dba": "by DTW onto a DBA barycentre",
        }
        groups: dict[str, list[str]] = {}
        for task in self.tasks:
            ref = self.task_align_[task]
            groups.setdefault(words.get(str(ref), f"by DTW onto trial {ref}"), []).append(task)
        parts = [f"{text} ({', '.join(tasks)})" for text, tasks in groups.items()]
        line = "alignment: " + "; ".join(list(groups) if len(groups) == 1 else parts)
        choice = self.alignment_choice_
        if choice is not None:
            shown = ", ".join(
                f"{r} {v:.1f}" if v is not None else f"{r} not scored"
                for r, v in choice["scores"].items()
            )
            line += (
                f"; chosen on {choice['trials']} held-out training trials (summed log belief "
                f"in the true task after every phase: {shown})"
            )
        return line

    def task_config(self, task: str) -> dict[str, dict[str, Any]]:
        """Pipeline settings that describe a new trial in ``task``'s phases."""
        self._require_fit()
        cfg = merge_config(self.config)
        grammar = self.task_grammar_[task]
        if grammar is None:
            cfg["segment"]["n_phases"] = len(self.task_phases_[task])
            cfg["segment"]["names"] = list(self.task_phases_[task])
        cfg["segment"]["grammar"] = grammar
        frame = self.task_frame_.get(task, _ABSOLUTE)
        cfg["frame"] = {"invariance": frame["invariance"], "trim_rest": frame["trim_rest"]}
        return cfg

    def _meta(self) -> dict[str, Any]:
        return {
            "config": merge_config(self.config),
            "trajectory": self.trajectory,
            "method": self.method,
            "units": self.units_,
            "phases": self.phases_,
            "task_phases": self.task_phases_,
            "task_grammar": self.task_grammar_,
            "task_timing": self.task_timing_,
            "task_modes": self.task_modes_,
            "task_frame": self.task_frame_,
            "max_modes": self.max_modes,
            "calibration": self.calibration_,
            "calibration_held_out": self.calibration_held_out_,
            "train_groups": self.train_groups_,
            "feature_weight": self.feature_weight_,
            "shape_temper": self.shape_temper_,
            "partial_temper": self.partial_temper_,
            "partial_feature_weight": self.partial_feature_weight_,
            "feature_weight_choice": self.feature_weight_choice_,
            "task_align": self.task_align_,
            "alignment_choice": self.alignment_choice_,
            "prototypes": {
                t: None if p is None else p.to_dict() for t, p in self.prototypes_.items()
            },
        }

    def generalized(
        self,
        task: str,
        *,
        n_points: int = 101,
        credible_mass: float = 0.94,
        mode: int | None = None,
    ) -> xr.Dataset:
        """The generalized trajectory of ``task``: posterior mean and credible band.

        ``mode`` picks one mode of a multi-modal task (default: the mode of most
        training trials; see :mod:`motionpatterns.recognize.modes`).

        Returns
        -------
        xarray.Dataset
            ``mean``, ``low`` and ``high`` over (ntime, axis) in the data's units
            (``x`` alone for a task learned from paths along one axis); the band
            holds ``credible_mass`` of the posterior at each normalised time.
            The coordinate ``time_s`` is the normalised time in seconds over the
            task's mean duration (attribute ``duration_s``; 0 and ``time_s`` equal
            to ``ntime`` where the duration is unknown).
        """
        self._require_fit()
        if task not in self.task_phases_:
            raise InputError(f"unknown task; known: {', '.join(self.tasks)}", field="task")
        n_modes = max(self.task_modes_.get(task, [0])) + 1
        if mode is None:
            mode = int(np.argmax(np.bincount(self.task_modes_.get(task, [0]))))
        if not 0 <= int(mode) < n_modes:
            raise InputError(f"task '{task}' has {n_modes} mode(s), not {mode}", field="mode")
        if n_modes == 1:
            draws = self.model_.generalized_trajectory(n_points).sel({dims.TASK: task})
        else:
            from motionpatterns.model import basis as _basis

            terms, _ = self.shape_terms(task, max_draws=None)
            grid = np.linspace(0.0, 1.0, n_points)
            x = _basis.design(grid, terms[int(mode)].edges, terms[int(mode)].continuity)
            values = np.swapaxes(terms[int(mode)].coef @ x.T, 1, 2)  # (draw, ntime, axis)
            draws = xr.DataArray(
                values[None],
                dims=("chain", "draw", dims.NTIME, dims.AXIS),
                coords={
                    dims.NTIME: grid,
                    dims.AXIS: list(self.model_.packed.coords[dims.AXIS]),
                },
            )
        stored = self.task_frame_.get(task, {})
        mean_frame = stored.get("mean")
        if n_modes > 1 and stored.get("trials"):  # the place and size of this mode's trials
            labels = self.task_modes_[task]
            mean_frame = _mean_frame(
                [f for f, m in zip(stored["trials"], labels, strict=True) if m == int(mode)]
            )
        if mean_frame is not None and mean_frame["invariance"] != "absolute":
            from motionpatterns.frame import Frame

            frame = Frame.from_dict(mean_frame)
            draws = draws.transpose(..., dims.AXIS)
            draws = draws.copy(data=frame.invert(draws.values))
        q = [(1 - credible_mass) / 2, (1 + credible_mass) / 2]
        band = draws.quantile(q, dim=("chain", "draw"))
        out = xr.Dataset(
            {
                "mean": draws.mean(("chain", "draw")),
                "low": band.isel(quantile=0, drop=True),
                "high": band.isel(quantile=1, drop=True),
            },
            attrs={
                "task": task,
                "credible_mass": credible_mass,
                "units": self.units_,
                "mode": int(mode),
                "n_modes": n_modes,
            },
        )
        for v in ("low", "high"):
            out[v].attrs["credible_mass"] = credible_mass
        if self.task_frame_.get(task, {}).get(RECORDED_AXES) == dims.AXES_2D[0]:
            out = out.sel({dims.AXIS: [dims.AXES_2D[0]]})  # learned from paths along x
        # seconds over the task's mean duration where the library knows it
        duration = self.task_timing_.get(task, {}).get("duration")
        out.attrs["duration_s"] = float(duration) if duration else 0.0
        out = out.assign_coords(
            time_s=(dims.NTIME, out[dims.NTIME].values * (float(duration) if duration else 1.0))
        )
        out["time_s"].attrs["units"] = "s" if duration else "1"
        return out.drop_vars([c for c in out.coords if c == dims.TASK], errors="ignore")

    def relevance(self, **kwargs: Any):
        """Credible feature relevance of every task in its own phases (a tidy table).

        See :func:`motionpatterns.model.feature_relevance` for the definition and
        the keyword arguments (``threshold``, ``credibility``, ...).
        """
        from motionpatterns.model import feature_relevance

        self._require_fit()
        table = feature_relevance(self.model_.fit_groups, **kwargs)
        own = [
            p in self.task_phases_[t] for t, p in zip(table["task"], table["phase"], strict=True)
        ]
        return table[own].reset_index(drop=True)

    # -- files ------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the library to one NetCDF file (``models/NAME.nc``), atomically."""
        self._require_fit()
        meta = json.dumps(self._meta(), sort_keys=True)
        attrs = self.model_.posterior.attrs
        attrs[LIBRARY_ATTR] = meta
        attrs[LIBRARY_HASH_ATTR] = hashlib.sha256(meta.encode()).hexdigest()
        return self.model_.save(path)

    @classmethod
    def load(cls, path: str | Path) -> MotionLibrary:
        """Read a library written by :meth:`save`; refuses a file that does not verify."""
        from motionpatterns.model import load

        model = load(path)
        attrs = model.posterior.attrs
        if LIBRARY_ATTR not in attrs or LIBRARY_HASH_ATTR not in attrs:
            raise ModelFileError(f"{path}: not a motion library (attribute {LIBRARY_ATTR})")
        meta_s = str(attrs[LIBRARY_ATTR])
        if hashlib.sha256(meta_s.encode()).hexdigest() != str(attrs[LIBRARY_HASH_ATTR]):
            raise ModelFileError(f"{path}: {LIBRARY_ATTR} does not match its checksum (edited)")
        try:
            meta = json.loads(meta_s)
            lib = cls(
                config=meta["config"],
                trajectory=bool(meta["trajectory"]),
                method=str(meta["method"]),
                max_modes=int(meta.get("max_modes", 1)),
            )
            lib.model_config = model.model_config
            lib.sampler_config = model.sampler_config
            lib.model_ = model
            lib.phases_ = list(meta["phases"])
            lib.task_phases_ = {k: list(v) for k, v in meta["task_phases"].items()}
            lib.task_grammar_ = dict(meta["task_grammar"])
            lib.task_timing_ = {k: dict(v) for k, v in meta.get("task_timing", {}).items()}
            lib.task_modes_ = {
                k: [int(m) for m in v] for k, v in meta.get("task_modes", {}).items()
            }
            lib.task_frame_ = {
                k: dict(meta.get("task_frame", {}).get(k, _ABSOLUTE)) for k in lib.task_phases_
            }
            for task in lib.task_timing_:
                mode_bounds(lib, task)  # checked
            from motionpatterns.frame import check_invariance

            for frame in lib.task_frame_.values():
                check_invariance(str(frame["invariance"]))
            lib.calibration_ = {
                k: {kind: [float(x) for x in xs] for kind, xs in v.items()}
                for k, v in meta.get("calibration", {}).items()
            }
            lib.calibration_held_out_ = {
                str(k): str(v) for k, v in meta.get("calibration_held_out", {}).items()
            }
            if set(lib.calibration_held_out_.values()) - {"subject", "trial"}:
                raise ValueError(
                    f"calibration_held_out {lib.calibration_held_out_}: not 'subject' or 'trial'"
                )
            lib.feature_weight_ = float(meta.get("feature_weight", 1.0))
            if not 0.0 < lib.feature_weight_ <= 1.0:
                raise ValueError(f"feature_weight {lib.feature_weight_} is not in (0, 1]")
            if lib.trajectory and "shape_temper" not in meta:
                raise ValueError(
                    "no shape_temper: the library was learned with an earlier shape evidence "
                    "(point by point); learn it again"
                )
            lib.shape_temper_ = float(meta.get("shape_temper", DEFAULT_SHAPE_TEMPER))
            if not 0.0 < lib.shape_temper_ <= 1.0:
                raise ValueError(f"shape_temper {lib.shape_temper_} is not in (0, 1]")
            # files learned before it was chosen read trials in progress as they did
            from motionpatterns.recognize.weights import check_temper_table

            lib.partial_temper_ = check_temper_table(meta.get("partial_temper", 1.0))
            # files learned before it was chosen weigh the counts of trials in progress as
            # those of complete trials
            stored = meta.get("partial_feature_weight")
            lib.partial_feature_weight_ = (
                None
                if stored is None
                else check_temper_table(stored, name="partial_feature_weight")
            )
            lib.feature_weight_choice_ = meta.get("feature_weight_choice")
            # files learned before it was recorded were aligned as the settings said, by default
            # in time (position-only tasks) or by DTW onto the medoid
            stored = meta.get("task_align")
            if stored is None:
                earlier = "medoid" if "ori" in model.packed.counts else "time"
                setting = lib.config["align"]["reference"] if lib.config else None
                stored = dict.fromkeys(lib.task_phases_, earlier if setting is None else setting)
            lib.task_align_ = {str(k): _checked_alignment(v) for k, v in stored.items()}
            if sorted(lib.task_align_) != sorted(lib.task_phases_):
                raise ValueError(f"task_align names {sorted(lib.task_align_)}, not the tasks")
            from motionpatterns.recognize.classify import phase_times

            for task in lib.task_timing_:
                phase_times(lib, task)  # checked
            lib.alignment_choice_ = meta.get("alignment_choice")
            if lib.alignment_choice_ is not None:
                _checked_alignment(lib.alignment_choice_["reference"])
            lib.data_ = {}
            lib._train_points = {}
            lib.train_groups_ = _train_groups_from_meta(meta.get("train_groups", {}), model)
            lib._loo_steps = {}
            lib.prototypes_ = _prototypes_from_meta(meta.get("prototypes", {}), lib.task_phases_)
            lib.units_ = str(meta.get("units", ""))
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{path}: library settings cannot be used: {exc}") from exc
        if sorted(lib.task_phases_) != sorted(model.tasks):
            raise ModelFileError(f"{path}: tasks of the settings and of the model differ")
        _check_phases(path, lib, model.posterior)
        return lib

    # -- matching and merging ---------------------------------------------------
    def _learn_prototype(self, task: str, trials: Sequence[xr.Dataset]):
        """The matching prototype of ``task`` from its training trials, or None.

        None when the trials give no relevant feature point (matching against
        that task is then refused with a clear error).
        """
        from motionpatterns.recognize.matching import prototype_from_trials

        try:
            return prototype_from_trials(trials, self.task_config(task), task=task)
        except InputError:
            return None

    def resolve_task(self, task: str | None = None) -> str:
        """``task`` checked against the learned tasks; None: the only task.

        Raises
        ------
        InputError
            An unknown task, or None while the library holds several tasks;
            the message lists the learned tasks.
        """
        tasks = self.tasks
        if task is None:
            if len(tasks) == 1:
                return tasks[0]
            raise InputError(f"the library holds several tasks; pick one of {tasks}", field="task")
        if task not in tasks:
            raise InputError(f"unknown task '{task}'; known: {tasks}", field="task")
        return task

    def prototype(self, task: str | None = None):
        """The matching prototype (:class:`~motionpatterns.recognize.Prototype`) of a task.

        It was learned from the task's training trials at :meth:`fit` or
        :meth:`add_task` (:func:`~motionpatterns.recognize.prototype_from_trials`
        with the library's pipeline settings) and is stored in the library file.

        Parameters
        ----------
        task : str, optional
            A learned task; default the only one.
        """
        task = self.resolve_task(task)
        proto = getattr(self, "prototypes_", {}).get(task)
        if proto is None:
            raise InputError(
                f"no matching prototype for task '{task}' (its training trials gave no "
                "relevant feature point, or the file predates prototypes: learn it again)",
                field="task",
            )
        return proto


def _checked_alignment(value: Any) -> Any:
    """A stored ``align.reference`` checked as the setting is (ValueError)."""
    from motionpatterns.pipeline import check_setting

    if value is None:
        raise ValueError("an alignment of None")
    try:
        check_setting("align", "reference", value)
    except InputError as exc:
        raise ValueError(f"alignment {value!r}: {exc.problem}") from exc
    return value


def _check_phases(path: str | Path, lib: MotionLibrary, posterior: xr.Dataset) -> None:
    """Refuse library settings whose phases are not those of the model.

    The library's phases must be the posterior's ``phase`` labels, and each
    task's phases a subsequence of them (:func:`merge_phase_orders`).
    """
    if dims.PHASE not in posterior.coords:
        return
    model_phases = [str(p) for p in posterior.coords[dims.PHASE].values]
    if [str(p) for p in lib.phases_] != model_phases:
        raise ModelFileError(
            f"{path}: {LIBRARY_ATTR}: phases {lib.phases_} differ from the model's {model_phases}"
        )
    for task, phases in lib.task_phases_.items():
        at = [model_phases.index(p) if p in model_phases else -1 for p in phases]
        if -1 in at or at != sorted(at) or len(set(at)) != len(at):
            raise ModelFileError(
                f"{path}: {LIBRARY_ATTR}: phases {phases} of task '{task}' are not in the "
                f"model's phases {model_phases} in their order"
            )


def _prototypes_from_meta(stored: Any, task_phases: Mapping[str, Sequence[str]]) -> dict[str, Any]:
    """The per-task prototypes of a library file (None for a task without one)."""
    from motionpatterns.recognize.matching import Prototype

    if not isinstance(stored, Mapping):
        raise InputError("needs a mapping of task to prototype", field="prototypes")
    unknown = sorted(set(stored) - set(task_phases))
    if unknown:
        raise InputError(f"prototypes of unknown tasks {unknown}", field="prototypes")
    out: dict[str, Any] = {}
    for task in task_phases:
        d = stored.get(task)
        out[task] = None if d is None else Prototype.from_dict(d)
    return out


#: constructor settings of a library; every other dict keyed by task names is per-task state
_SETTINGS = ("config", "model_config", "sampler_config")


def _train_groups_from_meta(saved: Any, model: TaskLibrary) -> dict[str, list[str] | None]:
    """The saved training subjects per task, checked against the model's trials."""
    packed = model.packed
    tasks = list(packed.coords[dims.TASK])
    out: dict[str, list[str] | None] = {}
    for task, labels in dict(saved).items():
        if labels is None:
            out[str(task)] = None
            continue
        if str(task) not in tasks:
            raise ValueError(f"train_groups names task {task!r}, which the model does not have")
        n = int(np.sum(packed.task_of_trial == tasks.index(str(task))))
        if not isinstance(labels, list) or len(labels) != n:
            raise ValueError(f"train_groups of task {task!r}: not a list of {n} subjects")
        out[str(task)] = [str(v) for v in labels]
    return out


def _per_task(lib: MotionLibrary) -> list[str]:
    """Names of the attributes of ``lib`` that map task names to per-task state."""
    tasks = set(lib.tasks)
    return [
        k
        for k, v in vars(lib).items()
        if k not in _SETTINGS and isinstance(v, dict) and set(v) <= tasks
    ]


#: the saved settings of the weights of the evidence (:mod:`motionpatterns.recognize.weights`;
#: each the attribute of its name and ``_``)
EVIDENCE_WEIGHTS = (
    "feature_weight",
    "shape_temper",
    "partial_temper",
    "partial_feature_weight",
    "feature_weight_choice",
)
#: saved settings that merged libraries need not share: the union of the phases, and the
#: smallest feature weight and shape tempers (the choice of each was made among its own tasks
#: only)
_MERGED_SETTINGS = ("phases", *EVIDENCE_WEIGHTS, "alignment_choice")


def _shared_settings(lib: MotionLibrary) -> dict[str, Any]:
    """What merged libraries must share: the saved settings that are not per task."""
    tasks = set(lib.tasks)
    out = {
        k: v
        for k, v in lib._meta().items()
        if k not in _MERGED_SETTINGS and not (isinstance(v, dict) and set(v) <= tasks)
    }
    out["model_config"] = lib.model_.model_config
    return json.loads(json.dumps(out, sort_keys=True, default=str))


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted names of the entries where two nested dicts differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b)):
            out += _differences(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]


def _flat_draws(post: xr.Dataset, n: int, rng: np.random.Generator) -> xr.Dataset:
    """``n`` of the posterior's draws (a random subset when it has more), as one chain."""
    stacked = post.stack(sample=("chain", "draw"))
    total = stacked.sizes["sample"]
    idx = np.arange(total) if total == n else np.sort(rng.choice(total, size=n, replace=False))
    out = stacked.isel(sample=idx).drop_vars(["sample", "chain", "draw"]).rename(sample="draw")
    out = out.assign_coords(draw=np.arange(n)).expand_dims(chain=[0])
    return out.transpose("chain", "draw", ...)


def merge_libraries(
    libraries: Sequence[MotionLibrary],
    *,
    random_seed: int = 0,
    names: Sequence[str] | None = None,
) -> MotionLibrary:
    """One in-memory library holding every task of several libraries.

    The tasks are classified together as if they had been learned into one
    library. Posteriors are concatenated along ``task`` (as :meth:`MotionLibrary.add_task`
    does for the fast method); when the libraries' draw counts or chains differ,
    every posterior is reduced to the smallest number of draws (a random subset,
    seeded by ``random_seed``) in one chain. The phase coordinate is the union
    of the libraries' phases (:func:`merge_phase_orders`); when it differs from
    a library's own phases, the fast posteriors are drawn again over the union
    from the stored training data (each task's posterior depends on its own
    trials only), as ``add_task`` does for a task with new phases. Shared
    hyperparameters of NUTS fits (no ``task`` dimension) describe only their own
    library and are left out.

    Parameters
    ----------
    libraries : sequence of MotionLibrary
        Fitted libraries learned with the same pipeline settings, method,
        trajectory flag, units and model configuration, with distinct tasks.
    random_seed : int
        Seed of the draw subsample and of redrawn fast posteriors.
    names : sequence of str, optional
        A name per library (its file) for error messages.

    Returns
    -------
    MotionLibrary
        The only library when one is given, else a new library; per-task state
        (phases, grammars, prototypes, ...) is united.

    Raises
    ------
    InputError
        No library, settings that differ, a task name in two libraries, or NUTS
        libraries over different phases.
    """
    from motionpatterns.model import TaskLibrary
    from motionpatterns.model.io import Groups

    libs = list(libraries)
    if not libs:
        raise InputError("no library given", field="libraries")
    for lib in libs:
        lib._require_fit()
    names = [f"library {k + 1}" for k in range(len(libs))] if names is None else list(names)
    if len(names) != len(libs):
        raise InputError(f"{len(names)} names for {len(libs)} libraries", field="names")
    if len(libs) == 1:
        return libs[0]
    first = libs[0]
    _check_mergeable(libs, names)
    phases = merge_phase_orders([lib.phases_ for lib in libs])
    posts = [lib.model_.posterior for lib in libs]
    n_draws = min(p.sizes["chain"] * p.sizes["draw"] for p in posts)
    model_cfg = first.model_.model_config
    if all(lib.phases_ == phases for lib in libs):
        posterior, packed = _concat_posteriors(libs, names, posts, n_draws, random_seed)
    elif all(lib.method == "fast" for lib in libs):
        union = {}
        for lib in libs:
            for task, data in task_datasets(lib.model_.packed).items():
                union[task] = _to_union(data, phases)
        refit = TaskLibrary(model_cfg, first.model_.sampler_config, name=first.model_.name)
        refit.fit(union, random_seed=random_seed, method="fast", draws=n_draws)
        posterior, packed = refit.posterior, refit.packed
    else:
        raise InputError(
            f"libraries learned with NUTS over different phases cannot be merged "
            f"({names[0]}: {first.phases_}); learn the tasks together instead",
            field=dims.PHASE,
        )
    posterior.attrs["merged_from"] = json.dumps([str(n) for n in names])
    model = TaskLibrary(model_cfg, first.model_.sampler_config, name=first.model_.name)
    groups = {  # an InferenceData when first asked for (model.fit_groups)
        "posterior": posterior,
        "observed_data": packed.observed_dataset(),
        "constant_data": packed.constant_dataset(),
    }
    model.set_fit(Groups(groups), packed)
    return _united(libs, phases, model)


def _check_mergeable(libs: list[MotionLibrary], names: list[str]) -> None:
    """Refuse libraries whose settings differ from the first's or that share a task."""
    ref = _shared_settings(libs[0])
    seen: dict[str, str] = {}
    for lib, name in zip(libs, names, strict=True):
        diff = _differences(ref, _shared_settings(lib))
        if diff:
            raise InputError(
                f"settings {', '.join(diff)} differ from those of {names[0]}; libraries "
                "classified together must be learned with the same settings",
                path=name,
                field=diff[0],
            )
        for task in lib.tasks:
            if task in seen:
                raise InputError(f"task '{task}' is also in {seen[task]}", path=name, field="task")
            seen[task] = name


def _concat_posteriors(
    libs: list[MotionLibrary],
    names: list[str],
    posts: list[xr.Dataset],
    n_draws: int,
    random_seed: int,
) -> tuple[xr.Dataset, PackedData]:
    """The posteriors of libraries over the same phases concatenated along task (and trial).

    Draws are reduced to ``n_draws`` in one chain when the libraries' draws differ.
    """
    from motionpatterns.model.data import concat_draws, concat_packed

    if len({(p.sizes["chain"], p.sizes["draw"]) for p in posts}) > 1:
        rng = np.random.default_rng(random_seed)
        posts = [_flat_draws(p, n_draws, rng) for p in posts]
    packed = libs[0].model_.packed
    for lib, name in zip(libs[1:], names[1:], strict=True):
        try:
            packed = concat_packed(packed, lib.model_.packed)
        except InputError as exc:
            raise InputError(exc.problem, path=name, field=exc.field) from exc
    attrs = {k: v for k, v in posts[0].attrs.items() if not str(k).startswith("mp_")}
    return concat_draws(posts, keep_shared=False).assign_attrs(attrs), packed


def _united(libs: list[MotionLibrary], phases: list[str], model: TaskLibrary) -> MotionLibrary:
    """A new library of the first's settings holding the per-task state of all ``libs``."""
    first = libs[0]
    merged = MotionLibrary(
        first.config,
        first.model_config,
        first.sampler_config,
        first.trajectory,
        first.method,
        max_modes=first.max_modes,
    )
    per_task = _per_task(first)
    for attr, value in vars(first).items():
        if attr in per_task:
            united: dict[str, Any] = {}
            for lib in libs:
                united.update(getattr(lib, attr, {}))
            setattr(merged, attr, united)
        elif attr.endswith("_") and not attr.startswith("_"):
            setattr(merged, attr, value)  # fitted state that agrees (units_); no private caches
    merged.phases_ = phases
    merged.model_ = model
    merged.feature_weight_ = min(lib.feature_weight_ for lib in libs)
    merged.shape_temper_ = min(lib.shape_temper_ for lib in libs)
    from motionpatterns.recognize.weights import merge_temper_tables

    merged.partial_temper_ = merge_temper_tables([lib.partial_temper_ for lib in libs])
    merged.partial_feature_weight_ = merge_temper_tables(
        [lib.feature_weight_ if (w := lib.partial_feature_weight_) is None else w for lib in libs]
    )
    # one choice made for all of them (``batch learn`` writes it into every task's file)
    merged.feature_weight_choice_ = _agreed([lib.feature_weight_choice_ for lib in libs])
    # each task keeps its own alignment (task_align_)
    merged.alignment_choice_ = _agreed([lib.alignment_choice_ for lib in libs])
    return merged


def _agreed(records: Sequence[Any]) -> Any:
    """The record every library shares, or None where they differ."""
    return records[0] if all(r == records[0] for r in records) else None


#: the merged copy of a library folder that :func:`load_libraries` keeps inside it, and
#: the record of the files it was merged from (hidden: neither is a library of the folder)
FOLDER_CACHE = ".merged.nc"
FOLDER_CACHE_SOURCES = ".merged.json"


def library_files(folder: str | Path) -> list[Path]:
    """The library files of a folder: its ``*.nc`` files but hidden ones, by name."""
    return sorted(
        f for f in Path(folder).glob("*.nc") if f.is_file() and not f.name.startswith(".")
    )


def library_sources(path: str | Path, random_seed: int = 0) -> dict[str, Any]:
    """What :func:`load_libraries` of ``path`` gives depends on: the name, size and checksum
    trailer of each library file (read from their ends only), the seed and the version."""
    p = Path(path)
    return _sources(library_files(p) if p.is_dir() else [p], random_seed)


def _sources(files: Sequence[Path], random_seed: int) -> dict[str, Any]:
    from motionpatterns import __version__
    from motionpatterns.model.io import file_trailer

    return {
        "files": [[f.name, f.stat().st_size, file_trailer(f)] for f in files],
        "random_seed": int(random_seed),
        "version": __version__,
    }


def _cached_folder(folder: Path, sources: dict[str, Any]) -> MotionLibrary | None:
    """The folder's merged copy when it was merged from exactly ``sources``, else None."""
    from motionpatterns.model.io import file_trailer

    cache, record = folder / FOLDER_CACHE, folder / FOLDER_CACHE_SOURCES
    try:
        saved = json.loads(record.read_text())
        if saved.get("sources") != sources or saved.get("trailer") != file_trailer(cache):
            return None
        return MotionLibrary.load(cache)  # verified as any library file is
    except (OSError, ValueError, MotionPatternsError):
        return None


def _keep_folder(folder: Path, merged: MotionLibrary, sources: dict[str, Any]) -> None:
    """Write the merged copy of a folder and its record; nothing if the folder is busy
    (another run holds its lock) or cannot be written."""
    from motionpatterns.io.atomic import atomic_file
    from motionpatterns.io.lock import library_lock
    from motionpatterns.model.io import file_trailer

    cache, record = folder / FOLDER_CACHE, folder / FOLDER_CACHE_SOURCES
    try:
        with library_lock(cache, folder, timeout=0, quiet=True):
            merged.save(cache)
            text = json.dumps({"sources": sources, "trailer": file_trailer(cache)})
            with atomic_file(record) as tmp:
                Path(tmp).write_text(text)
    except (OSError, TimeoutError, MotionPatternsError):
        return


def load_libraries(path: str | Path, *, random_seed: int = 0) -> MotionLibrary:
    """Read one library file, or every ``*.nc`` library of a folder merged into one.

    A folder's merged library is kept inside it (:data:`FOLDER_CACHE`, written
    when the folder can be written), with a record of the files it was merged
    from: their names, sizes and checksum trailers (the sha256 of each file's
    content, written by :meth:`MotionLibrary.save`). While no file is added,
    removed or rewritten, the folder is read as that one file, checked as every
    library file is; otherwise its files are read and merged again.

    Parameters
    ----------
    path : str or Path
        A library file written by :meth:`MotionLibrary.save`, or a folder of them.
    random_seed : int
        Seed of :func:`merge_libraries`.

    Raises
    ------
    InputError
        A missing path, a folder without ``*.nc`` file, or libraries that cannot
        be merged (:func:`merge_libraries`).
    ModelFileError
        A file that is not a library or does not verify.
    """
    p = Path(path)
    if not p.exists():
        raise InputError("no such file or folder", path=p)
    if not p.is_dir():
        return MotionLibrary.load(p)
    files = library_files(p)
    if not files:
        raise InputError("no library files (*.nc) in this folder", path=p)
    sources = _sources(files, random_seed)
    cached = _cached_folder(p, sources)
    if cached is not None:
        return cached
    libs = [MotionLibrary.load(f) for f in files]
    merged = merge_libraries(libs, random_seed=random_seed, names=[str(f) for f in files])
    if len(files) > 1:
        _keep_folder(p, merged, sources)
    return merged
