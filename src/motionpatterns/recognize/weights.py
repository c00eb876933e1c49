"""The weights of the feature counts and of the shape, chosen on held-out trials.

The Dirichlet-multinomial treats the direction classes of successive arc-length
steps as independent draws, but successive steps of one motion are dependent
(a hand that moved right moves right again), so the counts state more evidence
than they hold; the shape evidence is tempered by construction (one phase is
worth one observation, :mod:`motionpatterns.recognize.shape`). Two choices are
made when the library is learned, both on the training trials (up to
:data:`MAX_TRIALS_PER_TASK` per task), each held out of its own task, scored by
the log belief in their task after every phase:

    score(w, t) = sum_r sum_k  log softmax_g( t (w F_rkg) + S_rkg(t) )[task of r],

where ``F_rkg`` and ``S_rkg(t)`` are trial ``r``'s feature and shape log
evidence under task ``g`` summed over its first ``k`` phases (the beliefs a user
sees after phase ``k``), the shape's with its points weighted by ``t`` (the
predictive over the posterior draws of the weighted points, as a query is
scored); for its own task the leave-one-out values of the unknown-task
calibration, :mod:`motionpatterns.recognize.unknown`: the task refitted without
it, or without its subject's trials where the task's trials name two or more
subjects.

1. **The balance**: the feature weight ``w`` in :data:`FEATURE_WEIGHTS` with the
   highest ``score(w, 1)`` (ties go to the larger weight).
2. **The temperature**: then ``t`` in :data:`TEMPERATURES` with the highest
   ``score(w, t)`` (ties go to 1). It scales all the evidence alike, so it leaves
   the balance, and every task ranked first, as they were (to within the
   predictive over the draws): it only makes the beliefs as confident as the
   held-out trials bear out. The log score is a proper scoring rule, highest
   for beliefs that are neither over- nor underconfident. Temperatures only
   temper (see :data:`TEMPERATURES`).

The library stores the counts' weight ``t w`` and the shape's ``t``; both are
1 unless some trial is scored and a trajectory was learned. They apply to
complete trials, trials in progress and online updates alike; the unknown-task
scores are unweighted.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from motionpatterns.recognize import core

if TYPE_CHECKING:
    import xarray as xr

    from motionpatterns.recognize.library import MotionLibrary

#: feature weights the held-out choice picks from (largest first: ties keep the model's)
FEATURE_WEIGHTS = (1.0, 0.5, 0.25, 0.125, 0.0625)
#: temperatures the held-out choice picks from (1 first: ties keep it). They only temper: training
#: trials that every temperature recognises (often all of them, where the tasks differ clearly)
#: would always score best under the sharpest beliefs, and a few held-out trials cannot show
#: that those would not be overconfident for a new performer
TEMPERATURES = (1.0, 0.5, 0.25)
#: training trials per task scored for the choice (evenly spaced among a task's trials; each
#: is classified under every task, so this bounds the cost of learning many trials)
MAX_TRIALS_PER_TASK = 8


def held_out_log_score(features: NDArray, shape: NDArray, truth: NDArray, weight: float) -> float:
    """Summed log belief in the true task after every phase, at one feature weight.

    ``features`` and ``shape`` are the evidence of each phase, (trial, phase,
    task), or of whole trials, (trial, task).
    """
    f = np.asarray(features, dtype=float)
    s = np.asarray(shape, dtype=float)
    if f.ndim == 2:
        f, s = f[:, None, :], s[:, None, :]
    total = np.cumsum(weight * f + s, axis=1)  # the evidence after each phase
    log_p = total - core.logsumexp(total, axis=-1)[..., None]
    return float(log_p[np.arange(total.shape[0]), :, np.asarray(truth, dtype=int)].sum())


def choose_feature_weight(
    features: NDArray, shape: NDArray, truth: NDArray, grid: Sequence[float] = FEATURE_WEIGHTS
) -> tuple[float, dict[float, float]]:
    """The weight of ``grid`` with the highest held-out log score, and every weight's score."""
    scores = {float(w): held_out_log_score(features, shape, truth, w) for w in grid}
    best = max(scores.values())
    chosen = max(w for w, s in scores.items() if s >= best - 1e-9 * max(1.0, abs(best)))
    return chosen, scores


def choose_weights(
    features: NDArray,
    shapes: NDArray,
    truth: NDArray,
    grid: Sequence[float] = FEATURE_WEIGHTS,
    temperatures: Sequence[float] = TEMPERATURES,
) -> tuple[float, float, dict[float, float], dict[float, float]]:
    """The balance, then the temperature (see the module).

    ``shapes`` holds the shape evidence with its points weighted by each of
    ``temperatures`` (the first 1) along its first axis. Returns the feature
    weight ``w`` (at temperature 1), the temperature ``t``, every feature
    weight's score and every temperature's.
    """
    if float(temperatures[0]) != 1.0:
        raise ValueError(f"the first temperature must be 1, got {temperatures[0]}")
    w, balance = choose_feature_weight(features, shapes[0], truth, grid)
    scores = {
        float(t): held_out_log_score(features, shapes[j], truth, w * float(t))
        for j, t in enumerate(temperatures)
    }
    best = max(scores.values())
    tol = 1e-9 * max(1.0, abs(best))
    t = next(float(t) for t in temperatures if scores[float(t)] >= best - tol)
    return w, t, balance, scores


