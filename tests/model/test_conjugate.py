"""Exact Dirichlet posterior of pooled counts, and NUTS agreeing with it."""

from __future__ import annotations

import arviz as az
import numpy as np
import pymc as pm
import pytest
import xarray as xr

from motionpatterns import dims
from motionpatterns.model import conjugate_direction_posterior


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


@pytest.mark.slow
def test_nuts_agrees_with_exact_posterior() -> None:
    counts = _counts(3)
    alpha = 1.0
    exact = conjugate_direction_posterior(counts, alpha=alpha)
    with pm.Model(coords={"phase": counts.phase.values, "direction": counts.direction.values}):
        theta = pm.Dirichlet("theta", a=np.full((3, 9), alpha), dims=("phase", "direction"))
        pm.Multinomial("y", n=counts.sum(dims.DIRECTION).values, p=theta, observed=counts.values)
        idata = pm.sample(
            draws=500,
            tune=500,
            chains=2,
            random_seed=4,
            progressbar=False,
            compute_convergence_checks=False,
        )
    post = idata.posterior["theta"]
    mcse = az.mcse(idata.posterior[["theta"]])["theta"]
    hdi = az.hdi(idata.posterior[["theta"]], hdi_prob=0.94)["theta"]
    err = np.abs(post.mean(("chain", "draw")).values - exact.mean.values)
    within = err <= 4 * mcse.values + 1e-4
    inside = (hdi.sel(hdi="lower") <= exact.mean) & (exact.mean <= hdi.sel(hdi="higher"))
    assert within.mean() >= 0.95
    assert bool(inside.all())
