"""The weights of the feature counts and of the shape, chosen on held-out trials.

The Dirichlet-multinomial treats the direction classes of successive arc-length
steps as independent draws, but successive steps of one motion are dependent
(a hand that moved right moves right again), so the counts state more evidence
than they hold. The joint shape predictive
(:func:`motionpatterns.recognize.shape.joint_loglik`) holds the correlation of
the curve, but reads a trial at a fixed number of points per phase with noise
independent from point to point, and what the curve does not follow is not
independent: it too states more than it holds. The feature log-likelihood is
therefore multiplied by a weight ``w`` in :data:`FEATURE_WEIGHTS` and the
shape's by a temper ``t`` in :data:`SHAPE_TEMPERS`, chosen when the library is
learned as those under which the training trials (up to
:data:`MAX_TRIALS_PER_TASK` per task), each held out of its own task, are best
predicted after every phase, together:

    (w*, t*) = argmax_(w, t)  sum_r sum_k  log softmax_g( w F_rkg + t S_rkg )[task of r],

where ``F_rkg`` and ``S_rkg`` are trial ``r``'s feature and joint shape log evidence
under task ``g`` summed over its first ``k`` phases (the beliefs a user sees
after phase ``k``; for its own task the leave-one-out
values of the unknown-task calibration, :mod:`motionpatterns.recognize.unknown`:
the task refitted without it, or without its subject's trials where the task's
trials name two or more subjects). Ties go to the larger values. A library
whose weights cannot be chosen (one task, or no task with three trials: a library
learned task by task keeps the pair of its first ``learn``) has ``w = 1`` (the
counts as the model states them) and ``t =``
:data:`~motionpatterns.recognize.shape.DEFAULT_SHAPE_TEMPER`. Both are stored
with the library and apply to complete trials and their online updates;
the unknown-task scores are untempered.

A trial in progress has a feature weight and a shape temper of its own for each
fraction read, chosen after them on training trials read as trials in progress
(:func:`fit_partial_temper`): the counts of a prefix are not those of a complete
trial (where every step of a straight stroke points at its end, its first steps
may point anywhere; and they count before the frame and the speed are found).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from motionpatterns.recognize import core
from motionpatterns.recognize.shape import DEFAULT_SHAPE_TEMPER

if TYPE_CHECKING:
    import xarray as xr

    from motionpatterns.recognize.library import MotionLibrary

#: feature weights the held-out choice picks from (largest first: ties keep the model's)
FEATURE_WEIGHTS = (1.0, 0.5, 0.25, 0.125, 0.0625)
#: shape tempers the held-out choice picks from (largest first)
SHAPE_TEMPERS = (1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625)

#: training trials per task scored for the choice (evenly spaced among a task's trials; each
#: is classified under every task, so this bounds the cost of learning many trials)
MAX_TRIALS_PER_TASK = 8

#: tempers of the shape of a trial in progress the held-out choice picks from (ties keep 1);
#: as low as the complete trials' (:data:`SHAPE_TEMPERS`), since a prefix holds no more
PARTIAL_TEMPERS = (0.015625, 0.03125, 0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0)
#: how much of each held-out trial (its first samples) is read as a trial in progress; a
#: temper is chosen for each (:func:`fit_partial_temper`)
PARTIAL_FRACTIONS = (0.2, 0.4, 0.6)
#: held-out trials (or subjects) per task read so, at least (more where the tasks are too few
#: to fill the budget), and in all (tasks spread evenly): each has its task learned again
#: without it, which bounds the cost of learning many tasks
PARTIAL_TRIALS_PER_TASK = 2
MAX_PARTIAL_SETS = 16
#: feature weights of a trial in progress the held-out choice picks from (ties keep the
#: complete trials' weight): as low as the tempers, since a prefix's counts hold less than
#: a complete trial's
PARTIAL_FEATURE_WEIGHTS = (1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625)
#: held-out reads a fraction read needs for a temper of its own (fewer: it takes its
#: neighbours', :func:`~motionpatterns.recognize.core.temper_at`)
MIN_PARTIAL_READS = 4


def held_out_log_score(
    features: NDArray, shape: NDArray, truth: NDArray, weight: float, temper: float = 1.0
) -> float:
    """Summed log belief in the true task after every phase, at one feature weight and
    shape temper.

    ``features`` and ``shape`` are the evidence of each phase, (trial, phase,
    task), or of whole trials, (trial, task).
    """
    f = np.asarray(features, dtype=float)
    s = np.asarray(shape, dtype=float)
    if f.ndim == 2:
        f, s = f[:, None, :], s[:, None, :]
    total = np.cumsum(weight * f + temper * s, axis=1)  # the evidence after each phase
    log_p = total - core.logsumexp(total, axis=-1)[..., None]
    return float(log_p[np.arange(total.shape[0]), :, np.asarray(truth, dtype=int)].sum())


def choose_weights(
    features: NDArray,
    shape: NDArray,
    truth: NDArray,
    grid: Sequence[float] = FEATURE_WEIGHTS,
    tempers: Sequence[float] = SHAPE_TEMPERS,
) -> tuple[float, float, dict[str, float]]:
    """The feature weight and shape temper with the highest held-out log score, and every
    pair's score (keyed ``"w/t"``)."""
    scores = {
        (float(w), float(t)): held_out_log_score(features, shape, truth, w, t)
        for w in grid
        for t in tempers
    }
    best = max(scores.values())
    chosen = max(k for k, v in scores.items() if v >= best - 1e-9 * max(1.0, abs(best)))
    return chosen[0], chosen[1], {f"{w:g}/{t:g}": v for (w, t), v in scores.items()}


