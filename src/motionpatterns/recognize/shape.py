"""The trajectory-shape likelihood: a new trial's path under a task's latent regression.

The trajectory part of the model says that a trial of task ``g`` follows, on
each axis, the task curve ``f_g(u) = phi(u) . beta_g`` over normalised time
``u`` plus a trial-level deviation ``phi(u) . (beta_r - beta_g)`` and noise. For
a new trial the posterior predictive of its position at ``u`` is therefore

    y(u) ~ Student-t_nu( f_g^(s)(u),  sqrt(phi(u)' S_g phi(u) + sigma_g^2) )

for each posterior draw ``s`` of the task curve, where ``S_g`` is the covariance
of the training trials' coefficients around their mean, ``sigma_g`` the noise
scale, and the Student-t with ``nu = R - 1`` degrees of freedom (``R``
training trials) carries the uncertainty of a variance estimated from few
trials. Near a point that every demonstration passes (a common goal) the band
is narrow, where demonstrations spread it is wide.

**Where on the curve.** The new trial is read at ``k`` points per phase, evenly
spaced in the task's normalised time within that phase. With a complete trial,
phase ``i`` of the task (``[b_i, b_{i+1}]``) is mapped linearly onto the trial's
own phase ``i`` (from its segmentation), so the comparison is phase by phase.
With a trial still in progress (``partial``), whose end is unknown, the points
are placed by the task's own timing: ``t = t_0 + u * D_g`` with ``D_g`` the
task's mean duration, and points after the last sample are not yet observed.

**Tempering.** Successive points of one trajectory are strongly dependent, so
their log-likelihoods cannot simply be added: ``k`` points per phase would
count as ``k`` independent observations and swamp the feature evidence. Each
phase's shape evidence is the *mean* log-likelihood of its observed points (the
sum divided by their number), i.e. one observation's worth per phase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import gammaln

from motionpatterns.model import basis as _basis

#: points per phase at which a trial is compared with a task curve
DEFAULT_POINTS_PER_PHASE = 16


def phase_points(bounds: ArrayLike, k: int = DEFAULT_POINTS_PER_PHASE) -> NDArray[np.float64]:
    """Normalised times (phase, k): ``k`` evenly spaced mid-points in each phase."""
    b = np.asarray(bounds, dtype=float)
    frac = (np.arange(k) + 0.5) / k
    return b[:-1, None] + np.diff(b)[:, None] * frac[None, :]


def _interp_positions(times: NDArray, positions: NDArray, at: NDArray) -> NDArray[np.float64]:
    flat = at.ravel()
    out = np.stack(
        [np.interp(flat, times, positions[:, a]) for a in range(positions.shape[1])], axis=-1
    )
    return out.reshape((*at.shape, positions.shape[1]))


def query_points(
    times: ArrayLike,
    positions: ArrayLike,
    bounds: ArrayLike,
    *,
    phase_start: ArrayLike | None = None,
    phase_end: ArrayLike | None = None,
    duration: float | None = None,
    k: int = DEFAULT_POINTS_PER_PHASE,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Positions of a trial at the task's comparison points.

    Parameters
    ----------
    times : array_like, (n,)
        Sample times of the trial, seconds.
    positions : array_like, (n, axis)
        Hand positions.
    bounds : array_like, (phase + 1,)
        The task's phase bounds in normalised time.
    phase_start, phase_end : array_like, (phase,), optional
        The trial's own phases (complete trial): phase ``i`` of the task maps
        linearly onto ``[phase_start[i], phase_end[i]]``.
    duration : float, optional
        Without phases: the task's mean duration; point ``u`` lies at
        ``times[0] + u * duration`` (a trial in progress).
    k : int
        Points per phase.

    Returns
    -------
    (ndarray (phase, k, axis), ndarray of bool (phase, k))
        Positions and the mask of points the trial has reached.
    """
    t = np.asarray(times, dtype=float)
    y = np.asarray(positions, dtype=float)
    b = np.asarray(bounds, dtype=float)
    u = phase_points(b, k)
    if phase_start is not None and phase_end is not None:
        s = np.asarray(phase_start, dtype=float)[:, None]
        e = np.asarray(phase_end, dtype=float)[:, None]
        frac = (u - b[:-1, None]) / np.diff(b)[:, None]
        at = s + frac * (e - s)
        mask = np.ones(u.shape, dtype=bool)
    elif duration is not None:
        at = t[0] + u * float(duration)
        mask = at <= t[-1] + 1e-12
    else:
        raise ValueError("give phase_start and phase_end, or duration")
    return _interp_positions(t, y, at), mask


