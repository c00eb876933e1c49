"""The trajectory-shape likelihood: a new trial's path under a task's latent regression.

The trajectory part of the model says that a trial of task ``g`` follows, on
each axis, the task curve ``f_g(u) = phi(u) . beta_g`` over normalised time
``u`` plus a trial-level deviation ``phi(u) . (beta_r - beta_g)`` and noise. A
new trial's coefficients are unknown, so they are integrated out: its points
``y`` (read at ``u_1..u_n``, every axis) are jointly

    y ~ Student-t_nu( X beta_g^(s),  X S_g X' + diag(sigma_g^2) )

for each posterior draw ``s`` of the task curve (:func:`joint_loglik`), where
``X`` is the basis at the points and ``S_g`` the covariance of a trial's
coefficients about the curve: the correlation along the curve, and between the
axes, is in the covariance. ``S_g`` is the model's trial spread ``s_trial^2``
on every coefficient taken as an inverse-Wishart prior and updated by the
training trials' scatter (:func:`prior_spread`): full rank however few the
trials, narrow where every demonstration agrees (a common goal), wide where
they spread. The Student-t carries the uncertainty of a covariance estimated
from few trials. The density is evaluated phase by phase (the points of phases
``0..k`` less those of ``0..k-1``), from sufficient statistics, so a phase
costs a few products of the size of the basis (:class:`JointReader`).

**A new performer.** Trials of one subject are not independent draws of the
task: a subject has a style (speed, curvature, where they start) shared by all
their trials. When the training trials name their subjects (``groups``, the
same held-out groups as the calibration's,
:func:`motionpatterns.recognize.unknown.held_out_groups`), a new trial is
predicted as a new subject's (:func:`trial_spread`): its covariance is the
spread of the subjects' mean curves plus the spread of trials within a subject,
``S_g = B + (1 - 1/n) W`` (``n`` trials per subject on average; the sample
covariance ``B`` of the subject means already holds ``W / n``), known from
``J - 1`` degrees of freedom for ``J`` subjects (``R - 1`` for ``R`` trials
otherwise; the predictive has 3 more, the prior's): a spread
learned from three people is known as well as three trials would tell it, not
twenty-one. This needs at least :data:`MIN_SUBJECTS` subjects
(:func:`subject_groups`): the unknown-task calibration holds one subject out at
a time and predicts it from the others the same way, which two subjects cannot
do.

**A noisier sensor.** ``sigma_g`` is the noise of the training trials' sensors
(and what the curve does not follow). A new trial recorded with more noise is
read with its own noise sd ``tau`` per axis (robust, from its sample-to-sample
second differences: :func:`motionpatterns.features.core.noise_sd`), and where
``tau > sigma_g`` the predictive variance grows by ``tau^2 - sigma_g^2``: the
positions are then believed to the precision they were measured with.

**Where on the curve.** With a complete trial, each phase ``i`` of the task
(``[b_i, b_{i+1}]`` in normalised time) is mapped linearly onto the trial's own
phase ``i`` (from its segmentation), and the trial is read at ``k`` points per
phase, evenly spaced in the task's time. A trial still in progress (``partial``)
has no end yet, so it cannot be segmented: it is read at instants evenly spaced
in its own clock time, the same instants for every task (spacing: the mean task
duration over ``k`` points per phase), and each task places them on its curve by
its own mean duration, ``u = (t - t_0) / (c D_g)`` (clipped at 1: a task that
is over predicts the hand at rest at its end point). The trial's speed ``c`` is
unknown: its evidence is averaged over equally likely scales spread like the
training trials' durations (:func:`time_scales`). Its positions are in a frame of
each task's own (fitted onto the task's path), so the classifier adds that
frame's Jacobian to each point's density
(:func:`motionpatterns.recognize.classify._log_scale`), and the predictive
loses what the fit takes up (:func:`fitted_directions`).

**A turn.** A trial of a ``translation`` or ``translation+scale`` task may be
made turned (in the plane, about the motion's centroid) by an angle that the task
does not decide; with a turn prior (``frame.turn_sd``, degrees) the turn is
integrated out of the evidence by Laplace's method (:func:`turn_laplace` on a
surrogate read point by point, then :func:`turn_refine` on the joint evidence):
the trial is read turned by its most probable turn under each task mode, and
the prior's density there and the Occam factor of fitting it are added.

**Tempering.** The joint predictive holds the correlation of the curve, but it
reads the trial at ``k`` points per phase with noise independent from point to
point, and what the curve does not follow is not independent noise: it states
more evidence than the points hold. The joint evidence is therefore multiplied
by a temper chosen on held-out training trials when the library is learned
(:mod:`motionpatterns.recognize.weights`). Every task is scored on the same
number of points, so that tasks with fewer phases or longer durations are not
favoured by explaining less: a task with ``P_g`` phases weights its evidence
by ``P / P_g`` (:func:`complete_trial_weight`), ``P`` the largest number of
phases of the library.

**A trial in progress** is read by its clock, not by its phases: its readings
fall at the task's times only as well as one speed of the few it is compared at
places them, and a small error of timing is a large deviation along the path
that the trials' covariance (of trials aligned phase by phase) does not hold.
Its points are therefore read one by one, each with its own Student-t
marginal of the same predictive (:func:`stack_loglik`), the points of a phase
weighted ``1 / k`` so that a phase is worth about one observation.

**Unknown tasks.** The unknown-task score of a trial, complete or in progress,
is the mean over its points of each point's marginal predictive density
(:func:`point_loglik`; :mod:`motionpatterns.recognize.unknown`): it asks
whether every part of the path lies where the task's trials go. The joint
density is heavy-tailed as a whole (a Student-t's log density falls with the
log of the squared distance), so a new shape far from every learned one scored
little below the held-out trials.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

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


def full_positions(
    times: ArrayLike,
    positions: ArrayLike,
    bounds: ArrayLike,
    phase_start: ArrayLike,
    phase_end: ArrayLike,
    k: int = DEFAULT_POINTS_PER_PHASE,
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.float64]]:
    """A complete trial read at the task's comparison points.

    Phase ``i`` of the task maps linearly onto ``[phase_start[i], phase_end[i]]``
    of the trial.

    Returns
    -------
    (u (point,), phase index (point,), positions (point, axis))
    """
    t = np.asarray(times, dtype=float)
    y = np.asarray(positions, dtype=float)
    u, phase, frac = reading_points(bounds, k)
    at = reading_times(phase_start, phase_end, phase, frac)
    return u, phase, _interp_positions(t, y, at)


def complete_point_weight(n_steps: int, n_phases: int, k: int = DEFAULT_POINTS_PER_PHASE) -> float:
    """Weight of each point of a complete trial read by a task of ``n_phases`` phases.

    ``P / (P_g k)``, ``P`` (``n_steps``) the largest number of phases of the
    library: every task is scored on the same total weight (see the module).
    """
    return n_steps / (n_phases * k)


#: the temper of a complete trial's joint shape evidence in a library it could not be chosen
#: for (:mod:`motionpatterns.recognize.weights`: one task, or too few trials): a phase's points
#: count as one observation, as a trial in progress's do
DEFAULT_SHAPE_TEMPER = 1.0 / DEFAULT_POINTS_PER_PHASE


def complete_trial_weight(n_steps: int, n_phases: int) -> float:
    """Weight of a complete trial's joint shape evidence under a task of ``n_phases`` phases.

    ``P / P_g``, ``P`` (``n_steps``) the largest number of phases of the library:
    a task reads a trial at :data:`DEFAULT_POINTS_PER_PHASE` points per phase of its
    own, and every task is scored on as many points (see the module).
    """
    return n_steps / n_phases


def reading_points(
    bounds: ArrayLike, k: int = DEFAULT_POINTS_PER_PHASE
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.float64]]:
    """Where a task reads a complete trial: (u (point,), phase (point,), fraction (point,)).

    ``k`` points per task phase (:func:`phase_points`), each at a fraction of
    its phase; the fractions are the same whatever the task's bounds.
    """
    b = np.asarray(bounds, dtype=float)
    u = phase_points(b, k)
    frac = (u - b[:-1, None]) / np.diff(b)[:, None]
    return u.ravel(), np.repeat(np.arange(u.shape[0]), k), frac.ravel()


def reading_times(
    phase_start: ArrayLike, phase_end: ArrayLike, phase: ArrayLike, frac: ArrayLike
) -> NDArray[np.float64]:
    """The trial's times of points at fractions ``frac`` of its phases ``phase`` (seconds)."""
    idx = np.asarray(phase, dtype=np.intp)
    s0 = np.asarray(phase_start, dtype=float)[idx]
    e0 = np.asarray(phase_end, dtype=float)[idx]
    return s0 + np.asarray(frac, dtype=float) * (e0 - s0)


