"""Exact Dirichlet posterior of pooled counts, and NUTS agreeing with it."""

from __future__ import annotations

import arviz as az
import numpy as np
import pymc as pm
import pytest
import xarray as xr

from motionpatterns import dims
from motionpatterns.model import conjugate_direction_posterior
from motionpatterns.model.distributions import dirichlet_rv


def _counts(seed: int = 0) -> xr.DataArray:
    rng = np.random.default_rng(seed)
    p = rng.dirichlet(np.ones(9), size=3)
    counts = np.stack([[rng.multinomial(25, p[i]) for i in range(3)] for _ in range(8)])
    return xr.DataArray(
        counts,
        dims=(dims.TRIAL, dims.PHASE, dims.DIRECTION),
        coords={dims.PHASE: ["a", "b", "c"], dims.DIRECTION: [f"d{k}" for k in range(9)]},
    )


def test_exact_posterior_parameters_and_draws() -> None:
    counts = _counts()
    post = conjugate_direction_posterior(counts, alpha=0.5)
    np.testing.assert_allclose(post.alpha.values, counts.sum(dims.TRIAL).values + 0.5)
    assert post.alpha.dims == (dims.PHASE, dims.DIRECTION)
    draws = post.draw(4000, seed=1)
    assert draws.dims == (dims.SAMPLE, dims.PHASE, dims.DIRECTION)
    np.testing.assert_allclose(draws.sum(dims.DIRECTION).values, 1.0)
    np.testing.assert_allclose(draws.mean(dims.SAMPLE).values, post.mean.values, atol=0.01)
    raw = conjugate_direction_posterior(counts.values.sum(axis=0), alpha=1.0)
    np.testing.assert_allclose(raw.alpha.values, counts.sum(dims.TRIAL).values + 1.0)
    with pytest.raises(ValueError):
        conjugate_direction_posterior(counts, alpha=0.0)


def _sparse_counts() -> tuple[xr.DataArray, np.ndarray]:
    """Few counts over many classes and a small, uneven prior: the model's hard case.

    Phase ``c`` has no steps at all (a phase the task does not have), so its
    posterior is the prior.
    """
    rng = np.random.default_rng(7)
    alpha = np.full((3, 9), 0.05)
    alpha[:, :3] = [1.5, 0.6, 0.2]
    p = rng.dirichlet(np.full(9, 0.4), size=3)
    counts = np.stack([[rng.multinomial(6, p[i]) for i in range(3)] for _ in range(4)])
    counts[:, 2] = 0
    da = xr.DataArray(
        counts,
        dims=(dims.TRIAL, dims.PHASE, dims.DIRECTION),
        coords={dims.PHASE: ["a", "b", "c"], dims.DIRECTION: [f"d{k}" for k in range(9)]},
    )
    return da, alpha


@pytest.mark.slow
def test_nuts_on_the_model_dirichlet_agrees_with_exact_posterior() -> None:
    """NUTS on the model's Dirichlet (normalised Gammas, non-centred) with a fixed concentration.

    With a fixed ``alpha`` and multinomial counts the posterior is exactly
    ``Dirichlet(alpha + pooled counts)`` (:func:`conjugate_direction_posterior`).
    The sampled posterior means must lie within 4 Monte-Carlo standard errors
    (from the bulk ESS) of the exact means for at least 95 % of the entries, and
    the exact mean inside the 94 % HDI for at least 90 %; the posterior standard
    deviations agree (see the tolerance below) and no transition diverges. (With
    the centred form, ``noncentered`` 0, the tiny-``alpha`` entries diverge.)
    """
    counts, alpha = _sparse_counts()
    exact = conjugate_direction_posterior(counts, alpha=alpha)
    coords = {"phase": counts.phase.values, "direction": counts.direction.values}
    with pm.Model(coords=coords):
        theta = dirichlet_rv("theta", alpha, np.ones(alpha.shape), ("phase", "direction"))
        pm.Deterministic("theta", theta, dims=("phase", "direction"))
        pm.Multinomial(
            "y", n=counts.sum(dims.DIRECTION).values, p=theta[None], observed=counts.values
        )
        idata = pm.sample(
            draws=1000,
            tune=1000,
            chains=2,
            cores=1,
            random_seed=4,
            target_accept=0.9,
            progressbar=False,
            compute_convergence_checks=False,
        )
    _check_against_exact(idata, exact)


def _check_against_exact(idata: az.InferenceData, exact) -> None:
    post = idata.posterior[["theta"]]
    mean = post["theta"].mean(("chain", "draw")).values
    sd = post["theta"].std(("chain", "draw")).values
    mcse = sd / np.sqrt(az.ess(post, method="bulk")["theta"].values)
    a = exact.alpha.values
    a0 = a.sum(-1, keepdims=True)
    exact_mean = exact.mean.values
    exact_sd = np.sqrt(exact_mean * (1.0 - exact_mean) / (a0 + 1.0))
    err = np.abs(mean - exact_mean)
    assert (err <= 4.0 * mcse + 1e-4).mean() >= 0.95, np.max(err / mcse)
    hdi = az.hdi(post, hdi_prob=0.94)["theta"]
    inside = (hdi.sel(hdi="lower").values <= exact_mean) & (
        exact_mean <= hdi.sel(hdi="higher").values
    )
    assert inside.mean() >= 0.90
    # the standard deviation of a tiny-alpha entry (Beta(0.05, 30)-like, mostly near 0
    # with rare large values) is itself noisy: each within 35 %, on average within 8 %
    np.testing.assert_allclose(sd, exact_sd, rtol=0.35)
    assert abs(float(np.mean(sd / exact_sd)) - 1.0) < 0.08
    assert int(idata.sample_stats["diverging"].sum()) == 0
