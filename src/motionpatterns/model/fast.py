"""A fast approximate posterior of the model, without MCMC.

The same hierarchical model as :mod:`motionpatterns.model.builder`, with its
hyperparameters at empirical-Bayes modes and closed forms below them, in well
under a second per task (NUTS, the default, integrates over everything; how far
the two are apart is measured by ``benchmarks/bench_fast_vs_nuts.py``):

**Counts.** For task ``g`` and phase ``i``, trial ``r`` with ``n_r`` steps
carries the information of ``n_r (1 + c) / (n_r + c)`` independent steps given
the concentration ``conc = c`` (the design effect of the Dirichlet-multinomial);
its counts down-weighted so are the *effective counts*.

1. ``conc_mu``, the location shared by every ``log conc``, is the normal-normal
   posterior mode given each (task, phase)'s ``log conc`` (each maximising its
   Dirichlet-multinomial marginal likelihood with ``theta`` at the pooled mean);
   then each ``log conc[g, i]`` gets its Laplace posterior under the model's
   prior ``Normal(conc_mu, conc_log_sd)``.
2. ``base`` (per phase, shared by the tasks) and ``kappa0`` start at the
   posterior mode of the tasks' effective counts with ``theta`` integrated out
   under the model's priors ``Dirichlet(base_alpha)`` and
   ``LogNormal(kappa0_log_mu, kappa0_log_sd)``.
3. Given them, each (task, phase) draws ``log conc`` from its Laplace posterior
   (widened) and ``theta | conc`` from the conjugate

       Dirichlet(kappa0 * base[i] + sum_r x_r (1 + c) / (n_r + c)),

   and these proposals are resampled in proportion to the model's exact
   posterior (Dirichlet prior, log-normal ``conc``, Dirichlet-multinomial of every
   trial) over the proposal density. The design effect alone misjudges trials
   whose steps split between classes (a hand turning between two grasps); the
   resampling corrects it.
4. ``base`` and ``kappa0`` are refined by a few steps of expectation-maximisation:
   the mode of the Dirichlet prior given the draws' expected ``log theta``, then
   new draws.
5. Their uncertainty: ``hyper_draws`` (25) values of ``base`` and ``kappa0`` are
   drawn from the Laplace approximation of their posterior given the effective
   counts (a normal on the softmax logits and ``log kappa0`` at the estimate, its
   precision the curvature there: :func:`_laplace_draws`), and the draws of step 3
   are made in as many groups, each under its own values. On the embedded data
   this halves the distance to NUTS in the probability of relevance and in the
   beliefs (``benchmarks/bench_fast_vs_nuts.py``, ARCHITECTURE.md).

What this leaves out is the uncertainty of ``conc_mu`` (plugged in) and the
non-normal shape of the hyperparameters' posterior, which NUTS integrates over.

The hyperparameters are stored in the posterior as draws (``base_*``,
``kappa0_*``; ``conc_mu_*`` constant): a task added later
(:meth:`TaskLibrary.add_task`) is fitted under their posterior means, as NUTS does.

**Trajectory.** Each trial's curve is fitted by least squares on the model's
basis (exact continuity); the task curve's coefficients are the normal
posterior of their mean (a normal-normal model with the between-trial
covariance estimated from the trials), and the per-axis trial and noise scales
have the scaled inverse chi-square posteriors of their sums of squares (a flat
prior on ``log sd``; ``(R - 1) B`` and ``N - R B`` degrees of freedom for ``R``
trials, ``B`` basis functions and ``N`` samples), so they carry their uncertainty.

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
from scipy.special import gammaln, softmax

from motionpatterns import dims
from motionpatterns._lazy import LazyModule
from motionpatterns.model import basis as _basis
from motionpatterns.model.data import BASIS, COUNT_KINDS, SCALE_FLOOR, PackedData, pack_tasks

if TYPE_CHECKING:
    from arviz import InferenceData

    from motionpatterns.model.io import Groups

az = LazyModule("arviz")  # imported when an InferenceData is made

DEFAULT_FAST_CONFIG: dict[str, Any] = {
    "draws": 1000,
    "alpha_prior": 0.5,  # Dirichlet prior per class of a task alone (unknown detection)
    "log_conc_bounds": (np.log(1e-3), np.log(1e4)),
    "log_conc_prior_mu": np.log(10.0),  # weak prior on log conc of a task alone
    "log_conc_prior_sd": 2.0,
    "continuity": "C1",
    "segments_per_phase": 1,
    # the model's priors (DEFAULT_MODEL_CONFIG), whose hyperparameters are estimated
    "base_alpha": 1.0,
    "kappa0_log_mu": np.log(20.0),
    "kappa0_log_sd": 0.5,
    "conc_log_mu": np.log(10.0),
    "conc_log_mu_sd": 1.0,
    "conc_log_sd": 0.75,
    # importance resampling of each (task, phase)'s proposals to its exact posterior
    "proposals_per_draw": 4,
    "proposal_widening": 1.5,
    # expectation-maximisation steps of the shared base and kappa0
    "em_steps": 3,
    # draws of base and kappa0 from their Laplace approximation (0: plugged in)
    "hyper_draws": 25,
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

    # imported here: scipy.optimize takes 0.35 s to import, and classifying (which
    # reads mean_draws from this module) never fits
    from scipy.optimize import minimize_scalar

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


def _hyper_values(params: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, float, float]:
    """``base`` (phase, class), ``kappa0`` and ``log kappa0`` from the unconstrained point.

    ``params`` holds the softmax logits of ``base``, phase by phase, then ``log kappa0``.
    """
    return (
        softmax(params[:-1].reshape(shape), axis=-1),
        float(np.exp(params[-1])),
        float(params[-1]),
    )


def _hyper_neg_log_posterior(
    loglik: float,
    d_a: np.ndarray,
    d_k: float,
    base: np.ndarray,
    kappa0: float,
    log_kappa0: float,
    cfg: Mapping[str, Any],
) -> tuple[float, np.ndarray]:
    """Negative log posterior of the unconstrained ``base`` and ``kappa0``, with its gradient.

    ``loglik`` is the log-likelihood, ``d_a`` its gradient in ``a = kappa0 * base``
    (phase, class) and ``d_k`` its gradient in ``kappa0`` other than through ``a``.
    The priors are the model's: ``base_i ~ Dirichlet(base_alpha)`` (with the
    softmax Jacobian, which keeps every entry positive) and ``log kappa0 ~
    Normal(kappa0_log_mu, kappa0_log_sd)``.
    """
    alpha = float(cfg["base_alpha"])
    mu, sd = float(cfg["kappa0_log_mu"]), float(cfg["kappa0_log_sd"])
    lp = loglik + alpha * float(np.log(base).sum()) - 0.5 * ((log_kappa0 - mu) / sd) ** 2
    d_b = kappa0 * d_a + alpha / base
    d_z = base * (d_b - (d_b * base).sum(-1, keepdims=True))
    d_logk = kappa0 * (float((d_a * base).sum()) + d_k) - (log_kappa0 - mu) / sd**2
    return -lp, -np.concatenate([d_z.ravel(), [d_logk]])


def _hyper_mode(
    objective: Any, start: np.ndarray, args: tuple[Any, ...], shape: tuple[int, int]
) -> tuple[np.ndarray, float]:
    """``base`` and ``kappa0`` where ``objective`` (value, gradient) is least, from ``start``."""
    from scipy.optimize import minimize

    res = minimize(objective, start, args=args, jac=True, method="L-BFGS-B")
    base, kappa0, _ = _hyper_values(res.x, shape)
    return base, kappa0


def _dirichlet_prior_objective(
    params: np.ndarray, x_eff: np.ndarray, present: np.ndarray, cfg: Mapping[str, Any]
) -> tuple[float, np.ndarray]:
    """Negative log posterior of (softmax logits of ``base``, ``log kappa0``), and its gradient.

    See :func:`_dirichlet_prior_map`; ``params`` is ``(phase * class + 1,)``.
    """
    from scipy.special import digamma

    w = present[:, :, None].astype(float)
    n_eff = x_eff.sum(-1)
    b, k, logk = _hyper_values(params, x_eff.shape[1:])
    a = k * b  # (phase, class)
    ll = float(((gammaln(a[None] + x_eff) - gammaln(a[None])) * w).sum())
    ll += float(np.sum((gammaln(k) - gammaln(k + n_eff)) * present))
    d_a = ((digamma(a[None] + x_eff) - digamma(a[None])) * w).sum(0)  # (phase, class)
    d_k = float(np.sum((digamma(k) - digamma(k + n_eff)) * present))
    return _hyper_neg_log_posterior(ll, d_a, d_k, b, k, logk, cfg)


def _dirichlet_prior_map(
    x_eff: np.ndarray,
    present: np.ndarray,
    cfg: Mapping[str, Any],
) -> tuple[np.ndarray, float]:
    """Posterior mode of the shared ``base`` (phase, class) and ``kappa0`` (empirical Bayes).

    ``x_eff`` (task, phase, class) are the tasks' effective counts (each trial
    down-weighted by the Dirichlet-multinomial design effect) and ``present``
    (task, phase) marks the phases a task has. With ``theta[g, i] ~
    Dirichlet(kappa0 * base[i])`` integrated out, the effective counts of task
    ``g`` in phase ``i`` have the Dirichlet-multinomial marginal likelihood
    ``B(kappa0 base_i + x) / B(kappa0 base_i)``; this is maximised with the
    model's priors (:func:`_hyper_neg_log_posterior`) on the unconstrained scale
    (softmax logits of ``base``, ``log kappa0``).
    """
    _, n_phase, n_class = x_eff.shape
    start = np.concatenate([np.zeros(n_phase * n_class), [float(cfg["kappa0_log_mu"])]])
    return _hyper_mode(_dirichlet_prior_objective, start, (x_eff, present, cfg), (n_phase, n_class))


def _conc_location_map(modes: np.ndarray, sds: np.ndarray, cfg: Mapping[str, Any]) -> float:
    """Posterior mode of the shared ``conc_mu`` given each (task, phase)'s ``log conc``.

    The normal-normal posterior of ``conc_mu ~ Normal(conc_log_mu, conc_log_mu_sd)``
    whose (task, phase) values ``log conc ~ Normal(conc_mu, conc_log_sd)`` are known
    up to their Laplace standard deviations ``sds``.
    """
    prec0 = 1.0 / float(cfg["conc_log_mu_sd"]) ** 2
    prec = 1.0 / (float(cfg["conc_log_sd"]) ** 2 + sds**2)
    num = float(cfg["conc_log_mu"]) * prec0 + float(np.sum(prec * modes))
    return num / (prec0 + float(prec.sum()))


def _hierarchical_count_part(
    counts: np.ndarray,
    task_of_trial: np.ndarray,
    n_task: int,
    cfg: Mapping[str, Any],
    rng: np.random.Generator,
    fixed: Mapping[str, Any] | None = None,
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Draws of theta (S, G, P, C) and conc (S, G, P) under the model's shared priors.

    The model's hierarchy, with its hyperparameters at their empirical-Bayes
    modes: ``conc_mu`` from the tasks' concentrations (:func:`_conc_location_map`),
    ``base`` and ``kappa0`` from the tasks' effective counts
    (:func:`_dirichlet_prior_map`); or, in ``fixed``, the values of a library a
    task is added to (``{"base": (P, C), "kappa0": float, "conc_mu": float}``).
    Given them, ``log conc[g, i]`` has its Laplace posterior under ``Normal(conc_mu,
    conc_log_sd)`` and ``theta[g, i] | conc`` the conjugate ``Dirichlet(kappa0 *
    base[i] + effective counts)``: the proposals of :func:`_draw_theta_conc`,
    resampled to the exact posterior given the hyperparameters. ``base`` and
    ``kappa0`` start at the mode of the effective counts' marginal likelihood and
    are refined by ``em_steps`` steps of expectation-maximisation on the draws of
    ``theta`` (:func:`_dirichlet_mstep`).
    """
    s_draws = int(cfg["draws"])
    _, n_phase, n_class = counts.shape
    xs = [counts[task_of_trial == g].astype(float) for g in range(n_task)]
    present = np.array([[bool(x[:, i].sum() > 0) for i in range(n_phase)] for x in xs])
    if fixed is None:
        # first the concentrations under a wide prior, for the location they share
        wide = {**cfg, "log_conc_prior_mu": cfg["conc_log_mu"], "log_conc_prior_sd": 2.0}
        first = [[_fit_conc(x[:, i, :], wide)[:2] for i in range(n_phase)] for x in xs]
        m0 = np.array([[m for m, _ in row] for row in first])
        s0 = np.array([[s for _, s in row] for row in first])
        conc_mu = _conc_location_map(m0[present], s0[present], cfg)
    else:
        conc_mu = float(fixed["conc_mu"])
    tight = {**cfg, "log_conc_prior_mu": conc_mu, "log_conc_prior_sd": cfg["conc_log_sd"]}
    fits = [[_fit_conc(x[:, i, :], tight)[:2] for i in range(n_phase)] for x in xs]
    m = np.array([[mi for mi, _ in row] for row in fits])
    s = np.array([[si for _, si in row] for row in fits])

    def effective(x: np.ndarray, c: np.ndarray) -> np.ndarray:
        n = x.sum(-1)  # (R,)
        w = (1.0 + c[..., None]) / (n + c[..., None])  # (..., R)
        return np.einsum("...r,rc->...c", w, x)

    if fixed is None:
        x_eff = np.stack(
            [
                np.stack([effective(x[:, i, :], np.exp(m[g, i])) for i in range(n_phase)])
                for g, x in enumerate(xs)
            ]
        )
        base, kappa0 = _dirichlet_prior_map(x_eff, present, cfg)
    else:
        base, kappa0 = np.asarray(fixed["base"], dtype=float), float(fixed["kappa0"])
    draw = {
        "xs": xs,
        "m": m,
        "s": s,
        "conc_mu": conc_mu,
        "effective": effective,
        "shape": (s_draws, n_task, n_phase, n_class),
    }
    if fixed is None:
        # expectation-maximisation: the hyperparameters' mode under the exact
        # Dirichlet-multinomial, from the draws of theta it implies
        for _ in range(int(cfg["em_steps"])):
            theta, _ = _draw_theta_conc(draw, base, kappa0, cfg, rng)
            elog = np.log(theta).mean(0)  # (G, P, C)
            base, kappa0 = _dirichlet_mstep(elog, present, cfg, base, kappa0)
    n_hyper = min(int(cfg["hyper_draws"]), s_draws) if fixed is None else 0
    hyper = [(base, kappa0)]  # plugged in: a library's fixed values, or hyper_draws 0
    if n_hyper >= 1:
        # their uncertainty: groups of draws, each under its own base and kappa0 drawn from
        # the Laplace approximation of their posterior given the effective counts
        args = (x_eff, present, cfg)
        hyper = _laplace_draws(_dirichlet_prior_objective, base, kappa0, args, n_hyper, rng)
    sizes = np.diff(np.linspace(0, s_draws, len(hyper) + 1).round().astype(int))
    parts = []
    for (b, k), size in zip(hyper, sizes, strict=True):
        sub = {**draw, "shape": (int(size), n_task, n_phase, n_class)}
        th, cc = _draw_theta_conc(sub, b, k, cfg, rng)
        parts.append((th, cc, np.broadcast_to(b, (int(size), *b.shape)), np.full(int(size), k)))
    theta, conc, bases, kappas = (np.concatenate(p) for p in zip(*parts, strict=True))
    return theta, conc, {"base": bases, "kappa0": kappas, "conc_mu": conc_mu}


