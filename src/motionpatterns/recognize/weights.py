"""The weight of the feature counts against the shape, chosen on held-out trials.

The Dirichlet-multinomial treats the direction classes of successive arc-length
steps as independent draws, but successive steps of one motion are dependent
(a hand that moved right moves right again), so the counts state more evidence
than they hold; the shape evidence is tempered by construction (one phase is
worth one observation, :mod:`motionpatterns.recognize.shape`). The feature
log-likelihood is therefore multiplied by a weight ``w`` in
:data:`FEATURE_WEIGHTS`, chosen when the library is learned as the one under
which the training trials (up to :data:`MAX_TRIALS_PER_TASK` per task), each held out of
its own task, are best predicted after every phase:

    w* = argmax_w  sum_r sum_k  log softmax_g( w F_rkg + S_rkg )[task of r],

where ``F_rkg`` and ``S_rkg`` are trial ``r``'s feature and shape log evidence
under task ``g`` summed over its first ``k`` phases (the beliefs a user sees
after phase ``k``; for its own task the leave-one-out
values of the unknown-task calibration, :mod:`motionpatterns.recognize.unknown`:
the task refitted without it, or without its subject's trials where the task's
trials name two or more subjects). Ties go to the larger weight; ``w = 1`` (the
counts as the model states them) unless some trial is scored and a trajectory
was learned. The weight is stored with the library and applies to complete
trials, trials in progress and online updates alike; the unknown-task scores
are unweighted.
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


def held_out_evidence(
    library: MotionLibrary, trials_by_task: Mapping[str, Sequence[xr.Dataset]]
) -> tuple[NDArray, NDArray, NDArray]:
    """(F, S, truth): each training trial's log evidence of each phase under every task,
    (trial, phase, task), held out of its own task.

    At most :data:`MAX_TRIALS_PER_TASK` trials of each task are scored. Trials of
    tasks without leave-one-out evidence (fewer than 3 trials) are left out.
    The library's feature weight must be 1 while this runs.
    """
    from motionpatterns.recognize.classify import _feature_evidence, count_tables_of, evidence
    from motionpatterns.recognize.shape import complete_point_weight

    tasks = library.tasks
    n_steps = max(len(library.task_phases_[t]) for t in tasks)
    rows_f: list[NDArray] = []
    rows_s: list[NDArray] = []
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
            ev = evidence(library, trial, likelihood="shape")  # the trial's counts come with it
            feats = np.zeros_like(ev.draw_loglik)
            _feature_evidence(library, tables, ev.counts, feats)
            f = core.predictive_loglik(feats, axis=0)  # (phase, task)
            s = core.predictive_loglik(ev.draw_loglik, axis=0)
            f[:, own] = 0.0
            s[:, own] = 0.0
            f[: loo_f.shape[1], own] = loo_f[r]
            # each phase's points at the weight of a complete trial's (:mod:`shape`)
            s[:n_own, own] = loo_s[r] * complete_point_weight(n_steps, n_own)
            rows_f.append(f)
            rows_s.append(s)
            truth.append(own)
    g = len(tasks)
    return (
        np.asarray(rows_f, dtype=float).reshape(-1, n_steps, g),
        np.asarray(rows_s, dtype=float).reshape(-1, n_steps, g),
        np.asarray(truth, dtype=int),
    )


def fit_feature_weight(
    library: MotionLibrary, trials_by_task: Mapping[str, Sequence[xr.Dataset]]
) -> dict[str, Any]:
    """Choose and set ``library.feature_weight_``; returns the choice's record."""
    from motionpatterns.recognize.classify import _has_trajectory

    library.feature_weight_ = 1.0
    if not _has_trajectory(library):
        return {"weight": 1.0, "trials": 0, "scores": {}}
    f, s, truth = held_out_evidence(library, trials_by_task)
    if truth.size == 0 or len(library.tasks) < 2:
        return {"weight": 1.0, "trials": int(truth.size), "scores": {}}
    w, scores = choose_feature_weight(f, s, truth)
    library.feature_weight_ = w
    return {"weight": w, "trials": int(truth.size), "scores": scores}


def describe_feature_weight(library: MotionLibrary) -> str:
    """One line saying how the library weighs the feature counts, and why."""
    from motionpatterns.recognize.classify import feature_weight

    w = feature_weight(library)
    choice = getattr(library, "feature_weight_choice_", None) or {}
    scores = choice.get("scores") or {}
    if not scores:
        return f"evidence: feature counts at weight {w:g} against the shape (not chosen on data)"
    listed = ", ".join(f"{float(k):g}: {float(v):.2f}" for k, v in scores.items())
    by = set(getattr(library, "calibration_held_out_", {}).values())
    held = " with their subject's other trials" if by == {"subject"} else ""
    if by == {"subject", "trial"}:
        held = " (with their subject's other trials where a task names several subjects)"
    return (
        f"evidence: feature counts at weight {w:g} against the shape, chosen on "
        f"{choice.get('trials', 0)} training trials held out of their task{held} "
        f"(log belief in the true task summed over every phase's beliefs, per weight: {listed})"
    )
