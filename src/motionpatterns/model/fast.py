"""A fast approximate posterior of the model, without MCMC.

The same model as :mod:`motionpatterns.model.builder`, fitted by empirical Bayes
and closed forms, in milliseconds:

**Counts.** For task ``g`` and phase ``i`` the concentration ``conc[g, i]`` of
the Dirichlet-multinomial is estimated by maximising its marginal likelihood
over the trials (``theta`` at its pooled posterior mean), and its uncertainty by
a Laplace approximation on the log scale. Given ``conc = c``, trial ``r`` with
``n_r`` steps carries the information of ``n_r (1 + c) / (n_r + c)`` independent
steps (the design effect of the Dirichlet-multinomial), so that

    theta[g, i] | data, c  ~  Dirichlet(alpha_prior + sum_r x_r (1 + c) / (n_r + c)),

the conjugate Dirichlet posterior of down-weighted counts. Draws of ``conc``
and ``theta`` are taken jointly. With ``c -> infinity`` this is the exact
conjugate posterior of the pooled multinomial; with small ``c`` each trial
counts as about one observation of its own distribution, which is what keeps
beliefs honest when steps within a trial are correlated.

**Trajectory.** Each trial's curve is fitted by least squares on the model's
basis (exact continuity); the task curve's coefficients are the normal
posterior of their mean (a normal-normal model with the between-trial
covariance estimated from the trials), and the per-axis trial and noise scales
are their empirical values.

The result is an :class:`arviz.InferenceData` with the variables and dims of
the MCMC fit (``theta_*``, ``conc_*``, ``traj_task_coef``, ``traj_trial_sd``,
``traj_noise_sd``), so relevance, classification and the generalized trajectory
read both alike.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr
from scipy.optimize import minimize_scalar
from scipy.special import gammaln

from motionpatterns import dims
from motionpatterns._lazy import LazyModule
from motionpatterns.model import basis as _basis
from motionpatterns.model.data import BASIS, COUNT_KINDS, PackedData, pack_tasks

if TYPE_CHECKING:
    from arviz import InferenceData

    from motionpatterns.model.io import Groups

az = LazyModule("arviz")  # imported when an InferenceData is made

DEFAULT_FAST_CONFIG: dict[str, Any] = {
    "draws": 1000,
    "alpha_prior": 0.5,  # Dirichlet prior per class
    "log_conc_bounds": (np.log(0.3), np.log(3000.0)),
    "log_conc_prior_mu": np.log(10.0),  # weak prior on log conc, as in the MCMC model
    "log_conc_prior_sd": 2.0,
    "continuity": "C1",
    "segments_per_phase": 1,
}


def _dirmult_ll(x: np.ndarray, n: np.ndarray, alpha: np.ndarray) -> float:
    a = alpha.sum()
    return float(
        np.sum(gammaln(a) - gammaln(n + a) + (gammaln(x + alpha) - gammaln(alpha)).sum(-1))
    )


def _fit_conc(x: np.ndarray, cfg: Mapping[str, Any]) -> tuple[float, float, np.ndarray]:
    """Posterior mode and sd of log conc, and the pooled theta mean, for counts (trial, C)."""
    n = x.sum(-1)
    used = n > 0
    a0 = float(cfg["alpha_prior"])
    theta = (x.sum(0) + a0) / (x.sum() + a0 * x.shape[-1])
    mu, sd = float(cfg["log_conc_prior_mu"]), float(cfg["log_conc_prior_sd"])
    if not used.any():
        return mu, sd, theta
    xu, nu = x[used], n[used]

    def neg(logc: float) -> float:
        prior = 0.5 * ((logc - mu) / sd) ** 2
        return -_dirmult_ll(xu, nu, np.exp(logc) * theta) + prior

    lo, hi = cfg["log_conc_bounds"]
    res = minimize_scalar(neg, bounds=(lo, hi), method="bounded")
    m = float(res.x)
    h = 1e-3
    curv = (neg(m + h) - 2 * neg(m) + neg(m - h)) / h**2
    s = float(1.0 / np.sqrt(curv)) if curv > 1e-9 else sd
    return m, min(s, sd), theta


def _count_part(
    counts: np.ndarray, task_of_trial: np.ndarray, n_task: int, cfg: Mapping[str, Any], rng
) -> tuple[np.ndarray, np.ndarray]:
    """Draws of theta (S, G, P, C) and conc (S, G, P)."""
    s_draws = int(cfg["draws"])
    _, n_phase, n_class = counts.shape
    theta = np.empty((s_draws, n_task, n_phase, n_class))
    conc = np.empty((s_draws, n_task, n_phase))
    a0 = float(cfg["alpha_prior"])
    lo, hi = cfg["log_conc_bounds"]
    for g in range(n_task):
        xg = counts[task_of_trial == g].astype(float)
        for i in range(n_phase):
            x = xg[:, i, :]
            m, s, _ = _fit_conc(x, cfg)
            logc = np.clip(rng.normal(m, s, size=s_draws), lo, hi)
            c = np.exp(logc)
            n = x.sum(-1)
            w = (1.0 + c[:, None]) / (n[None, :] + c[:, None])  # (S, R)
            alpha = a0 + np.einsum("sr,rc->sc", w, x)
            g_draw = rng.standard_gamma(alpha)
            theta[:, g, i, :] = g_draw / g_draw.sum(-1, keepdims=True)
            conc[:, g, i] = c
    return theta, conc


def mean_draws(
    mean: np.ndarray, dev: np.ndarray, df: int, n: int, draws: int, rng: np.random.Generator
) -> np.ndarray:
    """Draws (draw, axis, basis) of a mean curve's normal posterior.

    ``mean`` (axis, basis) is the mean of ``n`` trials' coefficients and ``dev``
    (trial, axis, basis) their deviations; the covariance of the mean is
    ``dev' dev / df / n`` per axis (a tiny ridge keeps it positive definite).
    """
    nb = mean.shape[-1]
    out = np.empty((draws, *mean.shape))
    for a in range(mean.shape[0]):
        cov = (dev[:, a, :].T @ dev[:, a, :]) / df / n
        cov += np.eye(nb) * 1e-10 * (1.0 + np.trace(cov))
        out[:, a, :] = rng.multivariate_normal(mean[a], cov, size=draws)
    return out


def _trajectory_part(
    packed: PackedData, cfg: Mapping[str, Any], rng
) -> dict[str, tuple[tuple[str, ...], np.ndarray]]:
    assert packed.phase_bounds is not None and packed.y is not None
    assert packed.t_obs is not None and packed.trial_of_obs is not None
    s_draws = int(cfg["draws"])
    cont = str(cfg["continuity"])
    k = int(cfg["segments_per_phase"])
    n_task = len(packed.coords[dims.TASK])
    n_axis = packed.y.shape[1]
    edges = [_basis.segment_edges(b, k) for b in packed.phase_bounds]
    nb = _basis.n_basis(len(edges[0]) - 1, cont)
    coef = np.empty((s_draws, n_task, n_axis, nb))
    trial_sd = np.empty((s_draws, n_task, n_axis))
    noise_sd = np.empty((s_draws, n_task, n_axis))
    for g in range(n_task):
        obs = np.isin(packed.trial_of_obs, np.flatnonzero(packed.task_of_trial == g))
        obs &= np.all(np.isfinite(packed.y), axis=1)
        t, y, trial = packed.t_obs[obs], packed.y[obs], packed.trial_of_obs[obs]
        b = _basis.trial_coefficients(t, y, trial, edges[g], cont)  # (R, A, B)
        row = np.searchsorted(np.unique(trial), trial)
        fitted = np.einsum("ob,oab->oa", _basis.design(t, edges[g], cont), b[row])
        mean = b.mean(0)
        n_r = b.shape[0]
        dev = b - mean
        noise = np.sqrt(np.mean((y - fitted) ** 2, axis=0))
        spread = np.sqrt(np.mean(np.sum(dev**2, axis=-1), axis=0) / max(nb, 1))
        coef[:, g] = mean_draws(mean, dev, max(n_r - 1, 1), n_r, s_draws, rng)
        trial_sd[:, g, :] = spread
        noise_sd[:, g, :] = noise
    return {
        "traj_task_coef": ((dims.TASK, dims.AXIS, BASIS), coef),
        "traj_trial_sd": ((dims.TASK, dims.AXIS), trial_sd),
        "traj_noise_sd": ((dims.TASK, dims.AXIS), noise_sd),
    }


def fit_fast(
    tasks: Mapping[str, xr.Dataset],
    random_seed: int | None = None,
    config: Mapping[str, Any] | None = None,
    *,
    inference_data: bool = True,
) -> tuple[InferenceData | Groups, PackedData]:
    """Approximate posterior of all tasks (see the module docstring).

    Parameters
    ----------
    tasks : mapping of str to xarray.Dataset
        The tasks' model inputs, as for :meth:`TaskLibrary.fit`.
    random_seed : int, optional
        Seed of the draws.
    config : dict, optional
        Overrides of :data:`DEFAULT_FAST_CONFIG`.
    inference_data : bool
        Return an :class:`arviz.InferenceData` (default); False returns the
        same groups as :class:`motionpatterns.model.io.Groups` without importing
        ArviZ (what a model holds until its ``idata`` is asked for).

    Returns
    -------
    (arviz.InferenceData or Groups, PackedData)
        One chain of ``draws`` draws, and the packed inputs.
    """
    cfg = {**DEFAULT_FAST_CONFIG, **dict(config or {})}
    rng = np.random.default_rng(random_seed)
    packed = pack_tasks(tasks)
    c = packed.coords
    n_task = len(c[dims.TASK])
    post: dict[str, xr.DataArray] = {}
    base = {"chain": [0], "draw": np.arange(int(cfg["draws"]))}
    for kind, (_, fdim) in COUNT_KINDS.items():
        if kind not in packed.counts:
            continue
        theta, conc = _count_part(packed.counts[kind], packed.task_of_trial, n_task, cfg, rng)
        post[f"theta_{kind}"] = xr.DataArray(
            theta[None],
            dims=("chain", "draw", dims.TASK, dims.PHASE, fdim),
            coords={**base, dims.TASK: c[dims.TASK], dims.PHASE: c[dims.PHASE], fdim: c[fdim]},
        )
        post[f"conc_{kind}"] = xr.DataArray(
            conc[None],
            dims=("chain", "draw", dims.TASK, dims.PHASE),
            coords={**base, dims.TASK: c[dims.TASK], dims.PHASE: c[dims.PHASE]},
        )
    if packed.has_trajectory:
        for name, (d, values) in _trajectory_part(packed, cfg, rng).items():
            coords = {**base, dims.TASK: c[dims.TASK], dims.AXIS: c[dims.AXIS]}
            post[name] = xr.DataArray(values[None], dims=("chain", "draw", *d), coords=coords)
    posterior = xr.Dataset(
        post, attrs={"sampler": "fast", "random_seed": -1 if random_seed is None else random_seed}
    )
    from motionpatterns.model.io import Groups

    groups = Groups(
        {
            "posterior": posterior,
            "observed_data": packed.observed_dataset(),
            "constant_data": packed.constant_dataset(),
        }
    )
    return (groups.to_arviz() if inference_data else groups), packed
