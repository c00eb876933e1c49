"""Unknown-task thresholds calibrated on held-out scores."""

from __future__ import annotations

import numpy as np
import pytest

from motionpatterns.recognize import unknown


def test_threshold_is_an_exact_prediction_bound_for_normal_scores(rng):
    # one task, no pooling: P(new score < threshold) = alpha exactly under normality
    alpha, n_rep = 0.05, 20000
    held = rng.normal(3.0, 2.0, size=(n_rep, 6))
    new = rng.normal(3.0, 2.0, size=n_rep)
    below = [
        new[r] < unknown.thresholds({"g": {"shape": held[r].tolist()}}, alpha=alpha)["g"]["shape"]
        for r in range(n_rep)
    ]
    mc_sd = np.sqrt(alpha * (1 - alpha) / n_rep)
    assert abs(np.mean(below) - alpha) < 4 * mc_sd


def test_pooling_shrinks_a_tasks_spread_towards_the_others(rng):
    tight = [0.0, 0.01, -0.01, 0.005, -0.005]
    wide = rng.normal(0, 1.0, size=(5, 6)).tolist()
    alone = unknown.thresholds({"t": {"features": tight}})["t"]["features"]
    pooled = unknown.thresholds(
        {"t": {"features": tight}, **{f"w{k}": {"features": w} for k, w in enumerate(wide)}}
    )["t"]["features"]
    assert pooled < alone < 0.0  # a lucky tight spread is not trusted alone


def test_too_few_scores_give_no_threshold():
    assert unknown.thresholds({"t": {"shape": [1.0, 2.0]}}) == {}
    assert unknown.loo_feature_scores({"dir": np.ones((2, 3, 4))}) == []


def test_held_out_feature_scores_flag_an_odd_trial(rng):
    # 8 trials of one phase: 7 mostly class 0, the last mostly class 3
    x = np.zeros((8, 1, 4))
    for r in range(7):
        x[r, 0] = rng.multinomial(40, [0.85, 0.05, 0.05, 0.05])
    x[7, 0] = rng.multinomial(40, [0.05, 0.05, 0.05, 0.85])
    scores = unknown.loo_feature_scores({"dir": x}, random_seed=1)
    assert len(scores) == 8
    assert scores[7] < min(scores[:7]) - 0.3
    assert unknown.feature_score([-4.0, -6.0], 5) == pytest.approx(-2.0)
