"""The closed-form approximate posterior against known parameters and against NUTS."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from motionpatterns import dims
from motionpatterns.model.fast import (
    DEFAULT_FAST_CONFIG,
    _dirichlet_mstep_objective,
    _dirichlet_prior_map,
    _dirichlet_prior_objective,
    _laplace_draws,
    fit_fast,
)


def _counts(rng, theta, conc, n_trials, n_steps):
    rows = [rng.multinomial(n_steps, rng.dirichlet(conc * theta)) for _ in range(n_trials)]
    return np.asarray(rows)[:, None, :]


def _task(counts):
    n_trials, n_phase, n_class = counts.shape
    return xr.Dataset(
        {
            "counts_dir": xr.DataArray(
                counts,
                dims=(dims.TRIAL, dims.PHASE, dims.DIRECTION),
                coords={
                    dims.TRIAL: [f"r{i}" for i in range(n_trials)],
                    dims.PHASE: [f"p{i}" for i in range(n_phase)],
                    dims.DIRECTION: [f"c{i}" for i in range(n_class)],
                },
            )
        }
    )


def test_theta_hdi_covers_the_truth_and_conc_is_recovered(rng):
    covered, total, log_conc_err = 0, 0, []
    for seed in range(6):
        theta = rng.dirichlet(np.ones(6) * 2)
        conc = float(rng.choice([5.0, 20.0]))
        data = {"a": _task(_counts(rng, theta, conc, n_trials=12, n_steps=40))}
        idata, _ = fit_fast(data, random_seed=seed)
        draws = idata.posterior["theta_dir"].sel(task="a", phase="p0").values.reshape(-1, 6)
        lo, hi = np.quantile(draws, [0.03, 0.97], axis=0)
        covered += int(np.sum((theta >= lo) & (theta <= hi)))
        total += theta.size
        c = idata.posterior["conc_dir"].sel(task="a", phase="p0").values
        log_conc_err.append(abs(np.log(np.median(c)) - np.log(conc)))
    assert 0.8 <= covered / total <= 1.0
    assert np.median(log_conc_err) < 0.8  # within about a factor 2


def test_overdispersed_trials_give_wider_posteriors_than_pooling(rng):
    theta = np.array([0.5, 0.3, 0.2])
    tight = _counts(rng, theta, 1e4, n_trials=8, n_steps=50)
    loose = _counts(rng, theta, 3.0, n_trials=8, n_steps=50)
    sd = {}
    for name, c in (("tight", tight), ("loose", loose)):
        idata, _ = fit_fast({"a": _task(c)}, random_seed=1)
        sd[name] = float(idata.posterior["theta_dir"].std(("chain", "draw")).mean())
    assert sd["loose"] > 2 * sd["tight"]


def _check_gradient(objective, data, present, rng) -> None:
    """The objective's analytic gradient against finite differences, at random points."""
    from scipy.optimize import approx_fprime

    n = data.shape[1] * data.shape[2] + 1  # softmax logits per (phase, class), log kappa0
    for _ in range(3):
        p = rng.normal(size=n)
        value, grad = objective(p, data, present, DEFAULT_FAST_CONFIG)
        numeric = approx_fprime(
            p, lambda q: objective(q, data, present, DEFAULT_FAST_CONFIG)[0], 1e-7
        )
        assert np.isfinite(value)
        np.testing.assert_allclose(grad, numeric, rtol=1e-4, atol=1e-4)


def test_the_gradient_of_the_shared_prior_objective_is_exact(rng):
    x = rng.gamma(0.3, 5.0, size=(3, 4, 6))
    x[0, 1] = 0.0  # a phase task 0 does not have
    _check_gradient(_dirichlet_prior_objective, x, x.sum(-1) > 0, rng)


def test_the_gradient_of_the_em_objective_is_exact(rng):
    elog = np.log(rng.dirichlet(np.ones(6), size=(3, 4)))  # (task, phase, class)
    present = np.ones((3, 4), bool)
    present[0, 1] = False
    _check_gradient(_dirichlet_mstep_objective, elog, present, rng)


def test_the_shared_base_and_kappa0_are_recovered_from_many_tasks(rng):
    # 40 tasks whose theta are drawn around one base: the modes find it
    base = rng.dirichlet(np.ones(8) * 2.0, size=2)  # (phase, class)
    kappa0 = 25.0
    x = np.stack(
        [
            np.stack([rng.multinomial(400, rng.dirichlet(kappa0 * b)) for b in base])
            for _ in range(40)
        ]
    ).astype(float)
    est_base, est_kappa0 = _dirichlet_prior_map(x, np.ones((40, 2), bool), DEFAULT_FAST_CONFIG)
    assert np.abs(est_base - base).max() < 0.04
    assert abs(np.log(est_kappa0 / kappa0)) < 0.4


