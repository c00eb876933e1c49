"""NumPy core of recognition: posterior predictive log-likelihoods and belief updates.

Arrays put the working axes last: the feature classes of a count vector are the
last axis; posterior draws come first. Every function is vectorised over the
leading axes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import gammaln

#: posterior draws used per classification: enough for the predictive integral and
#: the belief intervals, few enough for sub-millisecond online updates
DEFAULT_MAX_DRAWS = 200


def dirmult_logpmf(x: ArrayLike, alpha: ArrayLike) -> NDArray[np.float64]:
    """Log-probability of counts ``x`` under a Dirichlet-multinomial with ``alpha``.

    Parameters
    ----------
    x : array_like, (..., C)
        Counts (non-negative integers); broadcast against ``alpha``.
    alpha : array_like, (..., C)
        Positive concentration parameters (``concentration * theta``).

    Returns
    -------
    numpy.ndarray, (...)
        ``log DirMult(x | n = sum(x), alpha)``, including the multinomial
        coefficient, so values of different count vectors are comparable.
    """
    x = np.asarray(x, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    n = x.sum(-1)
    a = alpha.sum(-1)
    coef = gammaln(n + 1.0) - gammaln(x + 1.0).sum(-1)
    return coef + gammaln(a) - gammaln(n + a) + (gammaln(x + alpha) - gammaln(alpha)).sum(-1)


@dataclass(frozen=True)
class DirMultTerms:
    """Dirichlet-multinomial parameters with the terms that do not depend on the counts.

    :meth:`logpmf` equals :func:`dirmult_logpmf` (to rounding, tested) but
    evaluates the log-gamma functions of the parameters once, when the terms are
    made, and per query only those of the classes that were counted (a class
    with no count adds ``gammaln(alpha) - gammaln(alpha) = 0``).
    """

    alpha: NDArray[np.float64]  #: (draw, phase, class)
    log_gamma_alpha: NDArray[np.float64]  #: (draw, phase, class)
    total: NDArray[np.float64]  #: (draw, phase) ``sum(alpha)``
    log_gamma_total: NDArray[np.float64]  #: (draw, phase)

    @classmethod
    def of(cls, alpha: ArrayLike) -> DirMultTerms:
        """The terms of ``alpha`` (draw, phase, class)."""
        a = np.asarray(alpha, dtype=float)
        total = a.sum(-1)
        return cls(a, gammaln(a), total, gammaln(total))

    def logpmf(self, x: ArrayLike) -> NDArray[np.float64]:
        """``dirmult_logpmf(x[None], alpha)`` for counts ``x`` (phase, class): (draw, phase)."""
        x = np.asarray(x, dtype=float)
        n = x.sum(-1)
        coef = gammaln(n + 1.0) - gammaln(x + 1.0).sum(-1)
        out = coef + self.log_gamma_total - gammaln(n + self.total)
        phase, cls = np.nonzero(x)
        if phase.size:
            a = self.alpha[:, phase, cls]
            terms = gammaln(x[phase, cls] + a) - self.log_gamma_alpha[:, phase, cls]
            # the classes of a phase are adjacent (nonzero's order): summed run by run
            first = np.flatnonzero(np.concatenate([[True], phase[1:] != phase[:-1]]))
            out[:, phase[first]] += np.add.reduceat(terms, first, axis=1)
        return out


def draw_indices(n: int, max_draws: int | None, seed: int) -> NDArray[np.intp]:
    """The posterior draws used: all ``n``, or a sorted random subset of ``max_draws``.

    Every part of a classification (feature counts, shape, online tracker) takes
    its draws through this, so that the same seed selects the same draws.
    """
    if max_draws is None or n <= max_draws:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size=max_draws, replace=False))


def marginal_alpha(theta_draws: ArrayLike, conc: ArrayLike) -> NDArray[np.float64]:
    """Dirichlet-multinomial parameters of a new trial with ``theta`` integrated out.

    A new trial's class probabilities vary around ``theta`` with concentration
    ``c`` (trial-to-trial variability), and ``theta`` itself is uncertain. Summing
    posterior draws of ``DirMult(x | c theta)`` over ``theta`` is a noisy estimate
    of the predictive: a few draws that happen to favour the trial's rare classes
    dominate it, and beliefs then change with the draws used. Instead ``theta`` is
    integrated out by matching the first two moments: if its posterior is about
    ``Dirichlet(A mean)`` (``A + 1 = sum(mean (1 - mean)) / sum(var)``, exact for a
    Dirichlet), a new trial's probabilities have mean ``mean`` and the variance of
    a Dirichlet with concentration ``C``, ``C + 1 = (A + 1)(c + 1) / (A + c + 1)``.
    The concentration ``c`` is still integrated over its draws.

    Parameters
    ----------
    theta_draws : array_like, (N, ..., C)
        Posterior draws of ``theta`` (all of them: they only give its moments).
    conc : array_like, (S, ...)
        Draws of the concentration.

    Returns
    -------
    numpy.ndarray, (S, ..., C)
        ``C_s * mean`` for each concentration draw.
    """
    th = np.asarray(theta_draws, dtype=float)
    c = np.asarray(conc, dtype=float)
    mean = th.mean(axis=0)
    spread = (mean * (1.0 - mean)).sum(-1)
    var = th.var(axis=0).sum(-1)
    a_plus_1 = np.where(var > 0, spread / np.maximum(var, 1e-300), np.inf)
    a = np.clip(a_plus_1 - 1.0, 1e-6, 1e12)
    big = (a + 1.0) * (c + 1.0) / (a + c + 1.0) - 1.0
    return np.maximum(big, 1e-9)[..., None] * np.clip(mean, 1e-12, None)


def logsumexp(
    a: ArrayLike, axis: int = -1, keepdims: bool = False, overwrite_input: bool = False
) -> NDArray[np.float64]:
    """``log(sum(exp(a)))`` along ``axis``, computed stably.

    The plain NumPy form of :func:`scipy.special.logsumexp` for real arrays
    (equal to it to rounding, tested), without its per-call overhead of about
    0.3 ms, which dominates the small arrays of one belief update. A slice of
    ``-inf`` gives ``-inf``, one holding ``+inf`` gives ``+inf``, NaN propagates.
    ``overwrite_input``: a float64 array ``a`` may be used as the work space (its
    values are lost), which saves two passes over a large array.
    """
    x = np.asarray(a, dtype=float)
    top = np.max(x, axis=axis, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore", over="ignore"):  # -inf and +inf slices
        if overwrite_input and x is a and x.flags.writeable:
            x -= top
            np.exp(x, out=x)
            e = x
        else:
            e = np.exp(x - top)
        out = np.log(np.sum(e, axis=axis, keepdims=True)) + top
    return out if keepdims else np.squeeze(out, axis=axis)


def predictive_loglik(
    draw_loglik: ArrayLike, axis: int = 0, overwrite_input: bool = False
) -> NDArray[np.float64]:
    """Log of the posterior predictive: the mean over draws of the likelihood.

    ``log mean_s exp(l_s)``, computed stably; ``axis`` is the draw axis;
    ``overwrite_input`` as in :func:`logsumexp`.
    """
    ll = draw_loglik if overwrite_input else np.asarray(draw_loglik, dtype=float)
    n = np.shape(ll)[axis]
    return logsumexp(ll, axis=axis, overwrite_input=overwrite_input) - np.log(n)


def temper_at(table: float | Mapping[float, float], read: float) -> float:
    """A temper of trials in progress (``partial_temper_``) after ``read`` of the tasks'
    mean duration.

    ``table`` is one temper, or the temper chosen after each of several fractions read
    (:func:`motionpatterns.recognize.weights.fit_partial_temper`): between them it is
    interpolated linearly in its logarithm, before the first and after the last it is theirs.
    """
    if not isinstance(table, Mapping):
        return float(table)
    at = sorted((float(f), float(t)) for f, t in table.items())
    exact = [t for f, t in at if f == float(read)]
    if len(at) == 1 or exact:  # a fraction chosen at is its own temper (not exp of its log)
        return exact[0] if exact else at[0][1]
    f, t = np.array(at).T
    return float(np.exp(np.interp(float(read), f, np.log(t))))


def quantiles(a: ArrayLike, q: Sequence[float], axis: int) -> NDArray[np.float64]:
    """``numpy.quantile(a, q, axis=axis)`` (its linear method) from one sort: (q, ...).

    NumPy's quantile partitions the data again for every quantile and slice;
    one sort along ``axis`` serves them all, with NumPy's own interpolation.
    """
    s = np.sort(np.asarray(a, dtype=float), axis=axis)
    n = s.shape[axis]
    out = []
    for qq in q:
        v = float(qq) * (n - 1)
        lo = int(np.floor(v))
        t = v - lo
        below = np.take(s, lo, axis=axis)
        above = np.take(s, min(lo + 1, n - 1), axis=axis)
        diff = above - below
        out.append(above - diff * (1.0 - t) if t >= 0.5 else below + diff * t)
    return np.stack(out)


def normalise_log(logp: ArrayLike, axis: int = -1) -> NDArray[np.float64]:
    """Probabilities proportional to ``exp(logp)`` along ``axis`` (rows sum to 1)."""
    logp = np.asarray(logp, dtype=float)
    return np.exp(logp - logsumexp(logp, axis=axis, keepdims=True))


def sequential_beliefs(
    step_loglik: ArrayLike, log_prior: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Beliefs over tasks after each step of multiplicative Bayesian updates (eq. 6).

    Parameters
    ----------
    step_loglik : array_like, (K, G)
        Log predictive likelihood of the evidence of step ``k`` (a phase) under
        task ``g``, each step's evidence being new (not cumulative).
    log_prior : array_like, (G,), optional
        Log prior over tasks; uniform by default.

    Returns
    -------
    numpy.ndarray, (K, G)
        Row ``k``: the posterior over tasks after steps ``0..k``; rows sum to 1.
    """
    ll = np.asarray(step_loglik, dtype=float)
    prior = np.zeros(ll.shape[-1]) if log_prior is None else np.asarray(log_prior, float)
    return normalise_log(prior + np.cumsum(ll, axis=0), axis=-1)


