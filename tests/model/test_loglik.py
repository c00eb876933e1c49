"""The log_likelihood group: each trial's log-likelihood under the model, for az.loo."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from motionpatterns.model import TaskLibrary
from motionpatterns.model.loglik import dirmult_trial_loglik, marginal_normal_loglik
from motionpatterns.model.synthetic import simulate_tasks


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_dirmult_equals_scipy(rng) -> None:
    n_draw, n_task, n_trial, n_phase, n_feat = 3, 2, 4, 3, 5
    theta = rng.dirichlet(np.ones(n_feat), size=(n_draw, n_task, n_phase))
    conc = rng.gamma(3.0, 2.0, size=(n_draw, n_task, n_phase))
    counts = rng.integers(0, 6, size=(n_trial, n_phase, n_feat))
    counts[1, 2] = 0  # a phase without steps contributes nothing
    theta[0, 0, 0] = np.r_[0.0, theta[0, 0, 0, 1:] / theta[0, 0, 0, 1:].sum()]  # a class never seen
    counts[0, 0, 0] = 0
    task = np.array([0, 1, 1, 0])
    got = dirmult_trial_loglik(counts, theta, conc, task)
    for s in range(n_draw):
        for r in range(n_trial):
            want = 0.0
            for p in range(n_phase):
                alpha = conc[s, task[r], p] * theta[s, task[r], p]
                keep = alpha > 0  # a class of probability 0 seen 0 times drops out
                if counts[r, p].sum() > 0:
                    want += stats.dirichlet_multinomial.logpmf(
                        counts[r, p, keep], alpha[keep], counts[r, p].sum()
                    )
            assert got[s, r] == pytest.approx(want, rel=1e-10, abs=1e-10)


@pytest.mark.parametrize("n, nb, zero_columns", [(40, 6, 0), (4, 6, 0), (30, 7, 2)])
def test_marginal_normal_equals_the_dense_density(rng, n, nb, zero_columns) -> None:
    """Full rank, fewer samples than basis functions, and basis functions without support."""
    n_axis, n_draw = 3, 4
    x = rng.standard_normal((n, nb))
    x[:, nb - zero_columns :] = 0.0
    y = rng.standard_normal((n, n_axis))
    beta = rng.standard_normal((n_draw, n_axis, nb))
    s_trial = rng.uniform(0.2, 2.0, (n_draw, n_axis))
    s_noise = rng.uniform(0.1, 1.0, (n_draw, n_axis))
    got = marginal_normal_loglik(x.T @ x, y.T @ x, (y * y).sum(0), n, beta, s_trial, s_noise)
    for s in range(n_draw):
        want = sum(
            stats.multivariate_normal.logpdf(
                y[:, a],
                x @ beta[s, a],
                s_trial[s, a] ** 2 * x @ x.T + s_noise[s, a] ** 2 * np.eye(n),
            )
            for a in range(n_axis)
        )
        assert got[s] == pytest.approx(want, rel=1e-9)


@pytest.fixture(scope="module")
def data():
    return simulate_tasks(seed=3, n_tasks=2, n_phases=3, n_directions=9, n_trials=6, n_time=60)[0]


@pytest.fixture(scope="module")
def fitted(data) -> TaskLibrary:
    lib = TaskLibrary(name="loglik")
    lib.fit(data, method="fast", random_seed=0)
    return lib


def test_idata_has_one_log_likelihood_per_trial_and_loo_runs(fitted) -> None:
    import arviz as az

    ll = fitted.idata["log_likelihood"]
    assert set(ll.data_vars) == {"counts_dir", "counts_ori", "position", "total"}
    assert ll["total"].dims == ("chain", "draw", "trial")
    assert ll.sizes["trial"] == len(fitted.packed.coords["trial"])
    total = ll["counts_dir"] + ll["counts_ori"] + ll["position"]
    np.testing.assert_allclose(ll["total"], total)
    assert np.isfinite(ll["total"].values).all()
    loo = az.loo(fitted.idata, var_name="total")
    assert np.isfinite(loo.elpd_loo) and loo.n_data_points == ll.sizes["trial"]


def test_the_log_likelihood_is_not_stored_but_recomputed(fitted, tmp_path) -> None:
    from motionpatterns.model.io import read_groups

    path = fitted.save(tmp_path / "m.nc")
    assert "log_likelihood" not in read_groups(path).groups()
    back = TaskLibrary.load(path)
    np.testing.assert_allclose(
        back.idata["log_likelihood"]["total"], fitted.idata["log_likelihood"]["total"]
    )


@pytest.mark.slow
def test_compare_the_hierarchical_fit_with_the_closed_form(data, fitted) -> None:
    """az.compare reads both fits' log_likelihood groups with no other call."""
    import arviz as az

    nuts = TaskLibrary(name="loglik", sampler_config={"draws": 300, "tune": 300, "chains": 2})
    nuts.fit(data, random_seed=1)
    table = az.compare({"nuts": nuts.idata, "fast": fitted.idata}, var_name="total")
    assert set(table.index) == {"nuts", "fast"}
    assert np.isfinite(table["elpd_loo"]).all()
