"""Vectorised r-hat and ESS against ArviZ, and the summary of a posterior."""

from __future__ import annotations

import arviz as az
import numpy as np
import pytest
import xarray as xr

from motionpatterns.model import diagnostics
from motionpatterns.model.diagnostics import rhat_ess


def _chains(rng: np.random.Generator, k: int, n_chain: int, n_draw: int) -> np.ndarray:
    """AR(1) chains of varied correlation, some with shifted chains, some with ties."""
    x = np.zeros((k, n_chain, n_draw))
    phi = rng.uniform(0.0, 0.97, size=k)
    for t in range(1, n_draw):
        x[:, :, t] = phi[:, None] * x[:, :, t - 1] + rng.normal(size=(k, n_chain))
    x[: k // 5] += np.linspace(0.0, 0.5, n_chain)[None, :, None]
    x[k // 5 : 2 * k // 5] = np.round(x[k // 5 : 2 * k // 5])
    return x


@pytest.mark.parametrize(("n_chain", "n_draw"), [(2, 1000), (4, 37), (3, 8), (1, 50)])
def test_rhat_ess_equal_arviz(rng, n_chain: int, n_draw: int) -> None:
    x = _chains(rng, 30, n_chain, n_draw)
    rhat, bulk, tail = rhat_ess(x)
    ds = xr.Dataset({"v": (("chain", "draw", "k"), np.moveaxis(x, 0, -1))})
    np.testing.assert_allclose(bulk, az.ess(ds, method="bulk")["v"].values, rtol=1e-10)
    np.testing.assert_allclose(tail, az.ess(ds, method="tail")["v"].values, rtol=1e-10)
    if n_chain > 1:
        np.testing.assert_allclose(rhat, az.rhat(ds)["v"].values, rtol=1e-10)


def test_summary_names_the_worst_variables(rng) -> None:
    x = _chains(rng, 12, 2, 400)
    post = xr.Dataset(
        {
            "good": (("chain", "draw", "i"), np.moveaxis(x[5:], 0, -1)),
            "stuck": (("chain", "draw"), x[0] + np.array([0.0, 3.0])[:, None]),
            "fixed": (("chain", "draw"), np.ones((2, 400))),
        }
    )
    report = diagnostics(az.InferenceData(posterior=post))
    assert report["rhat_var"] == "stuck" and report["rhat_max"] > 1.5
    assert report["ess_bulk_var"] == "stuck"
    assert report["divergences"] == 0 and report["chains"] == 2 and report["draws"] == 400