def draw_beliefs(
    step_draw_loglik: ArrayLike, log_prior: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Beliefs per posterior draw, for credible intervals of the beliefs.

    Parameters
    ----------
    step_draw_loglik : array_like, (S, K, G)
        Per-draw log-likelihood of each step's evidence under each task.

    Returns
    -------
    numpy.ndarray, (S, K, G)
        For draw ``s``, the beliefs after each step had the parameters been those
        of draw ``s``; their spread over ``s`` is the posterior uncertainty of the
        belief.
    """
    ll = np.asarray(step_draw_loglik, dtype=float)
    prior = np.zeros(ll.shape[-1]) if log_prior is None else np.asarray(log_prior, float)
    return normalise_log(prior + np.cumsum(ll, axis=-2), axis=-1)


@dataclass(frozen=True)
class SubjectSplit:
    """Values of trials (trial, ...) split into their subjects' means and the rest."""

    means: NDArray[np.float64]  #: (subject, ...) each subject's mean
    within: NDArray[np.float64]  #: (trial, ...) each trial less its subject's mean
    #: ``1 - 1/n``, ``n`` the mean trials per subject: the part of the spread within a
    #: subject that a new subject's trial adds to the spread of the subjects' means
    shrink: float
    within_df: int  #: degrees of freedom of the spread within a subject (trials - subjects)


def subject_split(values: ArrayLike, groups: Sequence[Any] | None) -> SubjectSplit | None:
    """The values (trial, ...) of trials split by their subjects ``groups`` (trial,).

    None when the subjects cannot be told from the trials: no groups, fewer than
    two subjects, or one trial per subject. A new subject's trial then varies
    like the subjects' means (which hold ``1/n`` of the spread within a subject)
    plus ``shrink`` times the spread within a subject.
    """
    x = np.asarray(values, dtype=float)
    if groups is None:
        return None
    labels = [str(g) for g in groups]
    names = list(dict.fromkeys(labels))
    if len(labels) != x.shape[0] or not 1 < len(names) < x.shape[0]:
        return None
    of = np.array([names.index(g) for g in labels])
    means = np.stack([x[of == j].mean(axis=0) for j in range(len(names))])
    n_trials, n_sub = x.shape[0], len(names)
    return SubjectSplit(means, x - means[of], 1.0 - n_sub / n_trials, n_trials - n_sub)