def held_out_evidence(
    library: MotionLibrary,
    trials_by_task: Mapping[str, Sequence[xr.Dataset]],
) -> tuple[NDArray, NDArray, NDArray]:
    """(F, S, truth): each training trial's log evidence of each phase under every task,
    (trial, phase, task), held out of its own task: its feature counts and its shape read
    jointly, as a complete trial's.

    At most :data:`MAX_TRIALS_PER_TASK` trials of each task are scored. Trials of tasks
    without leave-one-out evidence (fewer than 3 trials) are left out. The library's feature
    weight and shape temper must be 1 while this runs.
    """
    from motionpatterns.recognize.classify import _feature_evidence, count_tables_of, evidence
    from motionpatterns.recognize.shape import complete_trial_weight

    tasks = library.tasks
    n_steps = max(len(library.task_phases_[t]) for t in tasks)
    rows: dict[str, list[NDArray]] = {"f": [], "s": []}
    truth: list[int] = []
    tables = count_tables_of(library)  # those evidence() reads by default
    loo = getattr(library, "_loo_steps", {})
    for task, trials in trials_by_task.items():
        held = loo.get(str(task), {})
        loo_f, loo_s = held.get("features"), held.get("shape")
        n = len(trials)
        if any(v is None or len(v) != n for v in (loo_f, loo_s)):
            continue
        own = tasks.index(str(task))
        picked = np.unique(np.linspace(0, n - 1, min(n, MAX_TRIALS_PER_TASK)).round().astype(int))
        for r in picked:
            ev = evidence(library, trials[int(r)], likelihood="shape")
            # the trial's counts come with it
            feats = np.zeros_like(ev.draw_loglik)
            _feature_evidence(library, tables, ev.counts, feats, 1.0)  # the weight chosen later
            f = core.predictive_loglik(feats, axis=0)  # (phase, task)
            f[:, own] = 0.0
            f[: loo_f.shape[1], own] = loo_f[r]
            rows["f"].append(f)
            s = core.predictive_loglik(ev.draw_loglik, axis=0)
            s[:, own] = 0.0
            n_own = loo_s.shape[1]
            # at the weight of a complete trial's evidence (:mod:`shape`)
            s[:n_own, own] = loo_s[r] * complete_trial_weight(n_steps, n_own)
            rows["s"].append(s)
            truth.append(own)
    g = len(tasks)
    return (
        np.asarray(rows["f"], dtype=float).reshape(-1, n_steps, g),
        np.asarray(rows["s"], dtype=float).reshape(-1, n_steps, g),
        np.asarray(truth, dtype=int),
    )