def test_added_tasks_keep_the_shared_hyperparameters(rng):
    from motionpatterns.model import TaskLibrary

    theta = np.ones(5) / 5
    data = {t: _task(_counts(rng, theta, 10.0, 6, 30)) for t in ("a", "b")}
    lib = TaskLibrary()
    lib.fit(data, random_seed=0, method="fast")
    before = {v: lib.posterior[v].copy() for v in ("base_dir", "kappa0_dir", "conc_mu_dir")}
    lib.add_task("c", _task(_counts(rng, theta, 10.0, 6, 30)), random_seed=1, method="fast")
    assert list(lib.posterior["task"].values) == ["a", "b", "c"]
    for v, old in before.items():
        xr.testing.assert_identical(lib.posterior[v], old)


def test_same_seed_same_draws(rng):
    data = {"a": _task(_counts(rng, np.ones(4) / 4, 10.0, 5, 20))}
    a, _ = fit_fast(data, random_seed=3)
    b, _ = fit_fast(data, random_seed=3)
    xr.testing.assert_identical(a.posterior, b.posterior)


@pytest.mark.slow
def test_fast_path_agrees_with_nuts(recovery_fits):
    """The empirical-Bayes approximation and NUTS give close posterior means of theta.

    They are not the same posterior: the fast path plugs in empirical-Bayes modes
    of the shared base, ``kappa0`` and ``conc_mu``, where NUTS integrates over them.
    With 10 trials of about 30 steps the posterior means differ by a fraction of
    the posterior standard deviation: within 1.5 NUTS standard deviations (plus
    0.01) for 98 % of the entries, and never more than 0.04 (0.016 measured; the
    earlier fast path without pooling through the base reached about 0.05).
    """
    from motionpatterns.model.synthetic import simulate_tasks

    within, worst = [], 0.0
    for lib, _ in recovery_fits:
        seed = int(lib.posterior.attrs["random_seed"])  # the seed of the simulation too
        data, _ = simulate_tasks(seed=seed, n_time=40)
        fast, _ = fit_fast(data, random_seed=seed)
        for kind in ("dir", "ori"):
            nuts = lib.posterior[f"theta_{kind}"]
            mean, sd = nuts.mean(("chain", "draw")), nuts.std(("chain", "draw"))
            diff = np.abs(fast.posterior[f"theta_{kind}"].mean(("chain", "draw")) - mean)
            within.append((diff <= 1.5 * sd + 0.01).values.ravel())
            worst = max(worst, float(diff.max()))
    share = float(np.concatenate(within).mean())
    print(f"fast vs NUTS: {share:.3f} within 1.5 sd + 0.01; largest difference {worst:.3f}")
    assert share >= 0.98
    assert worst <= 0.04


def test_laplace_draws_follow_the_curvature_and_leave_flat_directions(rng):
    """Draws of base and kappa0 around the estimate with the objective's inverse curvature.

    A quadratic objective in (softmax logits, log kappa0) that does not depend on a
    common shift of the logits: log kappa0 gets variance 1 / curvature, and the
    shift (which leaves base unchanged) is not drawn.
    """
    base0 = np.array([[0.5, 0.3, 0.2]])
    x0 = np.concatenate([np.log(base0).ravel(), [np.log(20.0)]])
    centre = np.eye(3) - 1.0 / 3.0  # logits about their mean: blind to a common shift
    a = np.zeros((4, 4))
    a[:3, :3] = centre @ np.diag([40.0, 90.0, 160.0]) @ centre
    a[3, 3] = 25.0

    def objective(x):
        d = x - x0
        return 0.5 * d @ a @ d, a @ d

    draws = _laplace_draws(objective, base0, 20.0, (), 4000, rng)
    logk = np.log([k for _, k in draws])
    assert abs(logk.mean() - np.log(20.0)) < 4 * 0.2 / np.sqrt(4000)
    assert np.var(logk) == pytest.approx(1 / 25.0, rel=0.1)
    bases = np.stack([b for b, _ in draws])[:, 0]  # (draw, class)
    np.testing.assert_allclose(bases.sum(-1), 1.0)
    logits = np.log(bases)
    contrasts = logits - logits.mean(-1, keepdims=True)
    expected = np.linalg.pinv(a[:3, :3])
    np.testing.assert_allclose(np.cov(contrasts.T), expected, atol=0.15 * np.abs(expected).max())
