"""Multi-modal tasks: demonstrations of one task that take distinct paths.

Some tasks are shown in several distinct ways: reaching from the left or from
the right, or starting from two or three separate regions (LASA's
``Multi_Models`` shapes). One averaged curve would lie between the ways and
explain none of them. A task's trajectory is therefore a mixture of *modes*:

* **Finding the modes.** The task's aligned training trajectories are clustered
  (Ward linkage on the curves resampled to a common grid). ``k`` modes are kept
  when they explain the spread: the within-mode sum of squares is at most
  ``ratio`` of the total (default 0.05, i.e. 95 % of the variance lies between
  the modes), and every mode has at least ``min_trials`` trials. The smallest
  such ``k`` up to ``max_modes`` is chosen; otherwise the task has one mode.
  Smooth trial-to-trial variation of one way of doing the task explains far
  less (on LASA's single-mode shapes the best 2- or 3-split leaves 10-60 %).
  Ways are also far apart: the modes' curves must lie at least
  ``min_separation`` of the motion's size from the task's mean curve (RMS over
  the trials and the grid; the size is the trials' RMS distance from their own
  centroids; default 0.4). Trials that agree closely are otherwise split by
  their small differences alone (a straight stroke by its pace: 0.1 of its size
  apart), and a way of one trial would be read with none of the spread of the
  others.
* **Mode curves.** Each mode has its own trial covariance: the model's trial
  spread about the modes (:func:`within_mode_prior`) as the inverse-Wishart
  prior, updated by the mode's own trials
  (:func:`motionpatterns.recognize.shape.prior_spread`), so that a mode of
  tight trials is read tightly and a mode with one trial still has the prior's
  band. Its mean curve has the normal posterior of a mean (the mode's trials'
  mean, that covariance over the mode's size; :func:`mode_mean_draws`).
* **Mode timing.** Each mode is read at its own trials' mean phase bounds
  (:func:`motionpatterns.recognize.library.mode_bounds`): its ways of moving pass
  their phases at their own times.
* **Evidence.** The shape likelihood of a task is the mixture
  ``sum_m w_m p(y | mode m)`` over the whole trial seen so far (``w_m``: the
  modes' shares of the training trials), so beliefs phase by phase follow the
  mode that explains the trial best.

Feature counts are not split: direction classes describe the task as a whole.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from motionpatterns.recognize.core import logsumexp

#: default largest number of modes of a task
DEFAULT_MAX_MODES = 3
#: default largest within-mode share of the sum of squares
DEFAULT_RATIO = 0.05
#: default smallest number of trials of a mode
DEFAULT_MIN_TRIALS = 1
#: default smallest RMS distance of the modes' curves from the mean, over the motion's size
DEFAULT_MIN_SEPARATION = 0.4


def split_modes(
    curves: ArrayLike,
    *,
    max_modes: int = DEFAULT_MAX_MODES,
    ratio: float = DEFAULT_RATIO,
    min_trials: int = DEFAULT_MIN_TRIALS,
    min_separation: float = DEFAULT_MIN_SEPARATION,
) -> NDArray[np.int64]:
    """Mode label of each trial (0-based; all 0 for a single-mode task).

    Parameters
    ----------
    curves : array_like, (trial, ntime, axis)
        The task's trajectories on a common (normalised) time grid; NaN samples
        are ignored.
    max_modes, ratio, min_trials, min_separation
        See the module docstring.
    """
    from scipy.cluster.hierarchy import fcluster, linkage

    x = np.asarray(curves, dtype=float)
    n = x.shape[0]
    labels = np.zeros(n, dtype=np.int64)
    if max_modes < 2 or n < 2 * min_trials:
        return labels
    x = x[:, np.all(np.isfinite(x), axis=(0, 2))]
    flat = x.reshape(n, -1)
    total = ((flat - flat.mean(0)) ** 2).sum()
    if flat.shape[1] == 0 or total <= 0:
        return labels
    # the motion's size: the trials' RMS distance from their own centroids
    size2 = float(np.mean(np.sum((x - x.mean(axis=1, keepdims=True)) ** 2, axis=-1)))
    n_values = n * x.shape[1]  # (trial, grid) points
    tree = linkage(flat, method="ward")
    for k in range(2, max_modes + 1):
        lab = fcluster(tree, k, criterion="maxclust") - 1
        sizes = np.bincount(lab, minlength=k)
        if sizes.size != k or sizes.min() < min_trials:
            continue
        within = sum(((flat[lab == c] - flat[lab == c].mean(0)) ** 2).sum() for c in range(k))
        far = (total - within) / n_values >= min_separation**2 * size2
        if within <= ratio * total and far:
            # number the modes by their first trial, so that labels are stable
            order = {c: i for i, c in enumerate(dict.fromkeys(lab.tolist()))}
            return np.array([order[c] for c in lab.tolist()], dtype=np.int64)
    return labels


def mode_deviations(
    trial_coefs: ArrayLike, modes: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Each mode's mean curve, each trial's deviation from its mode's mean, the weights.

    Returns
    -------
    (ndarray (mode, axis, basis), ndarray (trial, axis, basis), ndarray (mode,))
        The modes' mean coefficients, the trials about them, and the modes' weights
        (shares of the trials).
    """
    b = np.asarray(trial_coefs, dtype=float)
    lab = np.asarray(modes, dtype=int)
    n_modes = int(lab.max()) + 1
    means = np.stack([b[lab == m].mean(0) for m in range(n_modes)])
    weights = np.bincount(lab, minlength=n_modes) / lab.size
    return means, b - means[lab], weights