def fit_feature_weight(
    library: MotionLibrary, trials_by_task: Mapping[str, Sequence[xr.Dataset]]
) -> dict[str, Any]:
    """Choose and set ``library.feature_weight_`` and ``library.shape_temper_``; returns the
    choice's record.

    The pair is chosen together, on the joint shape of complete trials; trials in
    progress have a weight and a temper of their own (:func:`fit_partial_temper`).
    """
    from motionpatterns.recognize.classify import _has_trajectory

    library.feature_weight_ = 1.0
    library.shape_temper_ = 1.0
    unchosen = {"weight": 1.0, "temper": DEFAULT_SHAPE_TEMPER, "trials": 0, "scores": {}}
    if not _has_trajectory(library):
        library.shape_temper_ = DEFAULT_SHAPE_TEMPER
        return unchosen
    if len(library.tasks) < 2:
        library.shape_temper_ = DEFAULT_SHAPE_TEMPER
        return unchosen
    f, s_joint, truth = held_out_evidence(library, trials_by_task)
    if truth.size == 0:
        library.shape_temper_ = DEFAULT_SHAPE_TEMPER
        return {**unchosen, "trials": int(truth.size)}
    w, t, pairs = choose_weights(f, s_joint, truth)
    library.feature_weight_ = w
    library.shape_temper_ = t
    scores = {f"{g:g}": pairs[f"{g:g}/{t:g}"] for g in FEATURE_WEIGHTS}
    tempers = {f"{u:g}": pairs[f"{w:g}/{u:g}"] for u in SHAPE_TEMPERS}
    return {
        "weight": w,
        "temper": t,
        "trials": int(truth.size),
        "score": pairs[f"{w:g}/{t:g}"],
        "scores": scores,
        "tempers": tempers,
    }


def describe_feature_weight(library: MotionLibrary) -> str:
    """One line saying how the library weighs the feature counts and the shape, and why."""
    from motionpatterns.recognize.classify import feature_weight, shape_temper

    w, t = feature_weight(library), shape_temper(library)
    choice = getattr(library, "feature_weight_choice_", None) or {}
    scores = choice.get("scores") or {}
    if not scores:
        return (
            f"evidence: feature counts at weight {w:g}, the shape of complete trials at temper "
            f"{t:g} (not chosen on data){_describe_partial(library, choice.get('partial') or {})}"
        )
    listed = ", ".join(f"{float(k):g}: {float(v):.2f}" for k, v in scores.items())
    tempers = choice.get("tempers") or {}
    by_t = ", ".join(f"{float(k):g}: {float(v):.2f}" for k, v in tempers.items())
    by = set(getattr(library, "calibration_held_out_", {}).values())
    held = " with their subject's other trials" if by == {"subject"} else ""
    if by == {"subject", "trial"}:
        held = " (with their subject's other trials where a task names several subjects)"
    return (
        f"evidence: feature counts at weight {w:g}, the shape of complete trials at temper "
        f"{t:g}, chosen on {choice.get('trials', 0)} training trials held out of their task"
        f"{held} (log belief in the true task summed over every phase's beliefs, chosen "
        f"together; per weight at the temper chosen: {listed}; per temper at the weight "
        f"chosen: {by_t})"
        f"{_describe_partial(library, choice.get('partial') or {})}"
    )


