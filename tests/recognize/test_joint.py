"""The joint marginal predictive of a trial's points (recognize.shape.joint_loglik and friends)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats
from scipy.linalg import null_space
from scipy.special import gammaln, logsumexp

from motionpatterns.recognize.modes import within_mode_prior
from motionpatterns.recognize.shape import (
    TURN_FD_STEP,
    TURN_PRIOR_DF,
    JointReader,
    JointStack,
    joint_loglik,
    prior_spread,
    turn_points,
    turn_refine,
)


def _dense(x, y, coef, rows, noise_var, nu, mask, directions=None):
    """The multivariate Student-t of the points ``mask`` written out as a dense matrix."""
    n_axis, n_basis = coef.shape[1:]
    xk = x[mask]
    nk = xk.shape[0]
    f = rows.reshape(rows.shape[0], -1)
    design = np.zeros((nk * n_axis, n_axis * n_basis))
    for a in range(n_axis):  # points first, then axes: index p * A + a
        design[a::n_axis, a * n_basis : (a + 1) * n_basis] = xk
    cov = design @ f.T @ f @ design.T + np.diag(np.tile(noise_var, nk))
    out = []
    for b in coef:
        r = (y[mask] - xk @ b.T).ravel()
        c, rr = cov, r
        if directions is not None:
            v = null_space(directions[:, mask, :].reshape(directions.shape[0], -1))
            c, rr = v.T @ cov @ v, v.T @ r
        n = rr.size
        q = rr @ np.linalg.solve(c, rr)
        const = gammaln((nu + n) / 2) - gammaln(nu / 2) - n / 2 * np.log(nu * np.pi)
        out.append(const - 0.5 * np.linalg.slogdet(c)[1] - (nu + n) / 2 * np.log1p(q / nu))
    return np.array(out)


def _problem(rng, n=24, n_basis=5, n_axis=2, n_draw=4, n_trials=4):
    x = rng.normal(size=(n, n_basis))
    y = rng.normal(size=(n, n_axis))
    coef = rng.normal(size=(n_draw, n_axis, n_basis))
    dev = rng.normal(size=(n_trials - 1, n_axis, n_basis)) / 2
    rows, nu = prior_spread(dev, n_trials - 1.0, rng.uniform(0.1, 0.5, n_axis))
    noise = rng.uniform(0.1, 0.5, n_axis)
    return x, y, coef, rows, noise, nu


@pytest.mark.parametrize("phases", [(0, 1, 2), (0, 2, 2), (1, 1, 2)])
@pytest.mark.parametrize("fitted", [False, True])
def test_joint_density_phase_by_phase_equals_the_dense_student_t(rng, phases, fitted):
    x, y, coef, rows, noise, nu = _problem(rng)
    phase = np.repeat(phases, 8)
    directions = rng.normal(size=(3, x.shape[0], y.shape[1])) if fitted else None
    got = joint_loglik(x, phase, 3, y, coef, rows, noise, nu, directions)
    cum = np.stack(
        [
            _dense(x, y, coef, rows, noise, nu, phase <= k, directions)
            if np.any(phase <= k)
            else np.zeros(coef.shape[0])
            for k in range(3)
        ],
        axis=1,
    )
    want = np.diff(cum, axis=1, prepend=0.0)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    # a phase without points of its own adds nothing
    for k in set(range(3)) - set(phases):
        np.testing.assert_array_equal(got[:, k], 0.0)


def test_the_prepared_reader_equals_the_direct_density_for_any_points(rng):
    x, y, coef, rows, noise, nu = _problem(rng)
    phase = np.repeat([0, 1, 2], 8)
    reader = JointReader.make(x, phase, 3, coef, rows, noise, nu)
    many = y[None] + rng.normal(size=(3, *y.shape))
    got = reader.steps(many)
    assert got.shape == (3, coef.shape[0], 3)
    for i in range(3):
        want = joint_loglik(x, phase, 3, many[i], coef, rows, noise, nu)
        np.testing.assert_allclose(got[i], want, rtol=1e-10, atol=1e-10)
    # the whole trial's density, read from its last prefix alone (the turn's search)
    totals = reader.as_stack().totals(many[:, None])[:, 0]
    np.testing.assert_allclose(totals, got.sum(axis=-1), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("n_axis", [2, 3])
def test_a_reading_at_any_turn_equals_the_turned_points_read(rng, n_axis):
    # components of one size stacked, points turned by a different angle per component
    phase = np.repeat([0, 1, 2], 8)
    readers, points = [], []
    for _ in range(3):
        x, y, coef, rows, noise, nu = _problem(rng, n_axis=n_axis)
        readers.append(JointReader.make(x, phase, 3, coef, rows, noise, nu))
        points.append(y)
    stack = JointStack.of(readers)
    y = np.stack(points)  # (component, point, axis)
    reading = stack.turnable(y)
    angles = rng.uniform(-np.pi, np.pi, size=(4, 3))  # (turn, component)
    turned = turn_points(y, angles[..., None])  # (turn, component, point, axis)
    np.testing.assert_allclose(reading.steps(angles), stack.steps(turned), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(reading.totals(angles), stack.totals(turned), rtol=1e-10, atol=1e-10)
    # no turn is the points as they are
    np.testing.assert_allclose(reading.steps(np.zeros(3)), stack.steps(y), rtol=1e-10, atol=1e-10)


def test_a_trial_of_the_model_lies_in_its_predictive_as_often_as_it_says(rng):
    """Trials drawn from the Gaussian the predictive approximates: their standardised
    squared distance is chi-square with points x axes degrees of freedom."""
    n, n_basis, n_axis = 40, 4, 2
    u = np.linspace(0, 1, n)
    x = np.stack([u**j for j in range(n_basis)], axis=1)
    coef = rng.normal(size=(1, n_axis, n_basis))
    cov_b = np.diag(rng.uniform(0.05, 0.2, n_axis * n_basis))
    rows = np.linalg.cholesky(cov_b).T.reshape(-1, n_axis, n_basis)
    noise = np.array([0.01, 0.02])
    nu = 1e6  # the Student-t of many degrees of freedom: the Gaussian
    d = n * n_axis
    inside = 0
    for _ in range(200):
        beta = coef[0] + (rng.multivariate_normal(np.zeros(n_axis * n_basis), cov_b)).reshape(
            n_axis, n_basis
        )
        y = x @ beta.T + rng.normal(size=(n, n_axis)) * np.sqrt(noise)
        lp = joint_loglik(x, np.zeros(n, dtype=int), 1, y, coef, rows, noise, nu)[0, 0]
        # the log density of the Gaussian at y; its chi-square statistic
        design = np.zeros((n * n_axis, n_axis * n_basis))
        for a in range(n_axis):  # points first, then axes, as _dense
            design[a::n_axis, a * n_basis : (a + 1) * n_basis] = x
        cov = design @ cov_b @ design.T + np.diag(np.tile(noise, n))
        chi2 = -2 * lp - np.linalg.slogdet(cov)[1] - d * np.log(2 * np.pi)
        inside += chi2 <= stats.chi2.ppf(0.9, d)
    assert 0.82 <= inside / 200 <= 0.97  # 0.9 within Monte-Carlo error of 200 trials


def test_the_models_prior_makes_the_trials_covariance_full_rank():
    rng = np.random.default_rng(3)
    dev = rng.normal(size=(3, 2, 6))  # 3 trials, 12 coefficients
    flat = dev.reshape(3, -1)
    rows, nu = prior_spread(dev, 2.0, [0.04, 0.09])
    cov = rows.reshape(rows.shape[0], -1).T @ rows.reshape(rows.shape[0], -1)
    want = (np.diag(np.repeat([0.04, 0.09], 6)) + 2.0 * flat.T @ flat) / 5.0
    np.testing.assert_allclose(cov, want, rtol=1e-9, atol=1e-12)
    assert nu == 5.0
    assert np.linalg.matrix_rank(cov) == 12


def test_the_prior_of_a_multi_modal_task_is_the_spread_about_its_modes():
    rng = np.random.default_rng(4)
    modes = np.repeat([0, 1], 4)
    coefs = rng.normal(0, 0.1, size=(8, 2, 5)) + 5.0 * modes[:, None, None]
    means = np.stack([coefs[modes == m].mean(0) for m in (0, 1)])
    dev = coefs - means[modes]
    prior = np.array([4.0, 4.0])
    within = within_mode_prior(prior, coefs, dev, 2)
    assert np.all(within < 0.01 * prior)  # the modes lie far apart
    one = coefs[:4]
    same = within_mode_prior(prior, one, one - one.mean(0), 1)
    np.testing.assert_allclose(same, prior)


@given(centre=st.floats(-0.3, 0.3), curv=st.floats(5.0, 500.0), start=st.floats(-0.02, 0.02))
@settings(max_examples=50, deadline=None)
def test_turn_refine_is_laplaces_method_on_a_quadratic_evidence(centre, curv, start):
    sd = 0.2

    def evidence(thetas):
        return -0.5 * curv * (np.asarray(thetas) - centre) ** 2

    # the posterior of the turn, the Student-t prior times the evidence, on a fine grid
    grid = np.linspace(-np.pi, np.pi, 200001)
    log_post = evidence(grid) + stats.t.logpdf(grid, TURN_PRIOR_DF, scale=sd)
    mode = grid[np.argmax(log_post)]
    exact = logsumexp(log_post) + np.log(grid[1] - grid[0])
    theta0 = mode + start
    turns, polished, gains = turn_refine(evidence, np.array([theta0]), np.array([sd]))
    theta, added = float(turns[0]), float(gains[0])  # one component
    value = evidence(np.array([theta]))[0] + added
    # one Newton step from within two finite-difference steps of the mode lands on it, and
    # Laplace's method is within what the prior's heavy tails cost it
    assert abs(start) <= 2 * TURN_FD_STEP
    assert theta == pytest.approx(mode, abs=2e-3)
    assert polished[0] or abs(theta - mode) < 1e-3
    assert value == pytest.approx(exact, abs=0.25)
