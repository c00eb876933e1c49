"""Pointwise log-likelihood of each training trial: the ``log_likelihood`` group.

ArviZ's ``az.loo``, ``az.waic`` and ``az.compare`` read the log-likelihood of
each observation unit under each posterior draw. The unit here is a trial, the
level at which the model is exchangeable, and its log-likelihood is the model's
own:

* **feature counts**: the Dirichlet-multinomial of the trial's counts in each
  phase, ``DirMult(x_rp | conc_gp theta_gp)``, multinomial coefficient included,
  summed over the phases (a phase without steps contributes zero);
* **trajectory**: the *marginal* likelihood of the trial's positions under the
  hierarchical regression, its own coefficients integrated out. On each axis
  the trial's curve is ``X beta_r`` with ``beta_r ~ N(beta_g, s_trial^2 I)`` and
  noise ``N(0, s_noise^2)``, so its positions are jointly normal,

      y_r ~ N(X beta_g,  s_trial^2 X X' + s_noise^2 I),

  with the correlation along the curve in the covariance. It is evaluated from
  the trial's sufficient statistics ``X'X``, ``X'y``, ``y'y`` and one
  eigendecomposition of ``X'X``, so a draw costs a few operations per basis
  function, not per sample.

Variables (chain, draw, trial): ``counts_dir``, ``counts_ori``, ``position``
where the model has them, and ``total``, their sum (the one to give ``az.loo``:
``az.loo(idata, var_name="total")``). Under the Student-t likelihood the
trajectory term is the normal marginal with the same scales (the Student-t
marginal has no closed form).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import xarray as xr
from numpy.typing import NDArray
from scipy.special import gammaln

from motionpatterns import dims
from motionpatterns.model.data import COUNT_KINDS

if TYPE_CHECKING:
    from motionpatterns.model.builder import TaskLibrary

#: the name of the summed variable
TOTAL = "total"


def dirmult_trial_loglik(
    counts: NDArray, theta: NDArray, conc: NDArray, task_of_trial: NDArray
) -> NDArray[np.float64]:
    """Dirichlet-multinomial log-likelihood of each trial's counts, summed over phases.

    Parameters
    ----------
    counts : ndarray, (trial, phase, feature)
    theta : ndarray, (draw, task, phase, feature)
    conc : ndarray, (draw, task, phase)
    task_of_trial : ndarray, (trial,)

    Returns
    -------
    ndarray, (draw, trial)
    """
    x = np.asarray(counts, dtype=float)
    n = x.sum(axis=-1)  # (trial, phase)
    alpha = conc[:, task_of_trial, :, None] * theta[:, task_of_trial]  # (S, R, P, F)
    c = conc[:, task_of_trial]  # (S, R, P)
    with np.errstate(invalid="ignore"):  # zero counts of zero-probability classes: masked
        per_phase = (
            gammaln(n + 1.0)
            - gammaln(x + 1.0).sum(axis=-1)
            + gammaln(c)
            - gammaln(n + c)
            + np.sum(np.where(x > 0, gammaln(x + alpha) - gammaln(alpha), 0.0), axis=-1)
        )
    return np.where(n > 0, per_phase, 0.0).sum(axis=-1)


def marginal_normal_loglik(
    xtx: NDArray,
    xty: NDArray,
    yty: NDArray,
    n: int,
    beta: NDArray,
    s_trial: NDArray,
    s_noise: NDArray,
) -> NDArray[np.float64]:
    """Log-density of ``y ~ N(X beta, s_trial^2 X X' + s_noise^2 I)`` from sufficient statistics.

    With ``X'X = V diag(lam) V'``, the covariance has the eigenvalues
    ``s_trial^2 lam_j + s_noise^2`` on the columns of ``X V`` and ``s_noise^2`` on
    the other ``n - rank`` directions, so one eigendecomposition of ``X'X`` serves
    every draw; a rank-deficient ``X'X`` (fewer samples than basis functions, or
    basis functions without support among the samples) is exact too.

    Parameters
    ----------
    xtx : ndarray, (basis, basis)
        ``X'X`` of the trial's samples.
    xty : ndarray, (axis, basis)
        ``X'y`` per axis.
    yty : ndarray, (axis,)
        ``y'y`` per axis.
    n : int
        Number of samples.
    beta : ndarray, (draw, axis, basis)
        Task-curve coefficients.
    s_trial, s_noise : ndarray, (draw, axis)
        Trial-to-trial spread of the coefficients and the noise scale.

    Returns
    -------
    ndarray, (draw,)
        Summed over the axes.
    """
    lam, vec = np.linalg.eigh(np.asarray(xtx, dtype=float))
    keep = lam > max(float(lam[-1]), 0.0) * 1e-12 if lam.size else lam > 0
    lam, vec = lam[keep], vec[:, keep]
    s2, t2 = np.asarray(s_noise, float) ** 2, np.asarray(s_trial, float) ** 2  # (S, A)
    # residual statistics about the task curve: r = y - X beta
    xtx_beta = np.einsum("ij,saj->sai", xtx, beta)
    rtr = (
        yty[None]
        - 2.0 * np.einsum("ai,sai->sa", xty, beta)
        + np.einsum("sai,sai->sa", beta, xtx_beta)
    )
    # squared projections of r on the orthonormal columns X V / sqrt(lam)
    q2 = ((xty[None] - xtx_beta) @ vec) ** 2 / lam  # (S, A, rank)
    var = t2[..., None] * lam + s2[..., None]
    quad = np.sum(q2 / var, axis=-1) + np.maximum(rtr - q2.sum(axis=-1), 0.0) / s2
    logdet = np.sum(np.log(var), axis=-1) + (n - lam.size) * np.log(s2)
    out = -0.5 * (n * np.log(2.0 * np.pi) + logdet + quad)
    return np.asarray(out.sum(axis=-1), dtype=float)


def _stack(da: xr.DataArray) -> NDArray[np.float64]:
    """(chain, draw, ...) -> (chain * draw, ...)."""
    v = np.asarray(da.values, dtype=float)
    return v.reshape(-1, *v.shape[2:])


def log_likelihood(model: TaskLibrary) -> xr.Dataset:
    """The ``log_likelihood`` group of a fitted model (see the module docstring)."""
    post = model.posterior
    packed = model.packed
    n_chain, n_draw = post.sizes["chain"], post.sizes["draw"]
    trials = list(packed.coords[dims.TRIAL])
    out: dict[str, NDArray[np.float64]] = {}
    for kind, (name, _) in COUNT_KINDS.items():
        if kind not in packed.counts or f"theta_{kind}" not in post:
            continue
        theta = _stack(post[f"theta_{kind}"].transpose("chain", "draw", dims.TASK, dims.PHASE, ...))
        conc = _stack(post[f"conc_{kind}"].transpose("chain", "draw", dims.TASK, dims.PHASE))
        out[name] = dirmult_trial_loglik(packed.counts[kind], theta, conc, packed.task_of_trial)
    if packed.has_trajectory and "traj_task_coef" in post:
        out[dims.POSITION] = _trajectory(model)
    total = sum(out.values())
    assert not isinstance(total, int)
    out[TOTAL] = total
    coords = {"chain": post["chain"].values, "draw": post["draw"].values, dims.TRIAL: trials}
    return xr.Dataset(
        {
            k: (("chain", "draw", dims.TRIAL), v.reshape(n_chain, n_draw, len(trials)))
            for k, v in out.items()
        },
        coords=coords,
    )


def _trajectory(model: TaskLibrary) -> NDArray[np.float64]:
    post, packed = model.posterior, model.packed
    assert packed.trial_of_obs is not None and packed.y is not None
    x = model.local_design(packed)
    order = ("chain", "draw", dims.TASK, dims.AXIS)
    beta = _stack(post["traj_task_coef"].transpose(*order, ...))  # (S, G, A, B)
    s_trial = _stack(post["traj_trial_sd"].transpose(*order))
    s_noise = _stack(post["traj_noise_sd"].transpose(*order))
    n_trial = len(packed.coords[dims.TRIAL])
    out = np.zeros((beta.shape[0], n_trial))
    for r in range(n_trial):
        rows = packed.trial_of_obs == r
        xr_, yr = x[rows], np.asarray(packed.y[rows], dtype=float)
        g = int(packed.task_of_trial[r])
        out[:, r] = marginal_normal_loglik(
            xr_.T @ xr_,
            yr.T @ xr_,
            np.sum(yr * yr, axis=0),
            int(rows.sum()),
            beta[:, g],
            s_trial[:, g],
            s_noise[:, g],
        )
    return out
