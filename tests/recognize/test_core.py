"""NumPy core of recognition: the marginal Dirichlet-multinomial of a new trial."""

from __future__ import annotations

import numpy as np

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