def _laplace_draws(
    objective: Any,
    base: np.ndarray,
    kappa0: float,
    args: tuple[Any, ...],
    n: int,
    rng: np.random.Generator,
    step: float = 1e-4,
) -> list[tuple[np.ndarray, float]]:
    """``n`` draws of ``base`` and ``kappa0`` from a normal on their unconstrained scale.

    Centred at the estimate (softmax logits ``log base``, ``log kappa0``), with
    the precision the curvature of ``objective`` (the negative log posterior)
    there, by central differences of its gradient. A common shift of a phase's
    logits leaves ``base`` unchanged and has no curvature: such directions (and
    any other without positive curvature) are left at the estimate.
    """
    x0 = np.concatenate([np.log(base).ravel(), [np.log(kappa0)]])
    hess = np.empty((x0.size, x0.size))
    for j in range(x0.size):
        e = np.zeros(x0.size)
        e[j] = step
        hess[j] = (objective(x0 + e, *args)[1] - objective(x0 - e, *args)[1]) / (2 * step)
    lam, vec = np.linalg.eigh(0.5 * (hess + hess.T))
    keep = lam > 1e-8 * max(float(lam.max()), 1e-300)
    z = rng.standard_normal((n, int(keep.sum())))
    xs = x0 + (z / np.sqrt(lam[keep])) @ vec[:, keep].T
    return [_hyper_values(x, base.shape)[:2] for x in xs]