def _per_fraction(table: float | Mapping[float, float], what: str) -> str:
    if isinstance(table, Mapping):
        at = ", ".join(f"{t:g} after {100 * f:g} %" for f, t in sorted(table.items()))
        return f"{what}s {at} of the tasks' mean duration (interpolated between)"
    return f"{what} {float(table):g}"


def _describe_partial(library: MotionLibrary, choice: Mapping[str, Any]) -> str:
    """The clause of :func:`describe_feature_weight` on the temper of trials in progress."""
    tempers = _per_fraction(getattr(library, "partial_temper_", 1.0), "temper")
    table_w = getattr(library, "partial_feature_weight_", None)
    counts = "" if table_w is None else f", their counts at {_per_fraction(table_w, 'weight')}"
    scores = choice.get("scores") or {}
    if not scores:
        return f"; the shape of trials in progress at {tempers}{counts} (not chosen on data)"

    def per_value(by: Mapping[str, Any]) -> str:
        return ", ".join(f"{float(k):g}: {float(v):.2f}" for k, v in by.items())

    if all(isinstance(v, Mapping) for v in scores.values()):  # a temper per fraction read
        listed = "; ".join(
            f"after {100 * float(f):g} %: {per_value(by)}" for f, by in scores.items()
        )
        read = "(counted at the fraction of the tasks' mean duration each had read)"
    else:  # one temper for every fraction (a file of an earlier version)
        listed = per_value(scores)
        at = " / ".join(f"{100 * f:g}" for f in PARTIAL_FRACTIONS)
        read = f"after {at} % of their samples"
    by_weight = choice.get("weight_scores") or {}
    weighed = ""
    if by_weight:
        weighed = "; per weight of the counts at the temper chosen, " + "; ".join(
            f"after {100 * float(f):g} %: {per_value(by)}" for f, by in by_weight.items()
        )
    return (
        f"; the shape of trials in progress at {tempers}{counts}, chosen on "
        f"{choice.get('reads', 0)} reads of held-out trials {read}, each under its task "
        f"refitted without it (log belief in the true task per temper at the weight chosen, "
        f"{listed}{weighed})"
    )


def check_temper_table(value: Any, name: str = "partial_temper") -> float | dict[float, float]:
    """A stored temper (or feature weight) of trials in progress: one number, or fractions
    read (0, 1] to values, each in (0, 64]; ValueError naming ``name`` and what is wrong."""
    if isinstance(value, Mapping):
        if not value:
            raise ValueError(f"{name} has no fractions")
        table = {float(f): float(t) for f, t in value.items()}
        if not all(0.0 < f <= 1.0 for f in table):
            raise ValueError(f"{name} fractions {sorted(table)} are not in (0, 1]")
        for t in table.values():
            if not 0.0 < t <= 64.0:
                raise ValueError(f"{name} {t} is not in (0, 64]")
        return table
    t = float(value)
    if not 0.0 < t <= 64.0:
        raise ValueError(f"{name} {t} is not in (0, 64]")
    return t


def merge_temper_tables(tables: Sequence[float | Mapping[float, float]]) -> float | dict:
    """The tempers of trials in progress of libraries joined: at each fraction any of them
    chose, the smallest of theirs there (the least confident); one number if all are."""
    fractions = sorted({float(f) for t in tables if isinstance(t, Mapping) for f in t})
    if not fractions:
        return min(float(t) for t in tables)  # type: ignore[arg-type]
    return {f: min(core.temper_at(t, f) for t in tables) for f in fractions}