def held_out_evidence(
    library: MotionLibrary,
    trials_by_task: Mapping[str, Sequence[xr.Dataset]],
    shape_weights: Sequence[float] = (1.0,),
) -> tuple[NDArray, NDArray, NDArray]:
    """(F, S, truth): each training trial's log evidence of each phase under every task,
    F (trial, phase, task), held out of its own task, and S (weight, trial, phase, task)
    the shape's with its points weighted by each of ``shape_weights``.

    At most :data:`MAX_TRIALS_PER_TASK` trials of each task are scored. Trials of
    tasks without leave-one-out evidence (fewer than 3 trials) are left out.
    The library's feature weight must be 1 while this runs. The shape's weight
    scales every point's log density, so the evidence at each weight is the
    predictive over the draws of the weighted sums (exact for tasks of one mode;
    a task of several modes mixes its modes' weighted sums as a query does, to
    within that mixture).
    """
    from motionpatterns.recognize.classify import _feature_evidence, count_tables_of, evidence
    from motionpatterns.recognize.shape import complete_point_weight

    tasks = library.tasks
    n_steps = max(len(library.task_phases_[t]) for t in tasks)
    rows_f: list[NDArray] = []
    rows_s: list[list[NDArray]] = []
    truth: list[int] = []
    tables = count_tables_of(library)  # those evidence() reads by default
    loo = getattr(library, "_loo_steps", {})
    for task, trials in trials_by_task.items():
        held = loo.get(str(task), {})
        loo_f, loo_s = held.get("features"), held.get("shape")
        if loo_f is None or loo_s is None or not len(loo_f) == len(loo_s) == len(trials):
            continue
        own = tasks.index(str(task))
        n_own = loo_s.shape[1]
        n = len(trials)
        picked = np.unique(np.linspace(0, n - 1, min(n, MAX_TRIALS_PER_TASK)).round().astype(int))
        for r in picked:
            trial = trials[int(r)]
            # the trial's counts come with it
            ev = evidence(library, trial, likelihood="shape", shape_weight=1.0)
            feats = np.zeros_like(ev.draw_loglik)
            _feature_evidence(library, tables, ev.counts, feats)
            f = core.predictive_loglik(feats, axis=0)  # (phase, task)
            f[:, own] = 0.0
            f[: loo_f.shape[1], own] = loo_f[r]
            per_weight = []
            for v in shape_weights:
                s = core.predictive_loglik(float(v) * ev.draw_loglik, axis=0)
                s[:, own] = 0.0
                # each phase's points at the weight of a complete trial's (:mod:`shape`)
                s[:n_own, own] = float(v) * loo_s[r] * complete_point_weight(n_steps, n_own)
                per_weight.append(s)
            rows_f.append(f)
            rows_s.append(per_weight)
            truth.append(own)
    g = len(tasks)
    return (
        np.asarray(rows_f, dtype=float).reshape(-1, n_steps, g),
        np.moveaxis(
            np.asarray(rows_s, dtype=float).reshape(-1, len(shape_weights), n_steps, g), 1, 0
        ),
        np.asarray(truth, dtype=int),
    )


def fit_weights(
    library: MotionLibrary, trials_by_task: Mapping[str, Sequence[xr.Dataset]]
) -> dict[str, Any]:
    """Choose and set ``library.feature_weight_`` and ``library.shape_weight_``; returns the
    choice's record (``balance`` and ``scores``: the feature weights' at temperature 1,
    ``temperature`` and ``temperature_scores``)."""
    from motionpatterns.recognize.classify import _has_trajectory

    library.feature_weight_ = 1.0
    library.shape_weight_ = 1.0
    none: dict[str, Any] = {"weight": 1.0, "shape_weight": 1.0, "trials": 0, "scores": {}}
    if not _has_trajectory(library):
        return none
    f, s, truth = held_out_evidence(library, trials_by_task, TEMPERATURES)
    if truth.size == 0 or len(library.tasks) < 2:
        return {**none, "trials": int(truth.size)}
    w, t, balance, scores = choose_weights(f, s, truth)
    library.feature_weight_ = w * t
    library.shape_weight_ = t
    return {
        "weight": w * t,
        "shape_weight": t,
        "trials": int(truth.size),
        "balance": w,
        "scores": balance,
        "temperature": t,
        "temperature_scores": scores,
    }


def describe_weights(library: MotionLibrary) -> str:
    """One line saying how the library weighs the feature counts and the shape, and why."""
    from motionpatterns.recognize.classify import feature_weight, shape_weight_of

    w, t = feature_weight(library), shape_weight_of(library)
    choice = getattr(library, "feature_weight_choice_", None) or {}
    scores = choice.get("scores") or {}
    weights = f"feature counts at weight {w:g} and the shape at weight {t:g}"
    if not scores:
        return f"evidence: {weights} (not chosen on data)"
    listed = ", ".join(f"{float(k):g}: {float(v):.2f}" for k, v in scores.items())
    balance = float(choice.get("balance", w))
    temps = choice.get("temperature_scores") or {}
    by = set(getattr(library, "calibration_held_out_", {}).values())
    held = " with their subject's other trials" if by == {"subject"} else ""
    if by == {"subject", "trial"}:
        held = " (with their subject's other trials where a task names several subjects)"
    text = (
        f"evidence: {weights}, chosen on {choice.get('trials', 0)} training trials held out "
        f"of their task{held} (log belief in the true task summed over every phase's beliefs): "
        f"the counts at {balance:g} against the shape (per weight: {listed})"
    )
    if temps:
        per_t = ", ".join(f"{float(k):g}: {float(v):.2f}" for k, v in temps.items())
        text += f", then both at temperature {t:g} (per temperature: {per_t})"
    return text