def _draw_theta_conc(
    draw: Mapping[str, Any],
    base: np.ndarray,
    kappa0: float,
    cfg: Mapping[str, Any],
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Draws of theta (S, G, P, C) and conc (S, G, P) given the hyperparameters.

    Proposals: ``log conc`` from its Laplace posterior (widened), ``theta | conc``
    from the conjugate Dirichlet of the effective counts; resampled in proportion
    to the exact posterior given the hyperparameters over the proposal density.
    """
    s_draws, n_task, n_phase, n_class = draw["shape"]
    lo, hi = cfg["log_conc_bounds"]
    theta = np.empty((s_draws, n_task, n_phase, n_class))
    conc = np.empty((s_draws, n_task, n_phase))
    n_prop = int(cfg["proposals_per_draw"]) * s_draws
    spread = float(cfg["proposal_widening"])
    for g, x in enumerate(draw["xs"]):
        for i in range(n_phase):
            xi = x[:, i, :]
            a_prior = kappa0 * base[i]
            mi, si = draw["m"][g, i], spread * draw["s"][g, i]
            logc = np.clip(rng.normal(mi, si, size=n_prop), lo, hi)
            c = np.exp(logc)
            alpha = a_prior + draw["effective"](xi, c)  # (M, C)
            g_draw = rng.standard_gamma(alpha)
            th = np.maximum(g_draw / g_draw.sum(-1, keepdims=True), 1e-300)
            log_q = _dirichlet_logpdf(th, alpha) - 0.5 * ((logc - mi) / si) ** 2
            log_p = _exact_log_posterior(th, logc, xi, a_prior, draw["conc_mu"], cfg)
            pick = _resample(log_p - log_q, s_draws, rng)
            theta[:, g, i, :] = th[pick]
            conc[:, g, i] = c[pick]
    return theta, conc


def _dirichlet_mstep_objective(
    params: np.ndarray, elog: np.ndarray, present: np.ndarray, cfg: Mapping[str, Any]
) -> tuple[float, np.ndarray]:
    """Negative expected log posterior of the unconstrained ``base``, ``kappa0``; gradient.

    See :func:`_dirichlet_mstep`; ``elog`` (task, phase, class) is the expected ``log theta``.
    """
    from scipy.special import digamma

    w = present[:, :, None].astype(float)
    n_present = float(present.sum())
    lsum = (elog * w).sum(0)  # (P, C)
    nrow = w.sum(0)  # (P, 1)
    b, k, logk = _hyper_values(params, elog.shape[1:])
    a = k * b
    ll = n_present * float(gammaln(k)) - float((nrow * gammaln(a)).sum())
    ll += float((a * lsum).sum())
    d_a = lsum - nrow * digamma(a)
    return _hyper_neg_log_posterior(ll, d_a, n_present * float(digamma(k)), b, k, logk, cfg)


def _dirichlet_mstep(
    elog: np.ndarray,
    present: np.ndarray,
    cfg: Mapping[str, Any],
    base: np.ndarray,
    kappa0: float,
) -> tuple[np.ndarray, float]:
    """Mode of ``base`` and ``kappa0`` given the tasks' expected ``log theta`` (G, P, C).

    Maximises ``sum_{g,i} E[log Dirichlet(theta[g, i] | kappa0 base[i])]`` over the
    phases each task has, with the priors of :func:`_hyper_neg_log_posterior`, on
    the same unconstrained scale, starting from ``base`` and ``kappa0``.
    """
    start = np.concatenate([np.log(np.maximum(base, 1e-300)).ravel(), [np.log(kappa0)]])
    return _hyper_mode(_dirichlet_mstep_objective, start, (elog, present, cfg), base.shape)


def _dirichlet_logpdf(x: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """log Dirichlet(x | alpha) for rows of ``x`` and ``alpha`` (..., C)."""
    return gammaln(alpha.sum(-1)) - gammaln(alpha).sum(-1) + ((alpha - 1.0) * np.log(x)).sum(-1)


def _exact_log_posterior(
    theta: np.ndarray,
    log_conc: np.ndarray,
    x: np.ndarray,
    a_prior: np.ndarray,
    conc_mu: float,
    cfg: Mapping[str, Any],
) -> np.ndarray:
    """The model's log posterior density of (theta, log conc) of one task and phase.

    ``theta`` (M, C) and ``log_conc`` (M,) given the trials' counts ``x`` (R, C),
    the prior ``theta ~ Dirichlet(a_prior)`` and ``log conc ~ Normal(conc_mu,
    conc_log_sd)``; the Dirichlet-multinomial likelihood summed over the nonzero
    counts only (a zero count contributes nothing), up to a constant.
    """
    c = np.exp(log_conc)
    n = x.sum(-1)
    used = n > 0
    sd = float(cfg["conc_log_sd"])
    lp = _dirichlet_logpdf(theta, a_prior[None, :]) - 0.5 * ((log_conc - conc_mu) / sd) ** 2
    if not used.any():
        return lp
    ll = np.sum(gammaln(c[:, None]) - gammaln(n[used][None, :] + c[:, None]), axis=-1)
    r, k = np.nonzero(x)
    a = c[:, None] * theta[:, k]  # (M, nonzero)
    ll += np.sum(gammaln(x[r, k][None, :] + a) - gammaln(a), axis=-1)
    return lp + ll


def _resample(log_w: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` draws resampled systematically in proportion to ``exp(log_w)``."""
    w = np.exp(log_w - np.max(log_w))
    cdf = np.cumsum(w / w.sum())
    u = (rng.random() + np.arange(n)) / n
    idx = np.searchsorted(cdf, u)
    return np.minimum(idx, len(log_w) - 1)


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
        coef[:, g] = mean_draws(mean, dev, max(n_r - 1, 1), n_r, s_draws, rng)
        # the spreads' posteriors under a flat prior on log sd: scaled inverse chi-square; an
        # axis that never moves keeps a spread of SCALE_FLOOR (as the sampled model's
        # standardisation does), not 0
        df_trial = max((n_r - 1) * nb, 1)
        df_noise = max(len(y) - n_r * nb, 1)
        ss_noise = np.maximum(np.sum((y - fitted) ** 2, axis=0), SCALE_FLOOR**2 * df_noise)
        ss_trial = np.maximum(np.sum(dev**2, axis=(0, 2)), SCALE_FLOOR**2 * df_trial)
        trial_sd[:, g, :] = np.sqrt(ss_trial / rng.chisquare(df_trial, (s_draws, n_axis)))
        noise_sd[:, g, :] = np.sqrt(ss_noise / rng.chisquare(df_noise, (s_draws, n_axis)))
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
    shared: Mapping[str, Any] | None = None,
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
    shared : mapping, optional
        Values of the shared hyperparameters (``base_dir``, ``kappa0_dir``,
        ``conc_mu_dir``, and the same for ``ori``) to use instead of estimating
        them: those of a library the tasks are added to.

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
        fixed = None
        if shared is not None and f"base_{kind}" in shared:
            fixed = {v: shared[f"{v}_{kind}"] for v in ("base", "kappa0", "conc_mu")}
        theta, conc, hyper = _hierarchical_count_part(
            packed.counts[kind], packed.task_of_trial, n_task, cfg, rng, fixed
        )
        n_draws = theta.shape[0]
        bases, kappas = hyper["base"], hyper["kappa0"]  # (draw, phase, class), (draw,)
        post[f"base_{kind}"] = xr.DataArray(
            np.asarray(bases)[None].copy(),
            dims=("chain", "draw", dims.PHASE, fdim),
            coords={**base, dims.PHASE: c[dims.PHASE], fdim: c[fdim]},
        )
        post[f"kappa0_{kind}"] = xr.DataArray(
            np.asarray(kappas, dtype=float)[None], dims=("chain", "draw"), coords=base
        )
        post[f"conc_mu_{kind}"] = xr.DataArray(
            np.full((1, n_draws), float(hyper["conc_mu"])), dims=("chain", "draw"), coords=base
        )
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