def student_t_logpdf(x: ArrayLike, loc: ArrayLike, scale: ArrayLike, nu: float) -> NDArray:
    """Log-density of a Student-t with ``nu`` degrees of freedom (broadcasting)."""
    z = (np.asarray(x, dtype=float) - loc) / scale
    c = gammaln((nu + 1) / 2) - gammaln(nu / 2) - 0.5 * np.log(nu * np.pi)
    return c - np.log(scale) - (nu + 1) / 2 * np.log1p(z * z / nu)


def trial_coefficients(
    t: ArrayLike, y: ArrayLike, trial: ArrayLike, edges: ArrayLike, continuity: str
) -> NDArray[np.float64]:
    """Least-squares coefficients (trial, axis, basis) of each trial's curve."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    trial = np.asarray(trial)
    out = []
    for r in np.unique(trial):
        sel = trial == r
        x = _basis.design(t[sel], edges, continuity)
        beta, *_ = np.linalg.lstsq(x, y[sel], rcond=None)
        out.append(beta.T)
    return np.stack(out)


def predictive_scale(
    coefs: ArrayLike, noise_sd: ArrayLike, design: ArrayLike
) -> NDArray[np.float64]:
    """Scale of a new trial's position at the rows of ``design`` (point, basis).

    ``coefs`` (trial, axis, basis) are the training trials' coefficients,
    ``noise_sd`` (axis,) the observation noise; returns (point, axis).
    """
    b = np.asarray(coefs, dtype=float)
    x = np.asarray(design, dtype=float)
    dev = b - b.mean(axis=0)
    n = b.shape[0]
    # (phi . dev_r)^2 averaged with the unbiased denominator
    proj = np.einsum("pb,rab->rpa", x, dev)
    var = (proj**2).sum(axis=0) / max(n - 1, 1)
    return np.sqrt(var + np.asarray(noise_sd, dtype=float) ** 2)


@dataclass
class ShapeTerms:
    """A task's predictive at its comparison points, ready for many queries."""

    bounds: NDArray[np.float64]  #: (phase + 1,) the task's phase bounds
    loc: NDArray[np.float64]  #: (draw, phase, k, axis) task-curve draws
    scale: NDArray[np.float64]  #: (phase, k, axis)
    nu: float

    @property
    def k(self) -> int:
        return int(self.loc.shape[2])


def shape_terms(
    bounds: ArrayLike,
    edges: ArrayLike,
    continuity: str,
    task_coef: ArrayLike,
    trial_coefs: ArrayLike,
    noise_sd: ArrayLike,
    k: int = DEFAULT_POINTS_PER_PHASE,
) -> ShapeTerms:
    """Predictive of one task at its comparison points.

    Parameters
    ----------
    bounds : array_like, (phase + 1,)
        The task's own phase bounds (normalised time).
    edges : array_like
        Segment edges of the model's basis for this task.
    continuity : str
        Continuity of the basis.
    task_coef : array_like, (draw, axis, basis)
        Posterior draws of the task curve's coefficients.
    trial_coefs : array_like, (trial, axis, basis)
        Coefficients of the training trials' curves.
    noise_sd : array_like, (axis,)
        Observation noise.
    k : int
        Points per phase.
    """
    b = np.asarray(bounds, dtype=float)
    u = phase_points(b, k)
    x = _basis.design(u.ravel(), edges, continuity)  # (P*k, B)
    coef = np.asarray(task_coef, dtype=float)
    loc = np.einsum("pb,sab->spa", x, coef).reshape(coef.shape[0], *u.shape, coef.shape[1])
    scale = predictive_scale(trial_coefs, noise_sd, x).reshape(*u.shape, coef.shape[1])
    n_trials = np.asarray(trial_coefs).shape[0]
    return ShapeTerms(b, loc, scale, float(max(n_trials - 1, 1)))


def shape_loglik(
    terms: ShapeTerms, points: ArrayLike, mask: ArrayLike, weight: float = 1.0
) -> NDArray[np.float64]:
    """Tempered per-draw log-likelihood of each phase, (draw, phase).

    The mean over the phase's observed points of the summed-over-axes
    Student-t log-density, times ``weight``; 0 for a phase with no observed point.
    """
    y = np.asarray(points, dtype=float)
    m = np.asarray(mask, dtype=bool)
    lp = student_t_logpdf(y[None], terms.loc, terms.scale[None], terms.nu).sum(-1)  # (S, P, k)
    n = m.sum(-1)  # (P,)
    total = np.where(m[None], lp, 0.0).sum(-1)
    return weight * np.where(n > 0, total / np.maximum(n, 1), 0.0)