def mode_mean_draws(
    mean: ArrayLike, rows: ArrayLike, n: int, draws: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Draws (draw, axis, basis) of a mode's mean curve: normal about the mean of its
    ``n`` trials (``mean``, (axis, basis)) with the trial covariance ``rows' rows``
    (rows (row, axis, basis), :func:`motionpatterns.recognize.shape.prior_spread`) over
    ``n``."""
    m = np.asarray(mean, dtype=float)
    f = np.asarray(rows, dtype=float)
    z = rng.standard_normal((int(draws), f.shape[0]))
    return m + np.einsum("sq,qad->sad", z, f) / np.sqrt(max(int(n), 1))


def within_mode_prior(
    prior_var: ArrayLike, trial_coefs: ArrayLike, dev: ArrayLike, n_modes: int
) -> NDArray[np.float64]:
    """The model's trial spread (axis,) about a task's modes rather than its one curve.

    The hierarchical model fits one curve per task, so its trial spread
    ``s_trial^2`` (``prior_var``) of a task with several modes holds the
    distances between the modes. The spread about each mode's curve, the prior
    of a mode's trial covariance (:func:`motionpatterns.recognize.shape.prior_spread`),
    is ``s_trial^2`` scaled per axis by the trials' mean square about their modes
    (``dev``, ``R - M`` degrees of freedom) over their mean square about the
    task's mean (``R - 1``), at most 1.
    """
    v = np.asarray(prior_var, dtype=float)
    b = np.asarray(trial_coefs, dtype=float)
    d = np.asarray(dev, dtype=float)
    n = b.shape[0]
    within = np.sum(d * d, axis=(0, 2)) / max(n - int(n_modes), 1)
    total = np.sum((b - b.mean(axis=0)) ** 2, axis=(0, 2)) / max(n - 1, 1)
    ratio = np.where(total > 0, within / np.where(total > 0, total, 1.0), 1.0)
    return v * np.minimum(ratio, 1.0)


def mixture_steps(step_by_mode: ArrayLike, weights: ArrayLike) -> NDArray[np.float64]:
    """Per-step log-likelihood of a mixture over modes of whole trials.

    Parameters
    ----------
    step_by_mode : array_like, (mode, draw, step)
        Each mode's per-step log-likelihoods.
    weights : array_like, (mode,)
        Mixture weights (sum to 1).

    Returns
    -------
    ndarray, (draw, step)
        Increments of ``log sum_m w_m exp(cumulative log-likelihood of mode m)``,
        so that their cumulative sum is the mixture's log-likelihood of the trial
        so far.
    """
    ll = np.asarray(step_by_mode, dtype=float)
    logw = np.log(np.asarray(weights, dtype=float))
    cum = logsumexp(logw[:, None, None] + np.cumsum(ll, axis=-1), axis=0)
    return np.diff(cum, axis=-1, prepend=0.0)