def partial_totals(
    ev: Any,
    tempers: Sequence[float],
    features: Any | None = None,
    weights: Sequence[float] = (1.0,),
) -> NDArray[np.float64]:
    """(weight, temper, task): the log evidence of a trial in progress so far under each task
    (the sum of its phases' predictives, as the beliefs take it), its feature counts
    multiplied by each of ``weights`` and its shape by each of ``tempers``.

    ``ev`` is the trial's :class:`~motionpatterns.recognize.classify.Evidence` at temper 1
    and feature weight 1 (``partial=True``), ``features`` the same trial's evidence of the
    counts alone (``likelihood="features"``; without it the counts are kept as they are in
    ``ev`` and ``weights`` must be ``(1,)``); a task's shape is the mixture of its modes
    and speeds (``Evidence.shape_parts``), mixed again at each temper, the rest (the turn's
    integral) kept.
    """
    from motionpatterns.recognize.modes import mixture_steps

    ll = np.asarray(ev.draw_loglik, dtype=float)  # (draw, step, task)
    if features is None and tuple(weights) != (1.0,):
        raise ValueError("feature weights need the evidence of the counts alone")
    counts = None if features is None else np.asarray(features.draw_loglik, dtype=float)
    out = np.zeros((len(weights), len(tempers), ll.shape[-1]))
    for g, task in enumerate(ev.tasks):
        rest = ll[:, :, g].copy()
        if counts is not None:
            rest -= counts[:, :, g]  # all but the counts
        part = ev.shape_parts.get(task)
        if part is not None:
            stacked, mix = part  # (component, draw, phase), (component,)
            k = stacked.shape[-1]
            rest[:, :k] -= mixture_steps(stacked, mix)  # all but the shape
        for i, t in enumerate(tempers):
            x = rest.copy()
            if part is not None:
                x[:, :k] += mixture_steps(t * stacked, mix)
            for j, w in enumerate(weights):
                y = x if counts is None else x + w * counts[:, :, g]
                out[j, i, g] = core.predictive_loglik(y, axis=0).sum()
    return out


def _prefix(trial: xr.Dataset, fraction: float) -> xr.Dataset:
    """The first ``fraction`` of a trial's samples (at least three)."""
    from motionpatterns import dims

    n = trial.sizes[dims.TIME]
    return trial.isel({dims.TIME: slice(0, max(3, round(n * fraction)))})


def _closed_form_library(
    library: MotionLibrary, trials_by_task: Mapping[str, Sequence[xr.Dataset]], random_seed: int
) -> MotionLibrary:
    """The library itself where its posterior is the closed-form one, else the same tasks
    learned with it (a sampled posterior cannot take in a task learned with the closed
    forms), at the library's weights: what :func:`fit_partial_temper` adds held-out tasks to."""
    if library.method == "fast":
        return library
    out = type(library)(
        config=library.config,
        model_config=library.model_config,
        sampler_config=library.sampler_config,
        trajectory=library.trajectory,
        method="fast",
        max_modes=library.max_modes,
    )
    out._choose_weights = False  # it takes the library's
    out.alignment_choice_ = library.alignment_choice_
    out._fit_tasks(trials_by_task, random_seed, align=library.task_align_)  # aligned alike
    out.prototypes_ = dict(library.prototypes_)
    out.feature_weight_ = library.feature_weight_
    out.shape_temper_ = library.shape_temper_
    return out


def _choose_partial(
    x: NDArray[np.float64],
    y: NDArray[np.intp],
    nearest: NDArray[np.intp],
    tempers: Sequence[float],
    weights: Sequence[float],
    w_complete: float,
) -> tuple[dict[float, float], dict[float, float], dict[str, Any], dict[str, Any]]:
    """For each fraction read with enough reads, the (temper, feature weight) of the best
    held-out score of reads ``x`` (read, weight, temper, task) of true tasks ``y``, counted
    at fraction ``nearest``; and the scores per temper and per weight at the pair chosen."""
    chosen: dict[float, float] = {}
    chosen_w: dict[float, float] = {}
    scores: dict[str, dict[str, float]] = {}
    weight_scores: dict[str, dict[str, float]] = {}
    for j, f in enumerate(PARTIAL_FRACTIONS):
        m = nearest == j
        if m.sum() < MIN_PARTIAL_READS:
            continue
        score = np.array(
            [
                [
                    held_out_log_score(x[m, a, i], np.zeros_like(x[m, a, i]), y[m], 1.0)
                    for i in range(len(tempers))
                ]
                for a in range(len(weights))
            ]
        )  # (weight, temper)
        best = float(score.max())
        near = np.argwhere(score >= best - 1e-9 * max(1.0, abs(best)))
        a, i = min(
            near.tolist(),
            key=lambda ai: abs(np.log(tempers[ai[1]])) + abs(np.log(weights[ai[0]] / w_complete)),
        )
        chosen[float(f)] = tempers[i]
        chosen_w[float(f)] = weights[a]
        scores[f"{f:g}"] = {f"{t:g}": float(v) for t, v in zip(tempers, score[a], strict=True)}
        weight_scores[f"{f:g}"] = {
            f"{w:g}": float(v) for w, v in zip(weights, score[:, i], strict=True)
        }
    return chosen, chosen_w, scores, weight_scores


