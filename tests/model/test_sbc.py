"""Simulation-based calibration: NUTS on the kernel recovers the model's posterior."""

from __future__ import annotations

import numpy as np
import pytest

from motionpatterns.model.sbc import rank_uniformity, sbc_ranks
from motionpatterns.model.synthetic import simulate_tasks


def test_rank_uniformity_tells_uniform_from_skewed_ranks(rng) -> None:
    uniform = rng.integers(0, 100, size=(400, 3))
    skewed = np.minimum(rng.integers(0, 100, size=(400, 3)), rng.integers(0, 100, size=(400, 3)))
    assert rank_uniformity(uniform, 99)[0] > 0.01
    assert rank_uniformity(skewed, 99)[0] < 1e-6


@pytest.mark.slow
def test_small_sbc_of_the_count_part() -> None:
    # 40 data sets from the prior of 2 tasks x 2 phases x 4 directions x 4 trials;
    # under correct sampling each p-value is uniform, so 1e-3 fails a correct
    # sampler with probability about 0.5 % over the five quantities
    data, _ = simulate_tasks(
        seed=0, n_tasks=2, n_phases=2, n_directions=4, n_orientations=None, n_trials=4, n_time=None
    )
    ranks = sbc_ranks(data, 40, random_seed=3, sampler_config={"draws": 495, "tune": 300})
    n_draws = int(ranks.pop("_draws"))
    assert n_draws == 99
    for name, r in ranks.items():
        assert r.min() >= 0 and r.max() <= n_draws
        pooled, _ = rank_uniformity(r, n_draws)
        assert pooled > 1e-3, name
