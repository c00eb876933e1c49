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


def test_a_new_subjects_score_falls_below_the_subject_threshold_at_most_alpha(rng):
    # scores share their subject's effect: a threshold from 20 scores taken as independent
    # misses how differently a new subject scores; one from the 4 subjects' means does not
    alpha, n_rep, n_sub, n = 0.05, 10000, 4, 5
    groups = list(np.repeat(list("abcd"), n))
    below = {"subject": 0, "trial": 0}
    for _ in range(n_rep):
        held = (np.repeat(rng.normal(0, 1.0, n_sub), n) + rng.normal(0, 0.5, n_sub * n)).tolist()
        new = rng.normal(0, 1.0) + rng.normal(0, 0.5)
        cal = {"g": {"shape": held}}
        by_subject = unknown.thresholds(cal, alpha=alpha, groups={"g": groups})
        below["subject"] += new < by_subject["g"]["shape"]
        below["trial"] += new < unknown.thresholds(cal, alpha=alpha)["g"]["shape"]
    mc_sd = np.sqrt(alpha * (1 - alpha) / n_rep)
    assert 0.5 * alpha < below["subject"] / n_rep < alpha + 4 * mc_sd  # about 0.034
    assert below["trial"] / n_rep > 1.6 * alpha  # about 0.098


def test_subject_thresholds_pool_only_with_tasks_held_out_by_subject(rng):
    groups = list("aaabbbccc")
    subj = rng.normal(0, 1.0, size=9).tolist()
    trial = rng.normal(0, 0.1, size=(3, 9)).tolist()
    cal = {"s": {"shape": subj}, **{f"t{k}": {"shape": v} for k, v in enumerate(trial)}}
    mixed = unknown.thresholds(cal, groups={"s": groups})
    alone = unknown.thresholds({"s": {"shape": subj}}, groups={"s": groups})
    assert mixed["s"] == alone["s"]  # the tight by-trial tasks do not narrow it
    # and the by-trial tasks' thresholds do not see it
    assert mixed["t0"] == unknown.thresholds({k: v for k, v in cal.items() if k != "s"})["t0"]
    # groups that do not fit the scores (or one subject) leave the task by trial
    assert unknown.thresholds({"s": {"shape": subj}}, groups={"s": list("ab")}) == (
        unknown.thresholds({"s": {"shape": subj}})
    )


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


def test_held_out_groups_are_subjects_only_when_several_are_named():
    assert unknown.held_out_groups(["a", "a", "b", "b"]) == ["a", "a", "b", "b"]
    assert unknown.held_out_groups(["a", "a", "a"]) is None  # one performer
    assert unknown.held_out_groups(["a", "unknown", "b", "b"]) is None  # not all named
    assert unknown.held_out_groups(["a", "b", "b"]) is None  # holding out b leaves 1 trial
    assert [list(h) for h in unknown.held_out_sets(["b", "a", "b"], 3)] == [[0, 2], [1]]
    assert [list(h) for h in unknown.held_out_sets(None, 2)] == [[0], [1]]


def test_a_trial_alone_is_a_group_of_one(rng):
    x = rng.multinomial(30, [0.4, 0.3, 0.2, 0.1], size=(6, 2))
    alone = unknown.loo_feature_scores({"dir": x}, random_seed=3)
    assert unknown.loo_feature_scores({"dir": x}, random_seed=3, groups=list("abcdef")) == alone


def test_a_subject_held_out_scores_as_a_new_performer(rng):
    # two performers with their own direction habits, 4 trials each
    x = np.zeros((8, 1, 4))
    for r in range(8):
        x[r, 0] = rng.multinomial(40, [0.7, 0.2, 0.05, 0.05] if r < 4 else [0.2, 0.7, 0.05, 0.05])
    by_trial = unknown.loo_feature_scores({"dir": x}, random_seed=1)
    by_subject = unknown.loo_feature_scores({"dir": x}, random_seed=1, groups=[0] * 4 + [1] * 4)
    # a repetition by a performer the fit has seen scores better than one by a stranger
    assert np.mean(by_subject) < np.mean(by_trial) - 0.1
    assert all(s < t for s, t in zip(by_subject, by_trial, strict=True))


def test_the_shape_of_a_subject_held_out_is_read_under_the_other_subjects(rng):
    from motionpatterns.model import basis as _basis

    edges = np.linspace(0.0, 1.0, 4)
    n_basis = _basis.n_basis(3, "C1")
    u = np.linspace(0.02, 0.98, 40)
    x = _basis.design(u, edges, "C1")
    coefs = rng.normal(0, 0.2, size=(6, 2, n_basis))
    coefs[3:, :, 1] += 3.0  # the second performer draws it bent
    points = [[(u, (c @ x.T).T)] for c in coefs]  # one mode
    kw = dict(noise_sd=np.full(2, 0.1), bounds=[np.array([0.0, 1.0])], edges=edges, continuity="C1")
    by_trial = unknown.loo_shape_scores(points, coefs, **kw)
    by_subject = unknown.loo_shape_scores(points, coefs, **kw, groups=list("aaabbb"))
    assert np.mean(by_subject) < np.mean(by_trial) - 1.0
