"""The data-dependent rules of the model's parameterisation, and the shapes it follows.

Which entries of ``theta``, ``conc`` and the trial coefficients are sampled
centred or non-centred (:func:`theta_noncentered`, :func:`conc_noncentered`,
:func:`trial_noncentered`), decided from each task's own data before sampling;
the basis edges and design of the trajectory part, its sufficient statistics,
and the coordinates of the model's dimensions. Each rule looks at one task's
trials only, so a task's parameterisation is the same alone and in a library.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.special import gammaln

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.model import basis as _basis
from motionpatterns.model.config import CENTRED_MIN_SHAPE
from motionpatterns.model.data import BASIS, COUNT_KINDS, OBS, POWER, PackedData


def _segment_labels(phases: list[str], k: int) -> list[str]:
    if k == 1:
        return list(phases)
    return [f"{p}:{j}" for p in phases for j in range(k)]


def model_coords(model_config: Mapping[str, Any], packed: PackedData) -> dict[str, list[Any]]:
    c = packed.coords
    coords: dict[str, list[Any]] = {
        dims.TASK: c[dims.TASK],
        dims.PHASE: c[dims.PHASE],
        dims.TRIAL: c[dims.TRIAL],
    }
    for _, fdim in COUNT_KINDS.values():
        if fdim in c:
            coords[fdim] = c[fdim]
    if packed.has_trajectory:
        k = int(model_config["segments_per_phase"])
        segs = _segment_labels(c[dims.PHASE], k)
        nb = _basis.n_basis(len(segs), model_config["continuity"])
        coords[dims.AXIS] = c[dims.AXIS]
        coords[dims.SEGMENT] = segs
        coords[BASIS] = list(range(nb))
        coords[POWER] = [0, 1, 2]
        assert packed.y is not None
        coords[OBS] = list(range(len(packed.y)))
    return coords


def edges(model_config: Mapping[str, Any], packed: PackedData) -> list[np.ndarray]:
    assert packed.phase_bounds is not None
    k = int(model_config["segments_per_phase"])
    return [_basis.segment_edges(b, k) for b in packed.phase_bounds]


def theta_noncentered(model_config: Mapping[str, Any], packed: PackedData, kind: str) -> np.ndarray:
    """0/1 mask (task, phase, feature) of the non-centred entries of ``theta_{kind}``.

    ``"auto"`` centres the entries whose expected shape ``kappa0 * base`` is
    at least :data:`CENTRED_MIN_SHAPE`, with ``kappa0`` at its prior median
    and ``base`` estimated by the class's share of the task's steps in the
    phase (pooled over its trials): the classes a phase is mostly made of,
    which the counts pin down. The others are non-centred.
    """
    counts = packed.counts[kind]
    shape = (len(packed.coords[dims.TASK]), *counts.shape[1:])
    mode = model_config["theta_parameterization"]
    if mode in ("noncentered", "centered"):
        return np.full(shape, 1.0 if mode == "noncentered" else 0.0)
    if mode != "auto":
        raise InputError(
            "theta_parameterization must be 'auto', 'noncentered' or 'centered'",
            field="theta_parameterization",
        )
    out = np.ones(shape)
    kappa0 = math.exp(float(model_config["kappa0_log_mu"]))
    for g in range(shape[0]):
        pooled = counts[packed.task_of_trial == g].sum(axis=0)  # (phase, feature)
        share = pooled / np.maximum(pooled.sum(axis=-1, keepdims=True), 1.0)
        out[g][kappa0 * share >= CENTRED_MIN_SHAPE] = 0.0
    return out


def conc_noncentered(model_config: Mapping[str, Any], packed: PackedData, kind: str) -> np.ndarray:
    """0/1 (task, phase): whether ``conc_{kind}`` is sampled non-centred.

    Centred where the counts say more about ``log conc`` than its prior
    does: the Dirichlet-multinomial's observed information about
    ``log conc`` (minus its second derivative, by central differences), at
    the prior median of ``conc`` and ``theta`` at the task's pooled shares
    (plus a half count per class), exceeds the prior precision
    ``1 / conc_log_sd^2``. Elsewhere (a phase with few steps or with nearly
    all of them in one class: the trials cannot show overdispersion) the
    concentration is mostly its prior, and the centred form would be a
    funnel-like correlation with ``conc_mu``.
    """
    counts = packed.counts[kind]
    totals = packed.totals(kind)
    n_task, n_phase = len(packed.coords[dims.TASK]), counts.shape[1]
    log_c0 = float(model_config["conc_log_mu"])
    precision = 1.0 / float(model_config["conc_log_sd"]) ** 2
    step = 0.05
    out = np.ones((n_task, n_phase))
    for g in range(n_task):
        rows = packed.task_of_trial == g
        x, n = counts[rows], totals[rows]  # (trial, phase, feature), (trial, phase)
        share = x.sum(axis=0) + 0.5
        share = share / share.sum(axis=-1, keepdims=True)  # (phase, feature)

        def loglik(log_c: float, x=x, n=n, share=share) -> np.ndarray:
            c = math.exp(log_c)
            alpha = c * share[None]
            per_row = (
                gammaln(c) - gammaln(n + c) + np.sum(gammaln(x + alpha) - gammaln(alpha), axis=-1)
            )
            return np.sum(np.where(n > 0, per_row, 0.0), axis=0)  # (phase,)

        info = -(loglik(log_c0 + step) - 2.0 * loglik(log_c0) + loglik(log_c0 - step))
        out[g] = (info / step**2 <= precision).astype(float)
    return out


def local_design(model_config: Mapping[str, Any], packed: PackedData) -> np.ndarray:
    """Each sample's basis row on its own task's edges, shape (obs, basis)."""
    assert packed.t_obs is not None and packed.trial_of_obs is not None
    cont = model_config["continuity"]
    task_of_obs = packed.task_of_trial[packed.trial_of_obs]
    task_edges = edges(model_config, packed)
    nb = _basis.n_basis(task_edges[0].size - 1, cont)
    x = np.zeros((packed.t_obs.size, nb))
    for g, e in enumerate(task_edges):
        rows = task_of_obs == g
        if rows.any():
            x[rows] = _basis.design(packed.t_obs[rows], e, cont)
    return x


def trajectory_stats(model_config: Mapping[str, Any], packed: PackedData) -> dict[str, np.ndarray]:
    """Sufficient statistics of the normal trajectory likelihood, per trial and axis.

    On the standardised scale ``u = (y - center) / scale`` a trial's
    log-likelihood is ``-(rss + |R (z - z_ls)|^2) / (2 s^2) - n log s`` plus a
    constant, with ``z_ls`` the least-squares coefficients, ``rss`` their
    residual sum of squares and ``R`` the triangular factor of the trial's
    design (``R'R = X'X``); this holds for any least-squares solution, so a
    rank-deficient design (few samples) is fine.
    """
    assert packed.y is not None and packed.trial_of_obs is not None
    assert packed.center is not None and packed.scale is not None
    x = local_design(model_config, packed)
    n_trial, nb = packed.n_trials, x.shape[1]
    n_axis = packed.y.shape[1]
    task_of_obs = packed.task_of_trial[packed.trial_of_obs]
    u = (packed.y - packed.center[task_of_obs]) / packed.scale[task_of_obs]
    r_fac = np.zeros((n_trial, nb, nb))
    z_ls = np.zeros((n_trial, n_axis, nb))
    rss = np.zeros((n_trial, n_axis))
    n_obs = np.zeros(n_trial)
    for r in range(n_trial):
        sel = packed.trial_of_obs == r
        xr_, ur = x[sel], u[sel]
        n_obs[r] = xr_.shape[0]
        if xr_.shape[0] == 0:
            continue
        beta, *_ = np.linalg.lstsq(xr_, ur, rcond=None)
        rss[r] = np.sum((ur - xr_ @ beta) ** 2, axis=0)
        z_ls[r] = beta.T
        rr: np.ndarray = np.linalg.qr(xr_, mode="r")  # type: ignore[assignment]  # an array for mode="r"
        r_fac[r, : rr.shape[0]] = rr
    const = -float(np.sum(np.log(packed.scale[task_of_obs]))) - 0.5 * u.size * math.log(
        2.0 * math.pi
    )
    return {
        "traj_r_factor": r_fac,
        "traj_z_ls": z_ls,
        "traj_rss": rss,
        "traj_n_obs": n_obs,
        "traj_loglik_const": np.asarray(const),
    }


def trial_noncentered(model_config: Mapping[str, Any], packed: PackedData) -> np.ndarray:
    """0/1 (task, axis): whether the trial coefficients are sampled non-centred.

    ``"auto"`` compares, per task and axis, the spread of the trials'
    least-squares coefficients with their sampling variance (noise variance
    times the diagonal of ``(X'X)^-1``): when the spread is more than twice
    the sampling variance, the data pin each trial down better than the
    trial-to-trial prior does and the centred form mixes well; otherwise
    (trials that hardly differ, noisy or short trials) the centred form is
    a funnel between the coefficients and ``s_trial`` and the non-centred
    form is used.
    """
    mode = model_config["trial_parameterization"]
    n_task, n_axis = len(packed.coords[dims.TASK]), len(packed.coords[dims.AXIS])
    if mode in ("centered", "noncentered"):
        return np.full((n_task, n_axis), 1.0 if mode == "noncentered" else 0.0)
    if mode != "auto":
        raise InputError(
            "trial_parameterization must be 'auto', 'centered' or 'noncentered'",
            field="trial_parameterization",
        )
    stats = trajectory_stats(model_config, packed)
    r_fac, z_ls, rss, n_obs = (
        stats[k] for k in ("traj_r_factor", "traj_z_ls", "traj_rss", "traj_n_obs")
    )
    nb = z_ls.shape[-1]
    out = np.ones((n_task, n_axis))
    for g in range(n_task):
        rows = np.flatnonzero(packed.task_of_trial == g)
        dof = float(np.sum(n_obs[rows] - nb))
        if rows.size < 2 or dof <= 0:
            continue
        xtx = np.einsum("rji,rjk->rik", r_fac[rows], r_fac[rows])
        if np.any(np.linalg.matrix_rank(xtx) < nb):
            continue
        inv_diag = np.mean([np.mean(np.diag(np.linalg.inv(m))) for m in xtx])
        noise_var = rss[rows].sum(axis=0) / dof  # (axis,)
        spread = z_ls[rows].var(axis=0, ddof=1).mean(axis=-1)  # (axis,)
        out[g] = (spread <= 2.0 * noise_var * inv_diag).astype(float)
    return out
