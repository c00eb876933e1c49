"""Unknown tasks: is the best learned task good enough to explain the trial?

Beliefs are relative: they say which learned task explains a trial best, even
when none explains it at all. A trial is reported as **unknown** when, under
the task it is assigned to, its posterior predictive is far below what that
task's own demonstrations score when held out.

**Scores.** For a trial and a task, per evidence kind:

* ``features``: the log posterior predictive of the trial's feature counts,
  summed over the phases and divided by the number of counts (a log-probability
  per arc-length step, comparable across trials of different lengths);
* ``shape``: the log posterior predictive density of each of the trial's
  comparison points under the task's predictive, averaged over the points
  (:func:`motionpatterns.recognize.shape.point_loglik`; the evidence reads a
  complete trial's points jointly, :mod:`motionpatterns.recognize.shape`).

**Calibration.** When a task is learned, each of its training trials is held
out in turn, the task is refitted on the others (the same closed forms as
:mod:`motionpatterns.model.fast`, fast enough to run at every fit) and the
held-out trial is scored: these leave-one-out scores are what a new genuine
trial of the task looks like. When the task's trials name two or more subjects
(the ``subject`` attribute), a subject's trials are held out together
(:func:`held_out_groups`): a new trial is most often made by someone the library
has not seen, who moves less like the training trials than a repetition by the
same performer does. They are stored with the library. The spread
``sd_g`` of task ``g``'s held-out scores is shrunk towards the pooled one of all
tasks (``prior_df`` pseudo-trials) because a few
demonstrations give a noisy spread.
The threshold of task ``g`` is the lower bound of a one-sided prediction
interval for one more held-out score under a normal model,

    mean_g - t_{df, 1 - alpha} * sd_g * sqrt(1 + 1 / n_g),

with ``n_g`` held-out scores and ``df = n_g - 1 + prior_df`` degrees of
freedom: a genuine new trial falls below it with probability ``alpha`` (default
0.001) if its score is like the held-out ones. Where a subject's trials were
held out together, the scores of one subject share that subject's way of
moving, so they are not ``n_g`` independent draws: the bound is then
predicted from the ``J`` subjects' mean scores (``J - 1 + prior_df`` degrees
of freedom, their spread pooled only with other tasks held out by subject),
widened by the spread of scores within a subject, the two combined by
Welch-Satterthwaite (:func:`thresholds`). The benchmarks measure the actual
rates (new performers, or a first demonstration unlike the others, score lower
than held-out trials of the same session). A trial is unknown when its score
is below the threshold of its predicted task (:attr:`Classification.unknown_kind`
says which score decides).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import stdtrit

from motionpatterns.recognize import core

#: default probability that a genuine trial is reported unknown (normal model)
DEFAULT_ALPHA = 0.001
#: pseudo-trials of the pooled spread in each task's spread
DEFAULT_PRIOR_DF = 4.0


def feature_score(step_loglik: ArrayLike, n_counts: float) -> float:
    """Per-count log predictive from the per-phase log predictives."""
    total = float(np.sum(step_loglik))
    return total / max(float(n_counts), 1.0)


def shape_score(point_loglik: ArrayLike) -> float:
    """Mean log predictive density of the trial's comparison points, each on its own."""
    lp = np.asarray(point_loglik, dtype=float)
    return float(lp.mean()) if lp.size else float("nan")


def held_out_sets(groups: Sequence[Any] | None, n_trials: int) -> list[NDArray[np.intp]]:
    """The trials held out together: each group's (in order of first appearance), or each trial."""
    if groups is None:
        return [np.array([r]) for r in range(n_trials)]
    labels = np.asarray([str(g) for g in groups])
    if labels.size != n_trials:
        raise ValueError(f"{labels.size} group labels for {n_trials} trials")
    return [np.flatnonzero(labels == g) for g in dict.fromkeys(labels.tolist())]


def loo_feature_scores(
    counts: Mapping[str, NDArray],
    draws: int = 200,
    random_seed: int | None = 0,
    shared: Mapping[str, Any] | None = None,
    groups: Sequence[Any] | None = None,
) -> list[float]:
    """Held-out feature scores of each trial of one task (:func:`loo_feature_steps`)."""
    return feature_scores_of(loo_feature_steps(counts, draws, random_seed, shared, groups), counts)


