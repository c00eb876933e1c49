"""The beta-binomial tail used by credible feature relevance."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from motionpatterns.model.relevance import _betabinom_sf


def test_tail_matches_scipy_for_every_threshold(rng):
    n = rng.integers(0, 40, 2000)
    m = rng.integers(-1, 5, 2000)
    a = rng.uniform(0.01, 5, 2000)
    b = rng.uniform(0.01, 50, 2000)
    want = np.where(m > n, 0.0, stats.betabinom.sf(m - 1, n, a, b))
    np.testing.assert_allclose(_betabinom_sf(m, n, a, b), want, atol=1e-12)


@pytest.mark.parametrize(
    ("option", "value"),
    [("threshold", float("nan")), ("threshold", 1.5), ("credibility", 1.0), ("hdi_prob", -0.1)],
)
def test_relevance_options_outside_their_range_are_refused(option, value) -> None:
    from motionpatterns.errors import InputError
    from motionpatterns.model.relevance import relevance_dataset

    with pytest.raises(InputError, match=option):
        relevance_dataset(None, **{option: value})  # type: ignore[arg-type]
