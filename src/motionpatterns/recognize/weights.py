"""The weights of the feature counts and of the shape, chosen on held-out trials.

The Dirichlet-multinomial treats the direction classes of successive arc-length
steps as independent draws, but successive steps of one motion are dependent
(a hand that moved right moves right again), so the counts state more evidence
than they hold. The shape evidence is tempered by construction (one phase is
worth one observation, :mod:`motionpatterns.recognize.shape`), but how much one
phase of a curve tells is a property of the data: the points of a phase are not
one observation's worth of independent evidence either, and a trajectory model
that fits its training trials closely predicts a new one more sharply than it
deserves. The feature log-likelihood is therefore multiplied by a weight ``w``
in :data:`FEATURE_WEIGHTS` and the shape's by a weight ``v`` in
:data:`SHAPE_WEIGHTS`, chosen when the library is learned as the pair under
which the training trials (up to :data:`MAX_TRIALS_PER_TASK` per task), each
held out of its own task, are best predicted after every phase:

    (w*, v*) = argmax_(w, v)  sum_r sum_k  log softmax_g( w F_rkg + S_rkg(v) )[task of r],

where ``F_rkg`` and ``S_rkg(v)`` are trial ``r``'s feature and shape log
evidence under task ``g`` summed over its first ``k`` phases (the beliefs a user
sees after phase ``k``), the shape's with its points weighted by ``v`` (the
predictive over the posterior draws of the weighted points, as a query is
scored); for its own task the leave-one-out values of the unknown-task
calibration, :mod:`motionpatterns.recognize.unknown`: the task refitted without
it, or without its subject's trials where the task's trials name two or more
subjects. The log score is a proper scoring rule: it is highest for beliefs as
confident as the held-out trials bear out, not for the most confident ones.
Both weights only temper (see :data:`SHAPE_WEIGHTS`). Ties keep ``v = 1`` (the
construction's) and then the larger ``w``; ``w = v = 1`` (the counts as the
model states them) unless some trial is scored and a trajectory was learned.
The weights are stored with the library and apply to complete trials, trials in
progress and online updates alike; the unknown-task scores are unweighted.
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
#: shape weights the held-out choice picks from (the construction's first: ties keep it). They
#: only temper, as the feature weights do: training trials that every weight recognises
#: (often all of them, where the tasks differ clearly) would always score best under the
#: sharpest beliefs, and a few held-out trials cannot show that those would not be
#: overconfident for a new performer
SHAPE_WEIGHTS = (1.0, 0.5, 0.25)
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
    """The weight of ``grid`` with the highest held-out log score, and every weight's score
    (the shape at weight 1: :func:`choose_weights`)."""
    w, _, scores = choose_weights(features, np.asarray(shape)[None], truth, grid, (1.0,))
    return w, {fw: s for (fw, _), s in scores.items()}


def choose_weights(
    features: NDArray,
    shapes: NDArray,
    truth: NDArray,
    grid: Sequence[float] = FEATURE_WEIGHTS,
    shape_grid: Sequence[float] = SHAPE_WEIGHTS,
) -> tuple[float, float, dict[tuple[float, float], float]]:
    """The feature and shape weights with the highest held-out log score, and every pair's.

    ``shapes`` holds the shape evidence at each weight of ``shape_grid`` along its
    first axis. Ties keep the shape weight that comes first in ``shape_grid``, then
    the larger feature weight.
    """
    scores = {
        (float(w), float(v)): held_out_log_score(features, shapes[j], truth, w)
        for j, v in enumerate(shape_grid)
        for w in grid
    }
    best = max(scores.values())
    tol = 1e-9 * max(1.0, abs(best))
    for v in shape_grid:
        tied = [w for (w, vv), s in scores.items() if vv == float(v) and s >= best - tol]
        if tied:
            return max(tied), float(v), scores
    raise AssertionError("no weight reaches the best score")  # the best is some pair's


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
    choice's record (``scores``: [feature weight, shape weight, log score] rows)."""
    from motionpatterns.recognize.classify import _has_trajectory

    library.feature_weight_ = 1.0
    library.shape_weight_ = 1.0
    none = {"weight": 1.0, "shape_weight": 1.0, "trials": 0, "scores": []}
    if not _has_trajectory(library):
        return none
    f, s, truth = held_out_evidence(library, trials_by_task, SHAPE_WEIGHTS)
    if truth.size == 0 or len(library.tasks) < 2:
        return {**none, "trials": int(truth.size)}
    w, v, scores = choose_weights(f, s, truth)
    library.feature_weight_ = w
    library.shape_weight_ = v
    rows = [[fw, sw, score] for (fw, sw), score in scores.items()]
    return {"weight": w, "shape_weight": v, "trials": int(truth.size), "scores": rows}


def _score_rows(choice: Mapping[str, Any]) -> list[tuple[float, float, float]]:
    """The (feature weight, shape weight, score) rows of a saved choice (of any release)."""
    scores = choice.get("scores") or []
    if isinstance(scores, Mapping):  # feature weights alone, the shape at 1
        return [(float(k), 1.0, float(v)) for k, v in scores.items()]
    return [(float(a), float(b), float(c)) for a, b, c in scores]


def describe_weights(library: MotionLibrary) -> str:
    """One line saying how the library weighs the feature counts and the shape, and why."""
    from motionpatterns.recognize.classify import feature_weight, shape_weight_of

    w, v = feature_weight(library), shape_weight_of(library)
    choice = getattr(library, "feature_weight_choice_", None) or {}
    rows = _score_rows(choice)
    weights = f"feature counts at weight {w:g} and the shape at weight {v:g}"
    if not rows:
        return f"evidence: {weights} (not chosen on data)"
    best: dict[float, tuple[float, float]] = {}
    for fw, sw, score in rows:
        if sw not in best or score > best[sw][1]:
            best[sw] = (fw, score)
    listed = ", ".join(f"{sw:g}: {score:.2f} (counts {fw:g})" for sw, (fw, score) in best.items())
    by = set(getattr(library, "calibration_held_out_", {}).values())
    held = " with their subject's other trials" if by == {"subject"} else ""
    if by == {"subject", "trial"}:
        held = " (with their subject's other trials where a task names several subjects)"
    return (
        f"evidence: {weights}, chosen on "
        f"{choice.get('trials', 0)} training trials held out of their task{held} "
        f"(log belief in the true task summed over every phase's beliefs, the best per "
        f"shape weight: {listed})"
    )
