"""NumPy core of recognition: the marginal Dirichlet-multinomial of a new trial."""

from __future__ import annotations

import hypothesis.extra.numpy as hnp
import hypothesis.strategies as st
import numpy as np
from hypothesis import given, settings
from scipy.special import logsumexp as scipy_logsumexp

from motionpatterns.recognize import core


def test_marginal_alpha_matches_the_moments_of_the_compound(rng):
    # theta ~ Dirichlet(A m), trial probabilities p ~ Dirichlet(c theta)
    m = np.array([0.6, 0.25, 0.1, 0.05])
    big_a, c = 40.0, 15.0
    theta = rng.dirichlet(big_a * m, size=20000)
    alpha = core.marginal_alpha(theta, np.array([c]))[0]
    p = np.stack([rng.dirichlet(c * t) for t in theta[:20000]])
    np.testing.assert_allclose(alpha / alpha.sum(), p.mean(0), atol=0.01)
    # the variance of a Dirichlet(alpha) equals that of the compound, within MC error
    a0 = alpha.sum()
    want = p.var(0)
    got = (alpha / a0) * (1 - alpha / a0) / (a0 + 1)
    np.testing.assert_allclose(got, want, rtol=0.06)


def test_marginal_alpha_is_the_concentration_itself_when_theta_is_known(rng):
    theta = np.tile([0.5, 0.3, 0.2], (50, 1))  # no posterior spread
    conc = np.array([3.0, 30.0])
    alpha = core.marginal_alpha(theta, conc)
    np.testing.assert_allclose(alpha.sum(-1), conc, rtol=1e-6)


@settings(deadline=None, max_examples=200)
@given(
    a=hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=1, max_dims=3, max_side=5),
        elements=st.one_of(
            st.floats(-1e4, 1e4), st.sampled_from([-np.inf, -np.inf, np.inf, np.nan])
        ),
    ),
    data=st.data(),
)
def test_logsumexp_equals_scipys(a, data) -> None:
    axis = data.draw(st.integers(-a.ndim, a.ndim - 1))
    keepdims = data.draw(st.booleans())
    with np.errstate(invalid="ignore"):
        expected = scipy_logsumexp(a, axis=axis, keepdims=keepdims)
    got = core.logsumexp(a, axis=axis, keepdims=keepdims)
    assert got.shape == expected.shape
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    # the same with the input as work space
    work = a.astype(float, copy=True)
    in_place = core.logsumexp(work, axis=axis, keepdims=keepdims, overwrite_input=True)
    np.testing.assert_allclose(in_place, expected, rtol=1e-12, atol=1e-12)


def test_beliefs_of_minus_infinite_evidence_are_zero() -> None:
    p = core.normalise_log(np.array([[0.0, -np.inf, np.log(3.0)], [-np.inf, 1.0, -np.inf]]))
    np.testing.assert_allclose(p, [[0.25, 0.0, 0.75], [0.0, 1.0, 0.0]])


@settings(max_examples=60, deadline=None)
@given(
    a=hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=1, max_dims=3, min_side=1, max_side=9),
        elements=st.floats(-1e6, 1e6),
    ),
    q=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=3),
    data=st.data(),
)
def test_quantiles_from_one_sort_equal_numpys(a, q, data):
    axis = data.draw(st.integers(0, a.ndim - 1))
    np.testing.assert_array_equal(core.quantiles(a, q, axis=axis), np.quantile(a, q, axis=axis))