def partial_positions(
    times: ArrayLike, positions: ArrayLike, spacing: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A trial in progress read every ``spacing`` seconds from its first sample.

    Returns
    -------
    (elapsed seconds (point,), positions (point, axis))
    """
    t = np.asarray(times, dtype=float)
    y = np.asarray(positions, dtype=float)
    steps = np.arange(int(np.floor((t[-1] - t[0]) / spacing + 0.5)))
    elapsed = np.asarray(spacing * (steps + 0.5), dtype=float)
    return elapsed, _interp_positions(t, y, t[0] + elapsed)


#: the smallest noise sd a task's positions are read with, as a share of the size of its
#: motion (RMS distance of its training positions from their centroid): an axis on which
#: the training trials agree exactly (a synthetic or a clamped one) would otherwise be
#: read with a noise of rounding error, its predictive singular and its evidence boundless
NOISE_FLOOR = 1e-4

#: predictives kept per task and mode (the times of complete trials, and recent ones)
PREDICTIVE_CACHE_SIZE = 8

#: number of time scales a trial in progress is compared at
N_TIME_SCALES = 5


def time_scales(log_sd: float, n: int = N_TIME_SCALES) -> NDArray[np.float64]:
    """Equally likely speeds of a trial in progress relative to the task's mean.

    The ``n`` quantile mid-points of a log-normal with the spread ``log_sd`` of
    the training trials' log durations: a trial in progress is compared with the
    task at each scale and its evidence averaged over them.
    """
    from scipy.special import ndtri

    z = ndtri((np.arange(n) + 0.5) / n)
    return np.exp(max(float(log_sd), 0.0) * z)


#: most of a task's training trials whose own phase times a trial in progress is read at
N_TIME_WARPS = 8


def warp_rows(phase_times: ArrayLike, n: int = N_TIME_WARPS) -> NDArray[np.float64]:
    """The training trials' phase times a trial in progress is read at: all of them, or
    ``n`` at evenly spread quantiles of their durations.

    Parameters
    ----------
    phase_times : array_like
        (trial, phase + 1) seconds from each trial's first sample to the start of
        each of its phases, and to its last sample.
    n : int
        Most rows kept.

    Returns
    -------
    numpy.ndarray
        (row, phase + 1), each row non-decreasing.
    """
    w = np.maximum.accumulate(np.asarray(phase_times, dtype=float), axis=-1)
    if w.shape[0] <= n:
        return w
    order = np.argsort(w[:, -1], kind="stable")
    pick = np.floor((np.arange(n) + 0.5) * w.shape[0] / n).astype(np.intp)
    return w[order[pick]]


def warped_times(
    elapsed: ArrayLike, phase_times: ArrayLike, bounds: ArrayLike
) -> NDArray[np.float64]:
    """A task's normalised times of instants of a trial in progress, at each training
    trial's own timing.

    A task registered phase by phase (``align.reference "phases"``) holds its
    curve at its trials' mean phase bounds, wherever in time each trial passed
    them. The timing of a new trial is not known while it is in progress; each
    of the training trials' timings (:func:`warp_rows`) is one equally likely
    guess, under which the trial's phase ``k`` spans the seconds that trial's
    did, mapped linearly onto the bounds as the training trials were registered
    (and the end, 1, after its last sample).

    Parameters
    ----------
    elapsed : array_like
        (point,) seconds since the trial in progress began.
    phase_times : array_like
        (row, phase + 1) the timings (:func:`warp_rows`).
    bounds : array_like
        (phase + 1,) the task's phase bounds, from 0 to 1.

    Returns
    -------
    numpy.ndarray
        (row, point) normalised times.
    """
    e = np.asarray(elapsed, dtype=float)
    b = np.asarray(bounds, dtype=float)
    return np.stack([np.interp(e, w, b) for w in np.atleast_2d(phase_times)])


def student_t_logpdf(x: ArrayLike, loc: ArrayLike, scale: ArrayLike, nu: float) -> NDArray:
    """Log-density of a Student-t with ``nu`` degrees of freedom (broadcasting)."""
    z = np.divide(np.subtract(np.asarray(x, dtype=float), loc), scale)
    c = gammaln((nu + 1) / 2) - gammaln(nu / 2) - 0.5 * np.log(nu * np.pi)
    return c - np.log(scale) - (nu + 1) / 2 * np.log1p(z * z / nu)


#: fewest subjects of a task for its new trials to be predicted as a new subject's (the
#: calibration holds one out and still needs two to see how subjects differ)
MIN_SUBJECTS = 3


def subject_groups(groups: Sequence[Any] | None) -> list[str] | None:
    """``groups`` (the trials' subjects) when they name :data:`MIN_SUBJECTS` or more, else None."""
    if groups is None or len({str(g) for g in groups}) < MIN_SUBJECTS:
        return None
    return [str(g) for g in groups]


def trial_spread(
    dev: ArrayLike, groups: Sequence[Any] | None = None
) -> tuple[NDArray[np.float64], float]:
    """The trial covariance of a task as rows, and the predictive's degrees of freedom.

    ``dev`` (trial, axis, basis) are the training trials' coefficients about
    their mean (or their mode's). Returns ``(spread, nu)``: ``spread`` (row, axis,
    basis) such that ``sum_rows spread[r] spread[r]'`` is the covariance a new
    trial's coefficients have about the task's curve (per axis), and ``nu``.

    Without ``groups`` (or with fewer than two of them): the trials' sample
    covariance, ``nu = R - 1``. With ``groups`` (trial,), the trials' subjects:
    a new subject's trial (see the module), ``B + (1 - 1/n) W`` with
    ``nu = J - 1`` for ``J`` subjects.
    """
    from motionpatterns.recognize.core import subject_split

    d = np.asarray(dev, dtype=float)
    split = subject_split(d, groups)
    if split is None:  # one trial: no spread seen (the prior's alone, prior_spread)
        n = d.shape[0] - 1
        return d / np.sqrt(max(n, 1)), float(n)
    n_sub = split.means.shape[0]
    spread = np.concatenate(
        [
            (split.means - split.means.mean(axis=0)) / np.sqrt(n_sub - 1),
            split.within * np.sqrt(split.shrink / split.within_df),
        ]
    )
    return spread, float(n_sub - 1)


def prior_spread(
    spread: ArrayLike, nu: float, prior_var: ArrayLike
) -> tuple[NDArray[np.float64], float]:
    """The trial covariance of :func:`trial_spread` under the model's prior, as rows, and its
    degrees of freedom.

    The hierarchical model's trial level says that a trial's coefficients
    spread about the task curve by ``s_trial`` on every basis function of an
    axis (``prior_var`` (axis,): the posterior mean of ``s_trial^2``). The
    training trials' spread (``spread``, ``nu``: their covariance has ``nu``
    degrees of freedom) shows how they actually differ: more near the start
    than at a common goal, jointly between the axes. Taking the model's
    isotropic covariance as an inverse-Wishart prior with the fewest degrees of
    freedom that give it a mean (``p + 2`` for ``p`` = axes x basis
    coefficients) and updating it with the trials' scatter ``nu S`` gives the
    predictive of a new trial's coefficients: a multivariate Student-t with
    ``nu + 3`` degrees of freedom and scale ``(diag(prior_var) + nu S) / (nu + 3)``.
    It is full rank however few the trials, and a task whose trials agree
    along some direction of the basis is believed to do so.

    Returns
    -------
    (rows (row, axis, basis) with ``sum_r rows[r] rows[r]'`` the scale, dof)
    """
    d = np.asarray(spread, dtype=float)
    n_axis, n_basis = d.shape[1:]
    p = n_axis * n_basis
    flat = d.reshape(d.shape[0], p)
    prior = np.repeat(np.maximum(np.asarray(prior_var, dtype=float), 0.0), n_basis)
    tiny = 1e-12 * max(float(prior.max(initial=0.0)), float(np.sum(flat * flat)) / p, 1e-300)
    scale = (np.diag(prior + tiny) + nu * (flat.T @ flat)) / (nu + 3.0)
    rows = np.linalg.cholesky(scale).T  # rows' rows = scale
    return rows.reshape(p, n_axis, n_basis), float(nu + 3.0)


def joint_loglik(
    x: ArrayLike,
    phase: ArrayLike,
    n_phases: int,
    y: ArrayLike,
    coef: ArrayLike,
    rows: ArrayLike,
    noise_var: ArrayLike,
    nu: float,
    directions: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Per-draw joint log predictive density of a trial's points phase by phase: (draw, phase).

    A new trial's curve is the task curve (draw ``s``: ``coef[s]``) plus a
    deviation whose coefficients have the scale ``rows' rows``
    (:func:`prior_spread`), seen with noise of variance ``noise_var`` (axis,),
    so its points ``y`` (point, axis) at the basis rows ``x`` (point, basis)
    are jointly Student-t with ``nu`` degrees of freedom and covariance scale

        Sigma = X (rows' rows) X' + diag(noise_var),

    the correlation along the curve and between the axes in ``Sigma``: the
    hierarchical regression's marginal predictive, the trial's coefficients
    integrated out. Column ``k`` is the log density of the points of phases
    ``0..k`` less that of phases ``0..k-1`` (the evidence phase ``k`` adds; 0
    for a phase without points), computed from the points' sufficient
    statistics (Woodbury: one Cholesky factor of size ``row`` per phase).

    ``directions`` (direction, point, axis): the trial was fitted onto the
    task along these directions (:func:`fitted_directions`); its density is
    then that of its components outside them (each prefix's directions made
    orthonormal), whatever a fit along them moved.
    """
    xx = np.asarray(x, dtype=float)
    yy = np.asarray(y, dtype=float)
    ph = np.asarray(phase, dtype=np.intp)
    b = np.asarray(coef, dtype=float)  # (S, A, d)
    f = np.asarray(rows, dtype=float)  # (q, A, d)
    inv_s = 1.0 / np.asarray(noise_var, dtype=float)  # (A,)
    n_draw, n_axis = b.shape[0], yy.shape[1]
    e_all = None if directions is None else np.asarray(directions, dtype=float)
    cum = np.zeros((n_draw, int(n_phases) + 1))
    last = 0.0
    log_s = float(np.log(np.asarray(noise_var, dtype=float)).sum())
    eye = np.eye(f.shape[0])
    for k in range(int(n_phases)):
        m = ph <= k
        nk = int(m.sum())
        if nk == 0 or not np.any(ph == k):
            cum[:, k + 1] = last
            continue
        xk, yk = xx[m], yy[m]
        g = xk.T @ xk  # (d, d)
        xty = xk.T @ yk  # (d, A)
        yty = np.einsum("pa,pa->a", yk, yk)
        fg = np.einsum("qad,de->qae", f, g)
        mat = eye + np.einsum("qae,rae,a->qr", fg, f, inv_s)
        chol = np.linalg.cholesky(mat)
        bg = np.einsum("sad,de->sae", b, g)
        xr = xty.T[None] - bg  # (S, A, d): X'r per axis
        rtr = yty[None] - 2.0 * np.einsum("sad,da->sa", b, xty) + np.einsum("sad,sad->sa", bg, b)
        quad = rtr @ inv_s
        z = np.linalg.solve(chol, np.einsum("qad,sad,a->qs", f, xr, inv_s))  # (q, S)
        quad = quad - np.einsum("qs,qs->s", z, z)
        logdet = nk * log_s + 2.0 * float(np.log(np.diag(chol)).sum())
        n_eff = nk * n_axis
        if e_all is not None and e_all.shape[0]:
            ek = e_all[:, m, :].reshape(e_all.shape[0], -1).T  # (nk A, e)
            qe, re = np.linalg.qr(ek)
            keep = np.abs(np.diag(re)) > 1e-9 * max(1.0, float(np.abs(re).max(initial=0.0)))
            if keep.any():
                e = qe[:, keep].reshape(nk, n_axis, -1)  # (nk, A, e)
                ede = np.einsum("pai,paj,a->ij", e, e, inv_s)
                xte = np.einsum("pd,pae->dae", xk, e)  # (d, A, e)
                ute = np.linalg.solve(chol, np.einsum("qad,dae,a->qe", f, xte, inv_s))  # (q, e)
                esie = ede - ute.T @ ute
                rde = np.einsum("pa,pae,a->e", yk, e, inv_s)[None] - np.einsum(
                    "sad,dae,a->se", b, xte, inv_s
                )
                t = rde - z.T @ ute  # (S, e)
                ce = np.linalg.cholesky(esie)
                w = np.linalg.solve(ce, t.T)
                quad = quad - np.einsum("es,es->s", w, w)
                logdet += 2.0 * float(np.log(np.diag(ce)).sum())
                n_eff -= int(keep.sum())
        quad = np.maximum(quad, 0.0)
        c = gammaln((nu + n_eff) / 2) - gammaln(nu / 2) - 0.5 * n_eff * np.log(nu * np.pi)
        last = c - 0.5 * logdet - 0.5 * (nu + n_eff) * np.log1p(quad / nu)
        cum[:, k + 1] = last
    return np.diff(cum, axis=1)


@dataclass
class JointReader:
    """:func:`joint_loglik` at fixed times of a task, prepared for any trial read there.

    A complete trial is read at the same times of a task every time, so all
    that does not depend on its positions is made once: for the points of
    phases ``0..k`` (``p`` = axes x basis coefficients, ``X~`` the basis of
    every axis, ``D`` the noise variances, ``F`` the spread rows),

        V_k = F' (I + F X~'D^-1 X~ F')^-1 F,   T_k = I - (X~'D^-1 X~) V_k,
        q_ks = b_s' X~' Sigma_k^-1 X~ b_s,

    so that a trial's ``t_k = X~'D^-1 y`` gives ``y' Sigma^-1 y = y'D^-1 y - t' V t``
    and ``X~' Sigma^-1 y = T t``: a draw then costs one product of length ``p``.
    """

    x: NDArray[np.float64]  #: (point, basis)
    phase: NDArray[np.intp]  #: (point,)
    inv_noise: NDArray[np.float64]  #: (axis,) 1 / noise variance
    v: NDArray[np.float64]  #: (prefix, p, p)
    t: NDArray[np.float64]  #: (prefix, p, p)
    q: NDArray[np.float64]  #: (prefix, draw)
    logdet: NDArray[np.float64]  #: (prefix,)
    n_eff: NDArray[np.float64]  #: (prefix,) dimension of each prefix (points x axes)
    coef: NDArray[np.float64]  #: (draw, p)
    nu: float
    #: the reader as a :class:`JointStack` of one (made when first read)
    _stack: JointStack | None = field(default=None, repr=False, compare=False)

    @classmethod
    def make(
        cls,
        x: ArrayLike,
        phase: ArrayLike,
        n_phases: int,
        coef: ArrayLike,
        rows: ArrayLike,
        noise_var: ArrayLike,
        nu: float,
    ) -> JointReader:
        xx = np.asarray(x, dtype=float)
        ph = np.asarray(phase, dtype=np.intp)
        b = np.asarray(coef, dtype=float)
        n_axis, n_basis = b.shape[1:]
        p = n_axis * n_basis
        f = np.asarray(rows, dtype=float).reshape(-1, p)
        nv = np.asarray(noise_var, dtype=float)
        inv_s = 1.0 / nv
        bf = b.reshape(b.shape[0], p)
        k_all = int(n_phases)
        v = np.zeros((k_all, p, p))
        t = np.zeros((k_all, p, p))
        q = np.zeros((k_all, b.shape[0]))
        logdet = np.zeros(k_all)
        n_eff = np.zeros(k_all)
        eye_q, eye_p = np.eye(f.shape[0]), np.eye(p)
        for k in range(k_all):
            m = ph <= k
            xk = xx[m]
            g = xk.T @ xk
            gd = np.zeros((p, p))
            for a in range(n_axis):
                sl = slice(a * n_basis, (a + 1) * n_basis)
                gd[sl, sl] = g * inv_s[a]
            mat = eye_q + f @ gd @ f.T
            chol = np.linalg.cholesky(mat)
            half = np.linalg.solve(chol, f)  # L^-1 F
            v[k] = half.T @ half
            t[k] = eye_p - gd @ v[k]
            w = gd - gd @ v[k] @ gd  # X~' Sigma^-1 X~
            q[k] = ((bf @ w) * bf).sum(-1)
            n = int(m.sum())
            logdet[k] = n * float(np.log(nv).sum()) + 2.0 * float(np.log(np.diag(chol)).sum())
            n_eff[k] = n * n_axis
        return cls(xx, ph, inv_s, v, t, q, logdet, n_eff, bf, float(nu))

    def as_stack(self) -> JointStack:
        """The reader as a :class:`JointStack` of one component (kept)."""
        if self._stack is None:
            self._stack = JointStack.of([self])
        return self._stack

    def steps(self, y: ArrayLike) -> NDArray[np.float64]:
        """:func:`joint_loglik` of the points ``y`` (..., point, axis): (..., draw, phase)."""
        return self.as_stack().steps(np.asarray(y, dtype=float)[..., None, :, :])[..., 0, :, :]


@dataclass
class JointStack:
    """Several :class:`JointReader` of one size (components: task modes), read in one pass."""

    prefix: NDArray[np.float64]  #: (component, prefix, point) 1 where a point is in a prefix
    x: NDArray[np.float64]  #: (component, point, basis)
    inv_noise: NDArray[np.float64]  #: (component, axis)
    v: NDArray[np.float64]  #: (component, prefix, p, p)
    t: NDArray[np.float64]  #: (component, prefix, p, p)
    q: NDArray[np.float64]  #: (component, draw, prefix)
    const: NDArray[np.float64]  #: (component, prefix) the density's terms free of the trial
    n_eff: NDArray[np.float64]  #: (component, prefix)
    coef: NDArray[np.float64]  #: (component, draw, p)
    nu: NDArray[np.float64]  #: (component,)

    @classmethod
    def of(cls, readers: Sequence[JointReader]) -> JointStack:
        """The readers stacked (all of the same number of points, phases, draws and ``p``)."""
        k = readers[0].v.shape[0]
        prefix = np.stack(
            [(r.phase[None, :] <= np.arange(k)[:, None]).astype(float) for r in readers]
        )
        nu = np.array([r.nu for r in readers])
        n_eff = np.stack([r.n_eff for r in readers])
        logdet = np.stack([r.logdet for r in readers])
        nu_k = nu[:, None]
        const = (
            gammaln((nu_k + n_eff) / 2)
            - gammaln(nu_k / 2)
            - 0.5 * n_eff * np.log(nu_k * np.pi)
            - 0.5 * logdet
        )
        return cls(
            prefix,
            np.stack([r.x for r in readers]),
            np.stack([r.inv_noise for r in readers]),
            np.stack([r.v for r in readers]),
            np.stack([r.t for r in readers]),
            np.stack([r.q.T for r in readers]),
            const,
            n_eff,
            np.stack([r.coef for r in readers]),
            nu,
        )

    def steps(self, y: ArrayLike) -> NDArray[np.float64]:
        """:meth:`JointReader.steps` of each component's points ``y`` (..., component, point,
        axis): (..., component, draw, phase)."""
        return np.diff(self._cumulative(y, slice(None)), axis=-1, prepend=0.0)

    def totals(self, y: ArrayLike) -> NDArray[np.float64]:
        """The sum over phases of :meth:`steps` (the joint log density of all the points),
        read from the whole trial's prefix alone: (..., component, draw)."""
        return self._cumulative(y, slice(-1, None))[..., 0]

    def _cumulative(self, y: ArrayLike, prefixes: slice) -> NDArray[np.float64]:
        """The joint log density of each prefix of phases in ``prefixes``: (..., component,
        draw, prefix)."""
        yy = np.asarray(y, dtype=float)
        prefix, t, v = self.prefix[:, prefixes], self.t[:, prefixes], self.v[:, prefixes]
        scaled = yy * self.inv_noise[:, None, :]
        # sums over each prefix of phases as batched products (einsum of three operands
        # would loop): X~' Sigma^-1 y per prefix, (..., component, prefix, axis x basis)
        outer = scaled[..., :, None] * self.x[:, :, None, :]  # (..., component, point, a, d)
        tk = prefix @ outer.reshape(*outer.shape[:-2], -1)
        yk = (prefix @ (yy * scaled).sum(axis=-1)[..., None])[..., 0]
        h = (t @ tk[..., None])[..., 0]
        e = yk - np.sum(tk * (v @ tk[..., None])[..., 0], axis=-1)
        quad = e[..., None, :] - 2.0 * (self.coef @ np.swapaxes(h, -1, -2)) + self.q[..., prefixes]
        return self._density(quad, prefixes)  # (..., component, draw, prefix)

    def _density(self, quad: NDArray[np.float64], prefixes: slice) -> NDArray[np.float64]:
        """The joint log density of the prefixes ``prefixes`` from their quadratic forms
        ``quad`` (..., component, draw, prefix)."""
        quad = np.maximum(quad, 0.0)
        nu = self.nu[:, None, None]
        n = self.n_eff[:, None, prefixes]
        cum = self.const[:, None, prefixes] - 0.5 * (nu + n) * np.log1p(quad / nu)
        return np.where(n > 0, cum, 0.0)

    def turnable(self, y: ArrayLike) -> TurnableReading:
        """The points ``y`` (component, point, axis) read as functions of a turn of the
        trial (:class:`TurnableReading`)."""
        return TurnableReading.of(self, y)


@dataclass
class TurnableReading:
    """A trial's points read by a :class:`JointStack` at any turn, from sums made once.

    Turning the points by ``theta`` in the x-y plane (:func:`turn_points`) makes
    ``t_k = X~'D^-1 R y`` linear and ``y'R'D^-1 R y`` quadratic in ``(cos theta,
    sin theta)``: ``t_k = c P + s Q + Z`` (``P``, ``Q`` the turned axes' sums, ``Z``
    the other axes'), so the quadratic form of every draw and prefix at any turn
    is a few products of numbers kept here (:meth:`cumulative`), equal to
    :meth:`JointStack._cumulative` of the turned points.
    """

    stack: JointStack
    #: (component, prefix, 4): ``y'D^-1 y`` as ``c^2 a + s^2 b + 2 c s g + k``
    yy: NDArray[np.float64]
    #: (component, prefix, 3, 3): ``u_i' V u_j`` for ``u = (P, Q, Z)``
    vv: NDArray[np.float64]
    #: (component, draw, prefix, 3): ``b_s' T u_j``
    bt: NDArray[np.float64]

    @classmethod
    def of(cls, stack: JointStack, y: ArrayLike) -> TurnableReading:
        yy = np.asarray(y, dtype=float)
        m, k_all = stack.prefix.shape[:2]
        n_axis, n_basis = yy.shape[-1], stack.x.shape[-1]
        n_draw = stack.coef.shape[1]
        pair = (yy[..., :, None] * yy[..., None, :]).reshape(m, -1, n_axis * n_axis)
        s = (stack.prefix @ pair).reshape(m, k_all, n_axis, n_axis)  # sum y_a y_b
        outer = (yy[..., :, None] * stack.x[:, :, None, :]).reshape(m, -1, n_axis * n_basis)
        a = (stack.prefix @ outer).reshape(m, k_all, n_axis, n_basis)  # sum x y_a
        inv = stack.inv_noise[:, None, :]  # (component, 1, axis)
        u = np.zeros((m, k_all, 3, n_axis, n_basis))
        u[:, :, 0, 0] = inv[..., 0, None] * a[:, :, 0]
        u[:, :, 0, 1] = inv[..., 1, None] * a[:, :, 1]
        u[:, :, 1, 0] = -inv[..., 0, None] * a[:, :, 1]
        u[:, :, 1, 1] = inv[..., 1, None] * a[:, :, 0]
        u[:, :, 2, 2:] = inv[..., 2:, None] * a[:, :, 2:]
        uf = u.reshape(m, k_all, 3, n_axis * n_basis)
        ut = np.swapaxes(uf, -1, -2)  # (component, prefix, p, 3)
        vv = uf @ (stack.v @ ut)
        h = stack.t @ ut  # T u_j: (component, prefix, p, 3)
        bt = stack.coef @ np.swapaxes(h, 1, 2).reshape(m, -1, k_all * 3)
        diag = np.diagonal(s, axis1=-2, axis2=-1)  # (component, prefix, axis)
        i0, i1 = inv[..., 0], inv[..., 1]
        quad_y = np.stack(
            [
                i0 * diag[..., 0] + i1 * diag[..., 1],
                i0 * diag[..., 1] + i1 * diag[..., 0],
                (i1 - i0) * s[..., 0, 1],
                (inv[..., 2:] * diag[..., 2:]).sum(-1),
            ],
            axis=-1,
        )
        return cls(stack, quad_y, vv, bt.reshape(m, n_draw, k_all, 3))

    def cumulative(self, angle: ArrayLike, prefixes: slice) -> NDArray[np.float64]:
        """:meth:`JointStack._cumulative` of the points turned by ``angle`` (..., component)
        radians: (..., component, draw, prefix)."""
        th = np.asarray(angle, dtype=float)[..., None]  # (..., component, 1)
        c, s = np.cos(th), np.sin(th)
        yy, vv = self.yy[:, prefixes], self.vv[:, prefixes]
        e = (
            c * c * (yy[..., 0] - vv[..., 0, 0])
            + s * s * (yy[..., 1] - vv[..., 1, 1])
            + 2.0 * c * s * (yy[..., 2] - vv[..., 0, 1])
            + (yy[..., 3] - vv[..., 2, 2])
            - 2.0 * c * vv[..., 0, 2]
            - 2.0 * s * vv[..., 1, 2]
        )  # (..., component, prefix)
        bt = self.bt[:, :, prefixes]  # (component, draw, prefix, 3)
        c, s = c[..., None, :], s[..., None, :]
        lin = c * bt[..., 0] + s * bt[..., 1] + bt[..., 2]
        quad = e[..., None, :] - 2.0 * lin + self.stack.q[..., prefixes]
        return self.stack._density(quad, prefixes)

    def totals(self, angle: ArrayLike) -> NDArray[np.float64]:
        """:meth:`JointStack.totals` of the points turned by ``angle`` (..., component):
        (..., component, draw)."""
        return self.cumulative(angle, slice(-1, None))[..., 0]

    def steps(self, angle: ArrayLike) -> NDArray[np.float64]:
        """:meth:`JointStack.steps` of the points turned by ``angle`` (..., component):
        (..., component, draw, phase)."""
        return np.diff(self.cumulative(angle, slice(None)), axis=-1, prepend=0.0)


def turned_stack_steps(
    stack: JointStack,
    points: ArrayLike,
    weight: ArrayLike,
    theta: ArrayLike,
    sd: ArrayLike,
) -> NDArray[np.float64]:
    """The joint steps of each component of ``stack`` with the trial turned by its most
    probable turn.

    ``points`` (component, point, axis) are each component's reading of the
    trial; ``weight``, ``theta`` (the surrogate's turns, :func:`turn_laplace`) and
    ``sd`` (the prior sd, radians) are (component,). The turns are polished on
    the evidence ``weight * joint`` (:func:`turn_refine`, every component at
    once). Returns the weighted steps (component, draw, phase), the turn's
    integral added to the first phase.
    """
    from motionpatterns.recognize.core import predictive_loglik

    p = np.asarray(points, dtype=float)
    w = np.asarray(weight, dtype=float)

    reading = stack.turnable(p)

    def evidence(angles: NDArray[np.float64]) -> NDArray[np.float64]:  # (turn, component)
        # the search needs the whole trial's density alone, not its phases
        total = reading.totals(angles)  # (turn, component, draw)
        return predictive_loglik(w[:, None] * total, axis=-1)

    best, _, added = turn_refine(evidence, np.asarray(theta, dtype=float), sd)
    out = w[:, None, None] * reading.steps(best)
    out[:, :, 0] += added[:, None]
    return out


@dataclass
class ShapeTerms:
    """A task's posterior predictive of positions along its curve."""

    bounds: NDArray[np.float64]  #: (phase + 1,) the task's phase bounds
    edges: NDArray[np.float64]  #: segment edges of the basis
    continuity: str
    coef: NDArray[np.float64]  #: (draw, axis, basis) task-curve draws
    #: (row, axis, basis) the trial covariance as rows (:func:`trial_spread`)
    spread: NDArray[np.float64]
    noise_sd: NDArray[np.float64]  #: (axis,)
    nu: float  #: degrees of freedom of the predictive (:func:`trial_spread`)
    #: predictives already computed, by their times (a complete trial is read at the
    #: same times of a task every time)
    _cache: dict[Any, Any] = field(default_factory=dict, repr=False, compare=False)
    #: the basis at the instants of readings, by their first two instants (a trial in
    #: progress is read at the same instants every time, one more as it goes on)
    _rows: dict[Any, Any] = field(default_factory=dict, repr=False, compare=False)
    _mean: tuple[NDArray[np.float64], NDArray[np.float64]] | None = field(
        default=None, repr=False, compare=False
    )
    #: :class:`JointReader` of the times and noise of complete trials
    _readers: dict[Any, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_phases(self) -> int:
        return int(self.bounds.size - 1)

    def predictive(
        self, u: ArrayLike, fitted: str | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Location draws (draw, point, axis) and scale (point, axis) at times ``u``.

        ``fitted``: the points are those of a trial in progress whose frame was
        fitted within this invariance onto the task's mean path at ``u``
        (:func:`fitted_directions`); ``u`` (reading, point) then holds one or
        more readings (time scales), each fitted on its own, and the points of
        every reading are returned in turn.
        """
        at = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        key = (at.tobytes(), at.shape, fitted, id(self.coef), id(self.spread), id(self.noise_sd))
        hit = self._cache.get(key)
        if hit is None:
            rows = at.reshape(-1, at.shape[-1]) if fitted is not None else at.ravel()[None]
            # every reading's points at once: (S, reading x point, A)
            x = np.concatenate([self._design(row) for row in rows])
            loc = np.swapaxes(_at(self.coef, x), 1, 2)
            spread = np.swapaxes(_at(self.spread, x), 1, 2)  # (spread row, point, A)
            if fitted is not None:  # each reading fitted on its own
                n_read, n_point = rows.shape
                mean = x @ self.mean_coef().T  # (reading x point, A) the mean curve
                e = np.stack(
                    [fitted_directions(m, fitted) for m in mean.reshape(n_read, n_point, -1)]
                )  # (reading, direction, point, A)
                by_read = (n_read, n_point, mean.shape[-1])
                dev = (loc - mean).reshape(loc.shape[0], *by_read)
                loc = mean + _remove_each(dev, e).reshape(loc.shape)
                spread = _remove_each(spread.reshape(spread.shape[0], *by_read), e).reshape(
                    spread.shape
                )
            scale = np.sqrt((spread**2).sum(axis=0) + self.noise_sd**2)
            hit = (np.ascontiguousarray(loc), scale)
            if len(self._cache) >= PREDICTIVE_CACHE_SIZE:
                self._cache.pop(next(iter(self._cache)))  # the oldest
            self._cache[key] = hit
        return hit

    def mean_coef(self) -> NDArray[np.float64]:
        """The mean of the task curve's draws: (axis, basis)."""
        if self._mean is None or self._mean[0] is not self.coef:
            self._mean = (self.coef, self.coef.mean(axis=0))
        return self._mean[1]

    def _design(self, row: NDArray[np.float64]) -> NDArray[np.float64]:
        """The basis at the instants ``row`` (point,): (point, basis).

        Kept per reading: a row whose instants begin those of a kept one (the same
        trial in progress a little later, or another one read at the same spacing)
        takes the kept rows, checked value by value.
        """
        key = (row[:2].tobytes(), id(self.edges))
        kept = self._rows.get(key)
        n = row.size
        if kept is not None and kept[0].size >= n and np.array_equal(kept[0][:n], row):
            return kept[1][:n]
        x = _basis.design(row, self.edges, self.continuity)
        if kept is None and len(self._rows) >= PREDICTIVE_CACHE_SIZE * N_TIME_SCALES:
            self._rows.pop(next(iter(self._rows)))  # the oldest
        if kept is None or kept[0].size < n:
            self._rows[key] = (row.copy(), x)
        return x

    def joint_steps(
        self,
        u: ArrayLike,
        phase: ArrayLike,
        n_phases: int,
        points: ArrayLike,
        sensor_sd: ArrayLike | None = None,
        fitted: str | None = None,
    ) -> NDArray[np.float64]:
        """Per-draw joint log predictive density added by each phase's points: (draw, phase).

        :func:`joint_loglik` of the ``points`` (point, axis; or (..., point,
        axis) without ``fitted``, giving (..., draw, phase)) at the task's times
        ``u`` (point,) in the task phases ``phase``; ``sensor_sd`` (axis,) the
        noise of the trial's own sensor (where larger than the task's, the
        noise variance is the sensor's); ``fitted`` the invariance of a trial in
        progress's frame fitted onto the task's mean path at ``u``
        (:func:`fitted_directions`).
        """
        if fitted is None:  # the same times and noise every time: prepared once
            return self.reader(u, phase, n_phases, sensor_sd).steps(points)
        x = self._design(np.clip(np.asarray(u, dtype=float), 0.0, 1.0))
        directions = fitted_directions(x @ self.mean_coef().T, fitted)
        noise = self._noise_var(sensor_sd)
        return joint_loglik(
            x, phase, n_phases, points, self.coef, self.spread, noise, self.nu, directions
        )

    def _noise_var(self, sensor_sd: ArrayLike | None) -> NDArray[np.float64]:
        """The noise variance (axis,) a trial is read with: the task's, or its sensor's where
        larger (see the module)."""
        noise = self.noise_sd**2
        if sensor_sd is not None:
            noise = np.maximum(noise, np.asarray(sensor_sd, dtype=float) ** 2)
        return noise

    def reader(
        self, u: ArrayLike, phase: ArrayLike, n_phases: int, sensor_sd: ArrayLike | None = None
    ) -> JointReader:
        """The :class:`JointReader` of points at the task's times ``u`` in phases ``phase``
        (kept: a complete trial is read at the same times every time)."""
        at = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        noise = self._noise_var(sensor_sd)
        ph = np.asarray(phase, dtype=np.intp)
        key = (at.tobytes(), ph.tobytes(), noise.tobytes(), int(n_phases), id(self.coef))
        kept = self._readers.get(key)
        if kept is None:
            x = self._design(at)
            kept = JointReader.make(x, ph, n_phases, self.coef, self.spread, noise, self.nu)
            if len(self._readers) >= PREDICTIVE_CACHE_SIZE:
                self._readers.pop(next(iter(self._readers)))  # the oldest
            self._readers[key] = kept
        return kept

    def turned_steps(
        self,
        u: ArrayLike,
        phase: ArrayLike,
        n_phases: int,
        points: ArrayLike,
        sensor_sd: ArrayLike | None,
        weight: float,
        turn: tuple[float, float],
    ) -> NDArray[np.float64]:
        """:meth:`joint_steps` of a complete trial turned by its most probable turn, times
        ``weight``, the turn's integral added to the first phase: (draw, phase).

        ``turn`` is ``(theta, sd)``: the surrogate's most probable turn
        (:func:`turn_laplace`) and the prior sd, radians
        (:func:`turned_stack_steps` of this one component).
        """
        stack = self.reader(u, phase, n_phases, sensor_sd).as_stack()
        steps = turned_stack_steps(stack, np.asarray(points)[None], [weight], [turn[0]], [turn[1]])
        return steps[0]

    def phase_of(self, u: ArrayLike) -> NDArray[np.intp]:
        """Index of the task phase holding each normalised time."""
        return np.searchsorted(self.bounds[1:-1], np.asarray(u, dtype=float), side="right")


def _at(coef: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Curves of coefficients ``coef`` (..., axis, basis) at the basis rows ``x`` (point,
    basis): (..., axis, point), in one matrix product."""
    return (coef.reshape(-1, coef.shape[-1]) @ x.T).reshape(*coef.shape[:-1], x.shape[0])


def fitted_directions(path: ArrayLike, invariance: str) -> NDArray[np.float64]:
    """Orthonormal directions (direction, point, axis) along which a frame fitted within
    ``invariance`` onto ``path`` (point, axis) moves points near it.

    A trial in progress has its frame fitted onto each task's mean path
    (:func:`motionpatterns.recognize.classify._partial_frame`): whatever of its
    deviation from the path a shift (one direction per axis), a change of size
    (the path about its centroid) or, for ``similarity``, a turn in the x-y
    plane could take up is taken up by the fit. To first order that removes the
    deviation's components along these directions, and the predictive of the
    fitted points is the task's predictive with the same components removed
    from its spread and from its curve's draws about their mean: the training
    trials' differences in where and how large they started say nothing about
    the shape of a fitted prefix. ``absolute`` has none.
    """
    p = np.asarray(path, dtype=float)
    n_point, n_axis = p.shape
    if invariance == "absolute" or n_point == 0:
        return np.zeros((0, n_point, n_axis))
    out = []
    for a in range(n_axis):  # translations
        e = np.zeros((n_point, n_axis))
        e[:, a] = 1.0 / np.sqrt(n_point)
        out.append(e)
    centred = p - p.mean(axis=0)
    size = float(np.sqrt(np.sum(centred**2)))
    tiny = 1e-12 * max(1.0, float(np.abs(p).max()))
    if invariance in ("translation+scale", "similarity") and size > tiny:
        out.append(centred / size)
    if invariance == "similarity" and n_axis >= 2 and size > tiny:
        turned = np.zeros_like(centred)
        turned[:, 0], turned[:, 1] = -centred[:, 1], centred[:, 0]
        norm = float(np.sqrt(np.sum(turned**2)))
        if norm > tiny:
            out.append(turned / norm)
    return np.stack(out)


def _remove_each(x: NDArray, directions: NDArray) -> NDArray:
    """:func:`_remove` of each reading: ``x`` (..., reading, point, axis) less its components
    along its reading's orthonormal ``directions`` (reading, direction, point, axis)."""
    # a product per reading (batched small ones loop slowly)
    return np.stack([_remove(x[..., r, :, :], e) for r, e in enumerate(directions)], axis=-3)


def _remove(x: NDArray, directions: NDArray) -> NDArray:
    """``x`` (..., point, axis) less its components along orthonormal ``directions``."""
    if directions.shape[0] == 0:
        return x
    e = directions.reshape(directions.shape[0], -1)  # (direction, point x axis)
    flat = x.reshape(*x.shape[:-2], e.shape[1])
    return x - ((flat @ e.T) @ e).reshape(x.shape)


def shape_terms(
    bounds: ArrayLike,
    edges: ArrayLike,
    continuity: str,
    task_coef: ArrayLike,
    trial_coefs: ArrayLike,
    noise_sd: ArrayLike,
    *,
    groups: Sequence[Any] | None = None,
    prior_var: ArrayLike | None = None,
) -> ShapeTerms:
    """Predictive of one task along its curve.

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
    groups : sequence, optional
        The trials' subjects: the predictive is a new subject's (:func:`trial_spread`).
    prior_var : array_like, (axis,), optional
        The model's trial spread ``s_trial^2``: the prior of the trials' covariance
        (:func:`prior_spread`); without it the trials' spread alone.
    """
    b = np.asarray(trial_coefs, dtype=float)
    spread, nu = trial_spread(b - b.mean(axis=0), groups)
    if prior_var is not None:
        spread, nu = prior_spread(spread, nu, prior_var)
    elif nu < 1:
        raise ValueError("one trial has no spread: pass the model's prior_var")
    return ShapeTerms(
        np.asarray(bounds, dtype=float),
        np.asarray(edges, dtype=float),
        str(continuity),
        np.asarray(task_coef, dtype=float),
        spread,
        np.asarray(noise_sd, dtype=float),
        nu,
    )


@dataclass
class ShapeStack:
    """The predictives of several components read at their points, evaluated in one pass.

    A component is a task curve (a mode of a task) read at its comparison
    points; the stack concatenates the components' points, so that a trial is
    scored under all of them with one pass of each array operation. The
    location draws are kept standardised for :func:`stack_loglik`: in units of
    ``scale sqrt(nu)``, one contiguous (draw, point) block per axis.
    """

    loc_z: NDArray[np.float64]  #: (axis, draw, point) location draws times ``inv``
    inv: NDArray[np.float64]  #: (point, axis) ``1 / (scale sqrt(nu))``
    const: NDArray[np.float64]  #: (point,) the draw-free log-density terms, summed over axes
    scale: NDArray[np.float64]  #: (point, axis)
    noise_sd: NDArray[np.float64]  #: (point, axis) the noise scale of each point's task
    nu: NDArray[np.float64]  #: (point,) degrees of freedom
    start: NDArray[np.intp]  #: (component + 1,) where each component's points start


def stack_predictives(
    parts: Sequence[tuple[ShapeTerms, ArrayLike] | tuple[ShapeTerms, ArrayLike, str | None]],
) -> ShapeStack:
    """The predictives of ``(terms, u)`` or ``(terms, u, fitted)`` components
    (:meth:`ShapeTerms.predictive`), concatenated along their points.

    Each component's draws are standardised as they are put in place (one pass).
    """
    pieces = [(p[0], *p[0].predictive(p[1], *p[2:])) for p in parts]
    sizes = [scale.shape[0] for _, _, scale in pieces]
    start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.intp)
    scale = np.concatenate([sc for _, _, sc in pieces])
    noise = np.concatenate([np.broadcast_to(t.noise_sd, sc.shape) for t, _, sc in pieces])
    nu = np.concatenate([np.full(sc.shape[0], t.nu) for t, _, sc in pieces])
    inv = 1.0 / (scale * np.sqrt(nu)[:, None])
    n_draw, n_axis = pieces[0][1].shape[0], scale.shape[1]
    loc_z = np.empty((n_axis, n_draw, int(start[-1])))
    for (_, loc, _), a, b in zip(pieces, start[:-1], start[1:], strict=True):
        np.multiply(np.moveaxis(loc, -1, 0), inv[a:b].T[:, None, :], out=loc_z[:, :, a:b])
    c = gammaln((nu + 1) / 2) - gammaln(nu / 2) - 0.5 * np.log(nu * np.pi)
    const = (c[:, None] - np.log(scale)).sum(-1)
    return ShapeStack(loc_z, inv, const, scale, noise, nu, start)


def stack_loglik(
    stack: ShapeStack, points: ArrayLike, sensor_sd: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Per-draw log predictive density of each point of a stack, summed over axes: (draw, point).

    ``points`` (point, axis) are the trial's positions at the stack's points;
    ``sensor_sd`` ((point, axis) or (axis,)) the noise of its sensor (see
    :func:`point_loglik`). The density is :func:`student_t_logpdf`, with one
    logarithm per point for all its axes (``sum_a log(1 + q_a) = log(prod_a (1 +
    q_a))``) and the draw-free terms taken once per point: it is evaluated at
    every draw of every point, the bulk of a classification's arithmetic. A
    sensor that widens the scale shrinks the stack's standardised distances by
    ``scale / wider``.
    """
    inv, loc_z, const = stack.inv, stack.loc_z, stack.const
    ratio = None  # a wider scale: the standardised distances shrink by ratio = scale / wider
    if sensor_sd is not None:
        extra = np.maximum(np.asarray(sensor_sd, dtype=float) ** 2 - stack.noise_sd**2, 0.0)
        if np.any(extra > 0):
            wider = np.sqrt(stack.scale**2 + extra)
            ratio = stack.scale / wider
            const = const + np.log(ratio).sum(-1)
    x = np.asarray(points, dtype=float) * inv  # (point, axis)
    q = np.empty(loc_z.shape[1:])
    z = np.empty_like(q) if loc_z.shape[0] > 1 else q
    for a in range(loc_z.shape[0]):
        out = q if a == 0 else z
        np.subtract(x[:, a], loc_z[a], out=out)  # (draw, point)
        if ratio is not None:
            out *= ratio[:, a]
        np.square(out, out=out)
        out += 1.0
        if a > 0:
            q *= z
    np.log(q, out=q)
    q *= -0.5 * (stack.nu + 1.0)
    q += const
    return q


def point_loglik(
    terms: ShapeTerms,
    u: ArrayLike,
    points: ArrayLike,
    sensor_sd: ArrayLike | None = None,
    fitted: str | None = None,
) -> NDArray[np.float64]:
    """Per-draw log predictive density of each point, summed over axes: (draw, point).

    ``sensor_sd`` (axis,) is the noise of the new trial's own sensor (see the
    module); where it exceeds the task's noise scale, the predictive is widened
    by the difference in variance; ``fitted`` the invariance of a trial in
    progress's fitted frame (:meth:`ShapeTerms.predictive`). The density is
    :func:`student_t_logpdf` (evaluated as :func:`stack_loglik` does).
    """
    return stack_loglik(stack_predictives([(terms, u, fitted)]), points, sensor_sd)


def slot_sums(
    lp: ArrayLike, slot: ArrayLike, weight: ArrayLike, n_slots: int
) -> NDArray[np.float64]:
    """``sum_p weight[p] lp[:, p]`` over the points ``p`` of each slot: (draw, slot).

    A slot without points is 0. Points come in runs of one slot (a phase's
    points, in order), summed run by run.
    """
    x = np.asarray(lp, dtype=float) * np.asarray(weight, dtype=float)
    idx = np.asarray(slot, dtype=np.intp)
    out = np.zeros((x.shape[0], int(n_slots)))
    if idx.size == 0:
        return out
    runs = np.flatnonzero(np.concatenate([[True], idx[1:] != idx[:-1]]))
    np.add.at(out.T, idx[runs], np.add.reduceat(x, runs, axis=1).T)
    return out


def shape_loglik(
    terms: ShapeTerms,
    u: ArrayLike,
    phase: ArrayLike,
    points: ArrayLike,
    weight: float,
    n_phases: int | None = None,
    sensor_sd: ArrayLike | None = None,
    fitted: str | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Tempered per-draw log-likelihood of each phase.

    Parameters
    ----------
    terms : ShapeTerms
        The task.
    u, phase : array_like, (point,)
        Normalised time of each point on the task curve and its task phase.
    points : array_like, (point, axis)
        The trial's positions there.
    weight : float
        Weight of each point (``1 / k`` or ``P / (P_g k)``, see the module).
    n_phases : int, optional
        Number of steps of the output (default the task's phases).
    sensor_sd : array_like, (axis,), optional
        Noise of the trial's own sensor (:func:`point_loglik`).
    fitted : str, optional
        The invariance of a trial in progress's fitted frame (:meth:`ShapeTerms.predictive`).

    Returns
    -------
    (ndarray (draw, phase), ndarray (draw, point))
        The weighted sums per phase, and the unweighted point log-densities.
    """
    lp = point_loglik(terms, u, points, sensor_sd, fitted)
    n = terms.n_phases if n_phases is None else int(n_phases)
    return slot_sums(lp, phase, weight, n), lp


# -- an undeclared turn: a nuisance with a prior --------------------------------------------

#: degrees of freedom of the turn's Student-t prior: most trials are turned little (the
#: prior's scale, ``frame.turn_sd``), a few far (a tablet set down at an angle, a subject
#: facing another way), whose turn the evidence then finds at a cost that grows only with
#: the log of the angle (a normal prior of the same scale would call a turn of 6 scales
#: impossible)
TURN_PRIOR_DF = 2.0
#: the prior of a turn is cut at this many scales (beyond 12 it holds 0.7 % of its mass)
TURN_PRIOR_SDS = 12.0
#: grid spacing (radians, 0.25 degree) of the search for the most probable turn, which
#: Newton steps then polish
TURN_GRID_STEP = np.radians(0.25)
#: most Newton steps from the grid's best turn, and the step (radians) at which they stop
TURN_NEWTON_STEPS = 8
TURN_TOLERANCE = 1e-9


def turn_log_prior(
    angle: ArrayLike, sd: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The turn's log prior density at ``angle`` relative to its density at 0, and its first
    two derivatives: Student-t with :data:`TURN_PRIOR_DF` degrees of freedom and scale
    ``sd`` (radians, broadcast against ``angle``)."""
    a = np.asarray(angle, dtype=float)
    scale = TURN_PRIOR_DF * np.asarray(sd, dtype=float) ** 2
    den = scale + a * a
    half = 0.5 * (TURN_PRIOR_DF + 1.0)
    curv = -2 * half * (scale - a * a) / den**2
    return -half * np.log1p(a * a / scale), -2 * half * a / den, curv


def _turn_occam(theta: NDArray, curv: NDArray, sd: NDArray) -> NDArray[np.float64]:
    """What integrating the turn over its prior adds by Laplace's method, given the
    curvature ``curv`` (> 0) of the log posterior at the most probable turn ``theta``: the
    prior's log density there plus ``log sqrt(2 pi / curv)``."""
    return student_t_logpdf(theta, 0.0, sd, TURN_PRIOR_DF) + 0.5 * np.log(2 * np.pi / curv)


def _turn_min_curvature(sd: NDArray) -> NDArray[np.float64]:
    """The prior's curvature at no turn, the least the log posterior's is taken to be: where
    the trial does not tell its turn, the integral is about the prior's whole mass."""
    return -turn_log_prior(0.0, sd)[2]


def surrogate_variance(
    scale_sq: ArrayLike, nu: ArrayLike, draws: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Variance (point, axis) of the Gaussian surrogate of :func:`turn_laplace`.

    The Gaussian nearest a Student-t of squared scale ``scale_sq`` (point, axis)
    and ``nu`` degrees of freedom (a number, or (point, 1)) at its centre has
    variance ``scale^2 nu / (nu + 1)``; the spread of the curve's location
    ``draws`` (draw, point, axis), where given, adds to it.
    """
    v = np.asarray(scale_sq, dtype=float) * (np.asarray(nu, dtype=float) / (np.asarray(nu) + 1.0))
    if draws is not None:
        v = v + np.asarray(draws, dtype=float).var(axis=0)
    return v


#: step (radians, 1 degree) of the finite differences of :func:`turn_refine`
TURN_FD_STEP = np.radians(1.0)


def turn_refine(
    evidence: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    theta: ArrayLike,
    sd: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
    """Laplace's method on the evidence itself, from the surrogate's most probable turns.

    ``evidence(thetas)`` is the (tempered) log evidence (turn, component) of the
    trial turned by ``thetas`` (turn, component) under each component;
    :func:`turn_laplace` found ``theta`` (component,) on a Gaussian surrogate
    that reads the points one by one. The joint predictive
    (:func:`joint_loglik`) bends differently, so each turn is polished by one
    Newton step of ``evidence + log prior`` from finite differences
    (:data:`TURN_FD_STEP`; ``evidence`` is called twice, with ``theta`` and its
    two neighbours, then with the Newton steps) and the curvature ``H`` taken
    there. ``sd`` (component,) is the prior sd, radians. Returns ``(turn,
    polished, log evidence added)`` (component,): ``polished`` where the Newton
    step was kept (its evidence is that of the second call, else of ``theta``
    in the first), the last the prior's log density at the turn and the Occam factor, as in
    :func:`turn_laplace`.
    """
    th = np.asarray(theta, dtype=float)
    sd_ = np.asarray(sd, dtype=float)
    h = TURN_FD_STEP
    reach = np.minimum(TURN_PRIOR_SDS * sd_, np.pi)
    f0, fp, fm = evidence(np.stack([th, th + h, th - h]))
    prior0, prior_grad, prior_curv = turn_log_prior(th, sd_)
    grad = (fp - fm) / (2 * h) + prior_grad
    curv = (fp - 2 * f0 + fm) / h**2 + prior_curv
    concave = curv < 0
    step = np.clip(-grad / np.where(concave, curv, -1.0), -2 * h, 2 * h)
    new = np.clip(th + step, -reach, reach)
    (f_new,) = evidence(new[None])
    polished = concave & (f_new + turn_log_prior(new, sd_)[0] > f0 + prior0)
    best = np.where(polished, new, th)
    big = np.maximum(-curv, _turn_min_curvature(sd_))
    return best, polished, _turn_occam(best, big, sd_)


def turn_points(points: ArrayLike, angle: ArrayLike) -> NDArray[np.float64]:
    """``points`` (..., point, axis) turned counter-clockwise by ``angle`` (..., point,
    broadcast against the points) radians in the x-y plane (about the vertical axis for 3-D
    points), about the frame's origin."""
    p = np.asarray(points, dtype=float)
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.array(np.broadcast_to(p, np.broadcast_shapes(p.shape, (*a.shape, p.shape[-1]))))
    out[..., 0] = c * p[..., 0] - s * p[..., 1]
    out[..., 1] = s * p[..., 0] + c * p[..., 1]
    return out


def surrogate_turn(
    terms: ShapeTerms,
    u: ArrayLike,
    points: ArrayLike,
    sensor_sd: ArrayLike | None,
    weight: float,
    sd: float,
) -> tuple[float, NDArray[np.float64], float]:
    """A complete trial's most probable turn under one component on the surrogate read
    point by point (:func:`turn_laplace`; the classifier finds it for every component at
    once): (what it adds at ``weight`` per point, the points turned by it, the turn)."""
    loc, scale = terms.predictive(u)
    var = surrogate_variance(scale**2, terms.nu, loc)
    if sensor_sd is not None:
        var = var + np.maximum(np.asarray(sensor_sd, dtype=float) ** 2 - terms.noise_sd**2, 0.0)
    p = np.asarray(points, dtype=float)
    n = p.shape[0]
    theta, gain = turn_laplace(p, loc.mean(axis=0), var, np.full(n, weight), [0, n], [sd])
    return float(gain[0]), turn_points(p, np.full(n, theta[0])), float(theta[0])


def _turn_objective(sums: NDArray, angle: NDArray, sd: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """The surrogate log-likelihood plus log prior (up to a constant) of turns ``angle``
    (component, ...) and its first two derivatives, from the sums of :func:`turn_laplace`;
    ``sd`` (component,) the prior's scale, 0 for none."""
    a, b, cc, e, f = (x.reshape(x.shape + (1,) * (angle.ndim - 1)) for x in sums)
    on = (sd > 0).reshape(sd.shape + (1,) * (angle.ndim - 1))
    scale = np.where(sd > 0, sd, 1.0).reshape(on.shape)
    c, s = np.cos(angle), np.sin(angle)
    c2, s2, cs = c * c, s * s, c * s
    prior = [np.where(on, x, 0.0) for x in turn_log_prior(angle, scale)]
    value = -0.5 * (c2 * a + s2 * b + 2 * cs * cc - 2 * c * e - 2 * s * f) + prior[0]
    grad = -(cs * (b - a) + (c2 - s2) * cc + s * e - c * f) + prior[1]
    curv = -((c2 - s2) * (b - a) - 4 * cs * cc + c * e + s * f) + prior[2]
    return value, grad, curv


def turn_laplace(
    points: ArrayLike,
    mean: ArrayLike,
    var: ArrayLike,
    weight: ArrayLike,
    start: ArrayLike,
    sd: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The most probable turn of a trial under each component, and what integrating the
    turn over its prior adds to the component's log evidence.

    A trial may be turned (in the x-y plane, about its frame's origin: the
    motion's centroid) by an angle ``theta`` that its task does not decide, with
    prior ``StudentT(TURN_PRIOR_DF, 0, sd)`` (:func:`turn_log_prior`) cut at
    :data:`TURN_PRIOR_SDS` scales. Its shape
    evidence under a component (a task curve) is then
    ``log int p(y | theta) p(theta) dtheta``, integrated by Laplace's method on a
    Gaussian surrogate of the tempered per-point predictive,
    ``sum_p w_p log N(R(theta) y_p; mean_p, var_p)``: the turn ``theta_hat``
    maximising the surrogate plus the log prior (a grid search, then Newton
    steps), and the curvature ``H`` there (the surrogate's plus the prior's, at
    least the prior's at no turn). The evidence at ``theta_hat`` is then read with
    the full predictive, and the integral adds

        log p(theta_hat) + log sqrt(2 pi / H),

    the prior's density at the turn found and the Occam factor of fitting it (0
    when ``sd`` is 0: no turn). The surrogate is a quadratic form in
    ``(cos theta, sin theta)``, so each component needs five sums over its points.

    Parameters
    ----------
    points, mean, var : array_like, (point, axis)
        The trial's positions at the components' points (components one after
        the other), the predictive mean there and its variance.
    weight : array_like, (point,)
        Each point's weight in the tempered evidence.
    start : array_like, (component + 1,)
        Where each component's points start (each has at least one).
    sd : array_like, (component,)
        Prior sd of the turn, radians; 0 for no turn.

    Returns
    -------
    (theta_hat (component,), log evidence added (component,))
    """
    x = np.asarray(points, dtype=float)
    mu = np.asarray(mean, dtype=float)
    prec = np.asarray(weight, dtype=float)[:, None] / np.asarray(var, dtype=float)
    st = np.asarray(start, dtype=np.intp)
    sd_ = np.asarray(sd, dtype=float)
    n = sd_.size
    on = sd_ > 0
    if not on.any() or x.shape[0] == 0:
        return np.zeros(n), np.zeros(n)
    p0, p1 = prec[:, 0], prec[:, 1]
    x0, x1, m0, m1 = x[:, 0], x[:, 1], mu[:, 0], mu[:, 1]
    # |R x - mu|^2 in the plane = c^2 a + s^2 b + 2 c s cc - 2 c e - 2 s f + const
    terms = np.stack(
        [
            p0 * x0 * x0 + p1 * x1 * x1,
            p0 * x1 * x1 + p1 * x0 * x0,
            (p1 - p0) * x0 * x1,
            p0 * x0 * m0 + p1 * x1 * m1,
            p1 * x0 * m1 - p0 * x1 * m0,
        ]
    )
    sums = np.add.reduceat(terms, st[:-1], axis=1)  # (5, component)
    reach = np.minimum(TURN_PRIOR_SDS * sd_, np.pi)
    n_grid = int(np.ceil(2 * reach.max() / TURN_GRID_STEP)) + 1
    grid = np.linspace(-1.0, 1.0, n_grid)[None, :] * reach[:, None]  # (component, grid)
    value, _, _ = _turn_objective(sums, grid, sd_)
    theta = grid[np.arange(n), np.argmax(value, axis=1)]
    for _ in range(TURN_NEWTON_STEPS):
        _, g, h = _turn_objective(sums, theta, sd_)
        step = np.where(h < 0, -g / np.where(h < 0, h, -1.0), 0.0)
        theta = np.clip(theta + np.clip(step, -TURN_GRID_STEP, TURN_GRID_STEP), -reach, reach)
        if np.max(np.abs(step)) < TURN_TOLERANCE:
            break
    _, _, h = _turn_objective(sums, theta, sd_)
    scale = np.where(on, sd_, 1.0)
    curv = np.maximum(-h, _turn_min_curvature(scale))
    added = np.where(on, _turn_occam(theta, curv, scale), 0.0)
    return np.where(on, theta, 0.0), added
