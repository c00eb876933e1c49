"""The posterior predictive drawn from the posterior, and the complete InferenceData."""

from __future__ import annotations

import matplotlib
import matplotlib.pyplot
import numpy as np
import pytest

from motionpatterns.dims import SAMPLER_GROUP
from motionpatterns.model import TaskLibrary
from motionpatterns.model.config import PREDICTIVE_DRAWS, PRIOR_DRAWS
from motionpatterns.model.io import read_groups
from motionpatterns.model.predictive import replicate_counts
from motionpatterns.model.synthetic import simulate_tasks

matplotlib.use("Agg")


def test_replicated_counts_follow_the_dirichlet_multinomial(rng) -> None:
    """Mean shares theta and the Dirichlet-multinomial's variance, totals kept."""
    theta = np.array([0.6, 0.3, 0.1])
    conc, n, reps = 4.0, 20, 20000
    out = replicate_counts(
        np.broadcast_to(theta, (1, reps, 1, 1, 3)),
        np.full((1, reps, 1, 1), conc),
        np.array([[n]]),
        np.array([0]),
        rng,
    )[0, :, 0, 0]  # (draw, feature)
    assert (out.sum(-1) == n).all()
    # mean n theta; variance n theta (1 - theta) (n + conc) / (1 + conc)
    se = np.sqrt(n * theta * (1 - theta) * (n + conc) / (1 + conc) / reps)
    assert np.all(np.abs(out.mean(0) - n * theta) < 4 * se)
    var = n * theta * (1 - theta) * (n + conc) / (1 + conc)
    np.testing.assert_allclose(out.var(0), var, rtol=0.05)


@pytest.fixture(scope="module")
def fast() -> TaskLibrary:
    data, _ = simulate_tasks(seed=3, n_tasks=2, n_phases=3, n_directions=9, n_trials=6, n_time=40)
    lib = TaskLibrary(name="pred")
    lib.fit(data, method="fast", random_seed=0)
    return lib


def _shares_match_theta(lib: TaskLibrary, pp, atol: float) -> None:
    counts = pp.posterior_predictive["counts_dir"]
    n = lib.packed.totals("dir")  # (trial, phase)
    share = counts.sum(("chain", "draw")).values / (
        n[..., None] * counts.sizes["chain"] * counts.sizes["draw"]
    )
    theta = lib.posterior["theta_dir"].mean(("chain", "draw")).values
    for g in range(theta.shape[0]):
        for i in range(theta.shape[1]):
            rows = (lib.packed.task_of_trial == g) & (n[:, i] > 0)
            if rows.any():
                np.testing.assert_allclose(share[rows, i].mean(0), theta[g, i], atol=atol)


def test_the_closed_form_posterior_predictive_comes_from_its_posterior(fast) -> None:
    """Not from the prior: PyMC's forward sampling would redraw every variable the trace
    lacks, and a closed-form posterior has no sampler coordinates."""
    pp = fast.sample_posterior_predictive(random_seed=1, extend=False)
    assert pp.posterior_predictive.sizes["draw"] <= PREDICTIVE_DRAWS
    _shares_match_theta(fast, pp, atol=0.04)
    # replicated positions scatter about the observed ones by about the trials' spread
    rep = pp.posterior_predictive["position"]
    err = np.abs(rep.mean(("chain", "draw")).values - fast.packed.y)
    spread = rep.std(("chain", "draw")).values
    assert np.median(err / spread) < 1.0
    again = fast.sample_posterior_predictive(random_seed=1, extend=False)
    np.testing.assert_array_equal(
        again.posterior_predictive["counts_dir"], pp.posterior_predictive["counts_dir"]
    )


@pytest.mark.filterwarnings("ignore:Estimated shape parameter of Pareto")  # 12 small trials
def test_idata_is_complete_and_arviz_needs_no_other_call(fast, tmp_path) -> None:
    import arviz as az

    idata = fast.idata
    for group in ("posterior", "prior", "prior_predictive", "posterior_predictive"):
        assert group in idata.groups()
    assert {"log_likelihood", "observed_data", "constant_data"} <= set(idata.groups())
    assert idata.prior.sizes["draw"] == idata.prior_predictive.sizes["draw"] == PRIOR_DRAWS
    fig = az.plot_ppc(idata, var_names=["counts_dir"], num_pp_samples=20)
    assert np.size(fig) >= 1
    az.plot_ppc(idata, group="prior", var_names=["counts_dir"], num_pp_samples=20)
    assert np.isfinite(az.loo(idata, var_name="total").elpd_loo)
    matplotlib.pyplot.close("all")
    # none of it is stored: a file holds the fit's own groups
    stored = read_groups(fast.save(tmp_path / "pred.nc")).groups()
    assert not {"prior", "prior_predictive", "posterior_predictive", "log_likelihood"} & set(stored)
    assert SAMPLER_GROUP not in stored  # a closed-form fit has no sampler coordinates


@pytest.mark.slow
def test_nuts_idata_diagnostics_and_ppc(recovery_fits) -> None:
    """az.summary, plot_trace, plot_rank and plot_ppc on a NUTS fit's idata as it is."""
    import arviz as az

    lib, _ = recovery_fits[0]
    idata = lib.idata
    summary = az.summary(idata, kind="diagnostics")
    assert not any(name.endswith(("_raw", "_raw_exp", "_z")) for name in summary.index)
    assert summary["r_hat"].max() < 1.05
    az.plot_trace(idata, var_names=["kappa0_dir"])
    az.plot_rank(idata, var_names=["kappa0_dir"])
    az.plot_ppc(idata, var_names=["counts_dir"], num_pp_samples=20)
    matplotlib.pyplot.close("all")
    _shares_match_theta(lib, idata, atol=0.04)