def feature_scores_of(steps: NDArray, counts: Mapping[str, NDArray]) -> list[float]:
    """Feature scores (:func:`feature_score`) of per-phase log predictives (trial, phase)."""
    if steps.shape[0] == 0:
        return []
    n = np.asarray(counts["dir"], dtype=float).sum(axis=(-2, -1)) if "dir" in counts else 0.0
    return [float(v) for v in steps.sum(axis=1) / np.maximum(n, 1.0)]


def loo_feature_steps(
    counts: Mapping[str, NDArray],
    draws: int = 200,
    random_seed: int | None = 0,
    shared: Mapping[str, Any] | None = None,
    groups: Sequence[Any] | None = None,
) -> NDArray[np.float64]:
    """Held-out log predictive of each trial's counts, phase by phase: (trial, phase).

    Summed over the kinds; no rows for fewer than 3 trials. The feature score
    (:func:`loo_feature_scores`) is a row's sum over the number of counts.

    Parameters
    ----------
    counts : mapping of kind ("dir", "ori") to ndarray (trial, phase, class)
        The task's training counts.
    draws : int
        Posterior draws of each leave-one-out fit.
    random_seed : int, optional
        Seed of the draws.
    shared : mapping, optional
        The library's shared hyperparameters (``base_dir``, ``kappa0_dir``,
        ``conc_mu_dir``, the same for ``ori``): each leave-one-out fit then has
        the library's priors, as the trials it will score do (the fast path's
        conditional posterior given them); without them, a task alone with a
        ``Dirichlet(alpha_prior)`` prior.
    groups : sequence, optional
        A label per trial (its subject): the trials of a label are held out
        together, so that a score is that of a performer the fit has not seen
        (:func:`held_out_groups`); default each trial on its own.
    """
    from motionpatterns.model.fast import (
        DEFAULT_FAST_CONFIG,
        _count_part,
        _hierarchical_count_part,
    )

    cfg = {**DEFAULT_FAST_CONFIG, "draws": int(draws)}
    rng = np.random.default_rng(random_seed)
    first = next(iter(counts.values()))
    n_trials, n_phases = first.shape[0], first.shape[1]
    if n_trials < 3:
        return np.zeros((0, n_phases))
    out = np.zeros((n_trials, n_phases))
    for held in held_out_sets(groups, n_trials):
        keep = np.ones(n_trials, dtype=bool)
        keep[held] = False
        for kind, x in counts.items():
            x = np.asarray(x, dtype=float)
            tot = np.zeros(int(keep.sum()), dtype=int)
            names = [f"{v}_{kind}" for v in ("base", "kappa0", "conc_mu")]
            if shared is not None and all(n in shared for n in names):
                fixed = {n.rsplit("_", 1)[0]: shared[n] for n in names}
                theta, conc, _ = _hierarchical_count_part(x[keep], tot, 1, cfg, rng, fixed)
            else:
                theta, conc = _count_part(x[keep], tot, 1, cfg, rng)
            alpha = core.marginal_alpha(theta[:, 0], conc[:, 0])  # (S, P, C)
            for r in held:
                out[r] += core.predictive_loglik(core.dirmult_logpmf(x[r][None], alpha), axis=0)
    return out


def loo_shape_scores(
    points: Sequence[Sequence[tuple[NDArray, NDArray]]],
    trial_coefs: NDArray,
    noise_sd: NDArray,
    bounds: Sequence[NDArray],
    edges: NDArray,
    continuity: str,
    modes: Sequence[int] | None = None,
    groups: Sequence[Any] | None = None,
    prior_var: NDArray | None = None,
) -> list[float]:
    """Held-out shape scores of each training trial of one task (:func:`loo_shape_steps`)."""
    scores, _, _ = loo_shape_steps(
        points, trial_coefs, noise_sd, bounds, edges, continuity, modes, groups, prior_var=prior_var
    )
    return [float(v) for v in scores]


