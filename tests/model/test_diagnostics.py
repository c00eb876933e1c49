"""The convergence summary of a posterior (ArviZ's r-hat and ESS)."""

from __future__ import annotations

import warnings

import arviz as az
import numpy as np
import pytest
import xarray as xr

from motionpatterns.model import diagnostics
from motionpatterns.model.diagnostics import rank_diagnostics


def _chains(rng: np.random.Generator, k: int, n_chain: int, n_draw: int) -> np.ndarray:
    """AR(1) chains of varied correlation, some with shifted chains, some with ties."""
    x = np.zeros((k, n_chain, n_draw))
    phi = rng.uniform(0.0, 0.97, size=k)
    for t in range(1, n_draw):
        x[:, :, t] = phi[:, None] * x[:, :, t - 1] + rng.normal(size=(k, n_chain))
    x[: k // 5] += np.linspace(0.0, 0.5, n_chain)[None, :, None]
    x[k // 5 : 2 * k // 5] = np.round(x[k // 5 : 2 * k // 5])
    return x


def test_summary_names_the_worst_variables(rng) -> None:
    x = _chains(rng, 12, 2, 400)
    post = xr.Dataset(
        {
            "good": (("chain", "draw", "i"), np.moveaxis(x[5:], 0, -1)),
            "stuck": (("chain", "draw"), x[0] + np.array([0.0, 3.0])[:, None]),
            "fixed": (("chain", "draw"), np.ones((2, 400))),
            # one entry fixed, one varying: the fixed entry has no r-hat and is passed over
            "partly": (("chain", "draw", "j"), np.stack([np.ones((2, 400)), x[1]], axis=-1)),
        }
    )
    report = diagnostics(az.InferenceData(posterior=post))
    assert report["rhat_var"] == "stuck" and report["rhat_max"] > 1.5
    assert report["ess_bulk_var"] == "stuck"
    expected = az.ess(post[["good", "partly"]], method="bulk")
    assert diagnostics(az.InferenceData(posterior=post), ["good", "partly"])[
        "ess_bulk_min"
    ] == pytest.approx(min(float(np.nanmin(expected[v])) for v in ("good", "partly")))
    assert np.isfinite(diagnostics(az.InferenceData(posterior=post), ["partly"])["rhat_max"])
    assert report["divergences"] == 0 and report["chains"] == 2 and report["draws"] == 400


@pytest.mark.parametrize("n_chain, n_draw", [(2, 1000), (4, 301), (1, 500), (3, 9), (2, 6), (2, 4)])
def test_every_entry_equals_arviz(rng, n_chain, n_draw) -> None:
    """Rank r-hat, bulk and tail ESS of all entries at once are ArviZ's, entry by entry.

    Strong and weak autocorrelation, chains apart, ties, a constant entry, an odd number
    of draws, one chain, and chains so short that Geyer's sequence stops at their length.
    """
    x = _chains(rng, 30, n_chain, n_draw)
    x[-1] = 2.5  # constant
    x[-2] *= -0.5  # negative correlation after the first lags
    x[-2, :, 1::2] *= -1.0
    post = xr.Dataset({"a": (("chain", "draw", "k"), np.moveaxis(x, 0, -1))})
    rhat, bulk, tail = rank_diagnostics(post["a"].values)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ArviZ on the constant entry
        want_bulk = az.ess(post, method="bulk")["a"].values
        want_tail = az.ess(post, method="tail")["a"].values
        want_rhat = az.rhat(post, method="rank")["a"].values if n_chain > 1 else None
    np.testing.assert_allclose(bulk, want_bulk, rtol=1e-9, atol=0)
    np.testing.assert_allclose(tail, want_tail, rtol=1e-9, atol=0)
    if want_rhat is None:
        assert rhat is None
    else:
        assert rhat is not None
        np.testing.assert_allclose(rhat, want_rhat, rtol=1e-9, atol=0)