def fit_partial_temper(
    library: MotionLibrary,
    trials_by_task: Mapping[str, Sequence[xr.Dataset]],
    random_seed: int = 0,
) -> dict[str, Any]:
    """Choose and set ``library.partial_temper_`` and ``library.partial_feature_weight_``,
    the temper of a trial in progress's shape and the weight of its feature counts; returns
    the choice's record.

    A trial in progress is read point by point in a frame fitted to its samples so far, and
    at every speed its task's durations allow (:mod:`motionpatterns.recognize.shape`), so
    its shape does not hold what the same points of a complete trial hold, and how far it
    errs depends on how much of it has been read (a first reach alike in every task reads as
    evidence; later the frame and the speed are found). Its counts are not a complete
    trial's either: the direction classes are taken about the end point, which a prefix has
    not reached (every step of a complete straight stroke points at its end; a prefix's
    steps point wherever its own last point lies), and successive steps of one short stretch
    of motion are more alike than the model's independent draws. A pair, a weight among
    :data:`PARTIAL_FEATURE_WEIGHTS` and a temper among :data:`PARTIAL_TEMPERS`, is chosen
    for each of :data:`PARTIAL_FRACTIONS`, as the one under which
    training trials read as trials in progress (after each of those fractions of their
    samples) are best predicted, each read counted at the fraction nearest to how much of
    the tasks' mean duration it has read, as a query measures it (its own duration unknown;
    a fraction with fewer than :data:`MIN_PARTIAL_READS` reads takes its neighbours'
    pair). Classification interpolates between them (:func:`.core.temper_at`). The reads: up to
    :data:`PARTIAL_TRIALS_PER_TASK` trials of a task, or more where the tasks are too few to
    fill :data:`MAX_PARTIAL_SETS` so (a task's trials or, where they name several subjects,
    a subject's trials together), :data:`MAX_PARTIAL_SETS` in all, each
    read under every task of the library with its own task learned again without it
    (:meth:`~motionpatterns.recognize.library.MotionLibrary.add_task` on a copy: the shared
    hyperparameters fixed, fast posterior; the task learned alone would read its trials
    about 2 nats lower on LASA). A library sampled with NUTS is read for this as the same
    tasks learned with the closed-form posterior (its approximation), at the library's
    weights. Ties keep the temper nearest 1 and the weight nearest the complete trials'.
    One task, or no task of three trials: temper 1 and the complete trials' weight, not
    chosen.
    """
    import copy

    from motionpatterns.errors import MotionPatternsError
    from motionpatterns.recognize.classify import (
        _has_trajectory,
        _read_fraction,
        describe_query,
        evidence,
    )
    from motionpatterns.recognize.unknown import held_out_sets

    library.partial_temper_ = 1.0
    library.partial_feature_weight_ = float(library.feature_weight_)
    unchosen: dict[str, Any] = {"tempers": {}, "feature_weights": {}, "reads": 0, "scores": {}}
    if not _has_trajectory(library) or len(library.tasks) < 2:
        return unchosen
    tempers = tuple(float(t) for t in PARTIAL_TEMPERS)
    weights = tuple(float(w) for w in PARTIAL_FEATURE_WEIGHTS)
    jobs: list[tuple[str, Sequence[xr.Dataset], NDArray[np.intp]]] = []  # task, trials, held
    eligible: dict[str, list[NDArray[np.intp]]] = {}
    for task, trials in trials_by_task.items():
        sets = held_out_sets(library.train_groups_.get(str(task)), len(trials))
        if len(trials) >= 3 and len(sets) >= 2:
            eligible[str(task)] = sets
    # a library of few tasks reads more of each, up to the budget of sets
    per_task = max(PARTIAL_TRIALS_PER_TASK, -(-MAX_PARTIAL_SETS // max(len(eligible), 1)))
    for task, sets in eligible.items():
        pick = np.linspace(0, len(sets) - 1, min(len(sets), per_task))
        jobs.extend(
            (task, trials_by_task[task], sets[j]) for j in np.unique(pick.round().astype(int))
        )
    if len(jobs) > MAX_PARTIAL_SETS:
        spread = np.unique(np.linspace(0, len(jobs) - 1, MAX_PARTIAL_SETS).round().astype(int))
        jobs = [jobs[j] for j in spread]
    if len(jobs) < 2:
        return unchosen
    base = _closed_form_library(library, trials_by_task, random_seed)
    rows: list[NDArray[np.float64]] = []
    truth: list[int] = []
    read: list[float] = []
    for task, trials, held in jobs:
        g = library.tasks.index(task)
        name = f"{task} (held out)"
        # a copy without what only complete trials read (the joint readers of every task)
        unread = getattr(base, "_stack_cache", None)
        loo = copy.deepcopy(base, {} if unread is None else {id(unread): None})
        loo.method = "fast"
        loo.partial_temper_ = 1.0  # the evidence read at temper 1 and weight 1, re-mixed
        loo.partial_feature_weight_ = 1.0
        try:
            kept = [t for i, t in enumerate(trials) if i not in set(held.tolist())]
            loo.task_align_[name] = base.task_align_.get(task)  # aligned as its task
            loo.add_task(name, kept, random_seed=random_seed)
        except MotionPatternsError:
            continue
        columns = [loo.tasks.index(name if t == task else t) for t in library.tasks]
        for r in held:
            for f in PARTIAL_FRACTIONS:
                prefix = _prefix(trials[int(r)], f)
                try:
                    views = describe_query(loo, prefix, partial=True)
                    ev = evidence(loo, prefix, partial=True, views=views)
                    counted = evidence(
                        loo, prefix, partial=True, views=views, likelihood="features"
                    )
                except MotionPatternsError:
                    continue  # too little of the trial to read
                moved = [v for v in views.values() if v.moved]
                if not moved:
                    continue
                rows.append(partial_totals(ev, tempers, counted, weights)[:, :, columns])
                truth.append(g)
                # how much it has been read as a query measures it (its own duration unknown)
                read.append(_read_fraction(loo, moved[0]))
        del loo  # before the next copy is made
    if not rows:
        return unchosen
    x = np.stack(rows)  # (read, weight, temper, task)
    y = np.asarray(truth)
    anchors = np.asarray(PARTIAL_FRACTIONS, dtype=float)
    nearest = np.argmin(np.abs(np.asarray(read)[:, None] - anchors[None, :]), axis=1)
    chosen, chosen_w, scores, weight_scores = _choose_partial(
        x, y, nearest, tempers, weights, float(library.feature_weight_)
    )
    if not chosen:
        return unchosen
    library.partial_temper_ = chosen
    library.partial_feature_weight_ = chosen_w
    return {
        "tempers": {f"{f:g}": t for f, t in chosen.items()},
        "feature_weights": {f"{f:g}": w for f, w in chosen_w.items()},
        "reads": len(truth),
        "scores": scores,
        "weight_scores": weight_scores,
    }