def loo_shape_steps(
    points: Sequence[Sequence[tuple[NDArray, NDArray]]],
    trial_coefs: NDArray,
    noise_sd: NDArray,
    bounds: Sequence[NDArray],
    edges: NDArray,
    continuity: str,
    modes: Sequence[int] | None = None,
    groups: Sequence[Any] | None = None,
    turn: tuple[float, float] | None = None,
    prior_var: NDArray | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Held-out shape scores (trial,), joint log densities phase by phase (trial, phase), and
    the points' marginal log densities summed per phase (trial, phase).

    ``points`` are each trial's ``(u, positions)`` at the task's comparison points
    (:func:`motionpatterns.recognize.shape.full_positions`) of each mode's phase
    ``bounds`` (mode, phase + 1; :func:`motionpatterns.recognize.library.mode_bounds`);
    ``trial_coefs`` (trial, axis, basis) their curves' coefficients; ``modes``
    their mode labels. The held-out trial is scored under the mean and spread of
    the others of each mode that keeps a trial (each mode's own spread under the
    model's prior, as the library predicts; the score is the best mode's, and
    the phase steps are that mode's;
    :meth:`~motionpatterns.recognize.shape.ShapeTerms.joint_steps`);
    with ``groups`` (see :func:`loo_feature_steps`), of the other groups'
    trials, predicted as a new subject's where the library predicts a new trial
    so (:func:`motionpatterns.recognize.shape.subject_groups`); ``prior_var``
    the model's trial spread (:func:`motionpatterns.recognize.shape.prior_spread`).
    ``turn`` ``(sd, weight)``: the task's turn prior (radians) and the weight of
    a complete trial's points; each held-out trial is then read turned as a new
    trial is (:func:`motionpatterns.recognize.shape.turn_laplace`; the joint
    density at the turn polished on it, ``ShapeTerms.turned_steps``), and the
    turn's integral is added to its first phase (in units of the untempered
    evidence). Empty for fewer than 3 trials.
    """
    from motionpatterns.recognize.modes import within_mode_prior
    from motionpatterns.recognize.shape import (
        DEFAULT_POINTS_PER_PHASE,
        point_loglik,
        shape_terms,
        subject_groups,
        surrogate_turn,
    )

    b = np.asarray(trial_coefs, dtype=float)
    n_trials = b.shape[0]
    n_phases = np.asarray(bounds[0]).size - 1
    lab = np.zeros(n_trials, dtype=int) if modes is None else np.asarray(modes, dtype=int)
    if n_trials < 3:
        return np.zeros(0), np.zeros((0, n_phases)), np.zeros((0, n_phases))
    scores = np.zeros(n_trials)
    sums = np.zeros((n_trials, n_phases))
    point_sums = np.zeros((n_trials, n_phases))
    # predicted as a new subject's where the library predicts a new trial so
    by_subject = subject_groups(groups)
    for held in held_out_sets(groups, n_trials):
        keep = np.ones(n_trials, dtype=bool)
        keep[held] = False
        dev = b[keep] - np.stack([b[keep & (lab == lab[i])].mean(0) for i in np.flatnonzero(keep)])
        best = np.full(held.size, -np.inf)
        prior = None
        if prior_var is not None:  # about the kept trials' modes (within_mode_prior)
            prior = within_mode_prior(prior_var, b[keep], dev, np.unique(lab[keep]).size)
        for m in np.unique(lab[keep]):
            own = keep & (lab == m)
            if prior is None and own.sum() < 2:
                continue  # one trial has no spread without the model's prior
            kept = None if by_subject is None else [by_subject[i] for i in np.flatnonzero(own)]
            terms = shape_terms(
                np.asarray(bounds[m], dtype=float),
                edges,
                continuity,
                b[own].mean(0)[None],
                b[own],
                noise_sd,
                groups=kept,
                prior_var=prior,
            )
            for j, r in enumerate(held):
                u, y = points[r][m]
                phase = terms.phase_of(u)
                read = (u, phase, n_phases, y, None)
                gain, turned = 0.0, y
                if turn is not None and turn[0] > 0 and len(u):
                    g, turned, theta = surrogate_turn(terms, u, y, None, turn[1], turn[0])
                    # in units of the untempered joint evidence of a complete trial (a
                    # point weighs turn[1], DEFAULT_POINTS_PER_PHASE of them one phase)
                    w = turn[1] * DEFAULT_POINTS_PER_PHASE
                    step = terms.turned_steps(*read, w, (theta, turn[0]))[0] / w
                    gain = g / turn[1]  # in units of a point's log density
                else:
                    step = terms.joint_steps(*read)[0]
                lp = point_loglik(terms, u, turned)[0]
                score = shape_score(lp)
                if score > best[j]:
                    best[j] = score
                    sums[r] = step
                    point_sums[r] = np.bincount(phase, weights=lp, minlength=n_phases)
                    point_sums[r, 0] += gain
        scores[held] = best
    return scores, sums, point_sums


def held_out_groups(subjects: Sequence[Any]) -> list[str] | None:
    """The held-out groups of a task's trials by their subjects, or None (each trial alone).

    The trials of a subject are held out together when the task's trials name at
    least two subjects and every subject leaves at least two trials of the
    others to fit: the held-out scores are then those of a new performer, which
    is what a recogniser meets in use. Otherwise (one performer, or subjects not
    named) each trial is held out on its own.
    """
    labels = [str(s) for s in subjects]
    named = [s for s in labels if s not in ("", "unknown", "None")]
    if len(named) != len(labels) or len(set(labels)) < 2:
        return None
    if any(len(labels) - labels.count(s) < 2 for s in set(labels)):
        return None
    return labels


def _score_units(
    scores: NDArray, groups: Sequence[Any] | None
) -> tuple[NDArray, float, float, str]:
    """The units a new trial's score is predicted from, the variance they leave out with
    its degrees of freedom, and what a unit is (``"trial"`` or ``"subject"``).

    Held out by trial: the scores themselves, nothing left out. Held out by
    subject: the subjects' mean scores, whose spread holds that of subjects plus
    ``1/n`` of the spread within a subject; a new subject's trial adds the other
    ``(1 - 1/n)`` of it (``n`` scores per subject on average), known from
    ``N - J`` degrees of freedom.
    """
    split = core.subject_split(scores, groups)
    if split is None:
        return scores, 0.0, np.inf, "trial"
    within = float(np.sum(split.within**2) / split.within_df)
    return split.means, within * split.shrink, float(split.within_df), "subject"


def thresholds(
    calibration: Mapping[str, Mapping[str, Sequence[float]]],
    alpha: float = DEFAULT_ALPHA,
    prior_df: float = DEFAULT_PRIOR_DF,
    groups: Mapping[str, Sequence[Any] | None] | None = None,
) -> dict[str, dict[str, float]]:
    """Per task and kind, the score below which a trial is unknown (see the module).

    ``groups`` gives, per task, the subject of each held-out score when a
    subject's trials were held out together: a new trial is then a new
    subject's, predicted from the subjects' mean scores (``J - 1`` degrees of
    freedom for ``J`` subjects) plus the spread within a subject (the two
    variances' degrees of freedom combined by :func:`_satterthwaite`), and the
    spread of the subjects' means is pooled only with that of other tasks
    held out by subject. Tasks with fewer than 3 held-out scores get no
    threshold (never unknown).
    """
    out: dict[str, dict[str, float]] = {}
    kinds = {k for c in calibration.values() for k in c}
    for kind in kinds:
        per = {
            t: _score_units(np.asarray(c[kind], dtype=float), (groups or {}).get(t))
            for t, c in calibration.items()
            if kind in c and len(c[kind]) >= 3 and np.all(np.isfinite(c[kind]))
        }
        for unit in ("trial", "subject"):
            alike = {t: parts[:3] for t, parts in per.items() if parts[3] == unit}
            if not alike:
                continue
            ss = sum(((v - v.mean()) ** 2).sum() for v, _, _ in alike.values())
            pooled = ss / max(sum(v.size - 1 for v, _, _ in alike.values()), 1)
            w = prior_df if len(alike) > 1 else 0.0
            for t, (v, extra, extra_df) in alike.items():
                own = v.var(ddof=1)
                var = ((v.size - 1) * own + w * pooled) / (v.size - 1 + w)
                units = var * (1 + 1 / v.size)
                df = _satterthwaite(units, v.size - 1 + w, extra, extra_df)
                q = stdtrit(df, 1.0 - alpha)  # Student-t quantile
                out.setdefault(t, {})[kind] = float(v.mean() - q * np.sqrt(units + extra))
    return out


def _satterthwaite(a: float, df_a: float, b: float, df_b: float) -> float:
    """Degrees of freedom of the sum of two variance estimates (Welch-Satterthwaite).

    A spread of subjects' means much larger than the spread within a subject
    is known from the subjects (``df_a``), a small one from the trials.
    """
    if b <= 0.0:
        return df_a
    den = a * a / df_a + (0.0 if np.isinf(df_b) else b * b / df_b)
    return float((a + b) ** 2 / den) if den > 0 else df_a
