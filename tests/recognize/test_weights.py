"""The feature weight and shape temper chosen on held-out trials (recognize.weights)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import log_softmax
from shapes_synthetic import demonstrations

from motionpatterns.recognize import OnlineTracker, classify
from motionpatterns.recognize.classify import beliefs_from_evidence, evidence, feature_weight
from motionpatterns.recognize.library import MotionLibrary
from motionpatterns.recognize.weights import (
    FEATURE_WEIGHTS,
    SHAPE_TEMPERS,
    choose_weights,
    describe_feature_weight,
    held_out_log_score,
)


def test_held_out_log_score_is_the_log_belief_in_the_true_task(rng):
    f, s = rng.normal(size=(6, 3)), rng.normal(size=(6, 3))
    truth = rng.integers(0, 3, size=6)
    direct = log_softmax(0.25 * f + s, axis=1)[np.arange(6), truth].sum()
    assert held_out_log_score(f, s, truth, 0.25) == pytest.approx(direct, rel=1e-12)


def test_the_log_score_counts_the_beliefs_after_every_phase(rng):
    f, s = rng.normal(size=(5, 4, 3)), rng.normal(size=(5, 4, 3))  # (trial, phase, task)
    truth = rng.integers(0, 3, size=5)
    after = np.cumsum(0.5 * f + s, axis=1)  # the evidence after phases 1..4
    direct = sum(log_softmax(after[:, k], axis=1)[np.arange(5), truth].sum() for k in range(4))
    assert held_out_log_score(f, s, truth, 0.5) == pytest.approx(direct, rel=1e-12)


def test_counts_that_mislead_the_first_phases_get_a_smaller_weight(rng):
    """Features that agree with the shape over the whole trial, not after its first phases."""
    n, g, k = 30, 3, 4
    truth = np.arange(n) % g
    own = np.eye(g)[truth][:, None, :] > 0  # (trial, 1, task)
    shape = np.broadcast_to(np.where(own, 1.0, 0.0), (n, k, g)).copy()
    feats = np.zeros((n, k, g))
    feats[:, 0] = np.roll(np.where(own[:, 0], 12.0, 0.0), 1, axis=1)  # phase 1: another task
    feats[:, -1] = np.where(own[:, 0], 24.0, 0.0)  # the last phase: the true task, more so
    whole = (feats.sum(axis=1), shape.sum(axis=1))
    assert choose_weights(*whole, truth, tempers=(1.0,))[0] == 1.0  # whole trials alone: no reason
    assert choose_weights(feats, shape, truth, tempers=(1.0,))[0] < 1.0


def test_counts_that_overstate_their_evidence_get_a_smaller_weight(rng):
    """Features right on most trials but confidently wrong on some: tempered."""
    n, g = 40, 3
    truth = np.arange(n) % g
    shape = np.where(np.eye(g)[truth] > 0, 4.0, 0.0) + rng.normal(0, 0.5, (n, g))
    feats = np.where(np.eye(g)[truth] > 0, 30.0, 0.0)
    wrong = np.arange(n) < 6
    feats[wrong] = np.roll(feats[wrong], 1, axis=1)  # 6 trials: 30 nats for another task
    w, t, scores = choose_weights(feats, shape, truth)
    assert w < 1.0
    assert scores[f"{w:g}/{t:g}"] == max(scores.values())
    assert set(scores) == {f"{a:g}/{b:g}" for a in FEATURE_WEIGHTS for b in SHAPE_TEMPERS}


def test_a_shape_that_overstates_its_evidence_gets_a_smaller_temper(rng):
    """The shape right on most trials but confidently wrong on some: tempered, the counts not."""
    n, g = 40, 3
    truth = np.arange(n) % g
    feats = np.where(np.eye(g)[truth] > 0, 2.0, 0.0) + rng.normal(0, 0.3, (n, g))
    shape = np.where(np.eye(g)[truth] > 0, 200.0, 0.0)
    wrong = np.arange(n) < 6
    shape[wrong] = np.roll(shape[wrong], 1, axis=1)  # 6 trials: 200 nats for another task
    w, t, _ = choose_weights(feats, shape, truth)
    assert t < 0.1
    assert w == 1.0
    tempered = held_out_log_score(feats, shape, truth, w, t)
    assert tempered > held_out_log_score(feats, shape, truth, w)


def test_counts_that_agree_with_the_shape_keep_the_model_weight(rng):
    n, g = 30, 3
    truth = np.arange(n) % g
    feats = np.where(np.eye(g)[truth] > 0, 10.0, 0.0) + rng.normal(0, 0.3, (n, g))
    shape = np.where(np.eye(g)[truth] > 0, 1.0, 0.0)
    assert choose_weights(feats, shape, truth, tempers=(1.0,))[0] == 1.0


@pytest.fixture(scope="module")
def weighted():
    rng = np.random.default_rng(21)
    kinds = ("arc", "line", "zigzag")
    train = {k: demonstrations(k, rng, 5) for k in kinds}
    for ds, who in zip(train["arc"], "aabbc", strict=True):  # the arcs by three performers
        ds.attrs["subject"] = who
    tests = [demonstrations(k, rng, 1, start=5)[0] for k in kinds]
    return MotionLibrary(method="fast").fit(train, random_seed=0), tests


def test_the_weight_scales_the_feature_evidence_only(weighted):
    lib, tests = weighted
    trial = tests[0]
    w0 = lib.feature_weight_
    try:
        lib.feature_weight_ = 1.0
        f = evidence(lib, trial, likelihood="features").draw_loglik
        s = evidence(lib, trial, likelihood="shape").draw_loglik
        unweighted = evidence(lib, trial, likelihood="both")
        lib.feature_weight_ = 0.25
        both = evidence(lib, trial, likelihood="both")
        np.testing.assert_allclose(both.draw_loglik, 0.25 * f + s, rtol=1e-10, atol=1e-10)
        # the unknown-task scores are those of the unweighted counts
        np.testing.assert_allclose(both.scores["features"], unweighted.scores["features"])
    finally:
        lib.feature_weight_ = w0


def test_online_updates_with_a_weight_end_at_the_batch_beliefs(weighted):
    lib, tests = weighted
    w0 = lib.feature_weight_
    try:
        lib.feature_weight_ = 0.25
        for trial in tests:
            ev = evidence(lib, trial, likelihood="both")
            history = OnlineTracker(lib).run(ev.counts, ev.shape_parts)
            np.testing.assert_allclose(history, beliefs_from_evidence(ev).beliefs, atol=1e-9)
            batch = classify(lib, trial)
            np.testing.assert_allclose(history[-1], batch.final.values, atol=1e-9)
    finally:
        lib.feature_weight_ = w0


def test_the_weight_and_its_choice_are_saved_and_shown(weighted, tmp_path):
    lib, _ = weighted
    assert lib.feature_weight_ in FEATURE_WEIGHTS
    back = MotionLibrary.load(lib.save(tmp_path / "lib.nc"))
    assert feature_weight(back) == feature_weight(lib)
    assert lib.shape_temper_ in SHAPE_TEMPERS and back.shape_temper_ == lib.shape_temper_
    assert back.feature_weight_choice_["trials"] == lib.feature_weight_choice_["trials"] == 15
    text = describe_feature_weight(back)
    assert f"weight {feature_weight(lib):g}" in text and "15 training trials held out" in text
    assert f"temper {lib.shape_temper_:g}" in text
    # the arcs were held out by performer, the other shapes (no performer named) by trial
    assert back.calibration_held_out_ == {"arc": "subject", "line": "trial", "zigzag": "trial"}
    assert "subject's other trials where a task names several subjects" in text
    # the pair is chosen together: the best over weights at its temper and over tempers at
    # its weight, one score
    choice = lib.feature_weight_choice_
    by_w, by_t = choice["scores"], choice["tempers"]
    assert sorted(map(float, by_w)) == sorted(FEATURE_WEIGHTS)
    assert sorted(map(float, by_t)) == sorted(SHAPE_TEMPERS)
    w, t = f"{lib.feature_weight_:g}", f"{lib.shape_temper_:g}"
    assert by_w[w] >= max(by_w.values()) - 1e-9 and by_t[t] >= max(by_t.values()) - 1e-9
    assert by_w[w] == pytest.approx(by_t[t], abs=1e-9)


def test_the_subjects_of_the_training_trials_are_saved_and_used(weighted, tmp_path):
    lib, tests = weighted
    assert lib.train_groups_ == {"arc": list("aabbc"), "line": None, "zigzag": None}
    back = MotionLibrary.load(lib.save(tmp_path / "lib.nc"))
    assert back.train_groups_ == lib.train_groups_
    # three performers (2 degrees of freedom; by trial, 4), and the model's prior's 3
    assert back.shape_terms("arc")[0][0].nu == 5
    assert back.shape_terms("line")[0][0].nu == 7
    for trial in tests:
        np.testing.assert_allclose(
            classify(back, trial).beliefs.values, classify(lib, trial).beliefs.values, atol=1e-12
        )


def _subjects(meta, labels) -> None:
    meta["train_groups"]["arc"] = labels


@pytest.mark.parametrize("labels", [list("aab"), "aabbc", {"a": 1}])
def test_a_library_whose_subjects_do_not_fit_its_trials_is_refused(
    weighted, tmp_path, rewrite_model, labels
):
    import json

    from motionpatterns.errors import ModelFileError
    from motionpatterns.recognize.library import LIBRARY_ATTR

    lib, _ = weighted
    path = lib.save(tmp_path / "lib.nc")

    def edit(groups) -> None:
        attrs = groups["posterior"].attrs
        meta = json.loads(attrs[LIBRARY_ATTR])
        _subjects(meta, labels)
        attrs[LIBRARY_ATTR] = json.dumps(meta, sort_keys=True)

    rewrite_model(path, edit)
    with pytest.raises(ModelFileError, match=r"train_groups of task 'arc': not a list of 5"):
        MotionLibrary.load(path)


def test_a_library_of_one_task_has_the_default_temper(weighted):
    from motionpatterns.recognize.shape import DEFAULT_SHAPE_TEMPER

    rng = np.random.default_rng(5)
    one = MotionLibrary(method="fast").fit({"arc": demonstrations("arc", rng, 4)}, random_seed=0)
    assert one.shape_temper_ == DEFAULT_SHAPE_TEMPER and one.feature_weight_ == 1.0
    assert "not chosen on data" in describe_feature_weight(one)


def test_a_library_without_a_shape_temper_is_refused(weighted, tmp_path, rewrite_model):
    import json

    from motionpatterns.errors import ModelFileError
    from motionpatterns.recognize.library import LIBRARY_ATTR

    lib, _ = weighted
    path = lib.save(tmp_path / "lib.nc")

    def edit(groups) -> None:
        attrs = groups["posterior"].attrs
        meta = json.loads(attrs[LIBRARY_ATTR])
        del meta["shape_temper"]
        attrs[LIBRARY_ATTR] = json.dumps(meta, sort_keys=True)

    rewrite_model(path, edit)
    with pytest.raises(ModelFileError, match=r"no shape_temper.*learn it again"):
        MotionLibrary.load(path)


def _half(trial):
    return trial.isel(time=slice(0, trial.sizes["time"] // 2))


def test_the_partial_totals_are_the_beliefs_of_a_trial_in_progress(weighted):
    from motionpatterns.recognize.weights import partial_totals

    lib, tests = weighted
    for trial in tests:
        ev = evidence(lib, _half(trial), partial=True)
        totals = partial_totals(ev, (1.0,))[0, 0]
        np.testing.assert_allclose(
            np.exp(log_softmax(totals)), beliefs_from_evidence(ev).final.values, atol=1e-9
        )


def test_the_partial_temper_multiplies_the_shape_of_trials_in_progress_only(weighted):
    from motionpatterns.recognize.weights import partial_totals

    lib, tests = weighted
    t0 = lib.partial_temper_
    try:
        lib.partial_temper_ = 1.0
        at_one = [evidence(lib, _half(t), partial=True) for t in tests]
        whole = [classify(lib, t).final.values for t in tests]
        lib.partial_temper_ = 2.0
        for trial, one, w in zip(tests, at_one, whole, strict=True):
            two = evidence(lib, _half(trial), partial=True)
            for task, (stacked, _) in two.shape_parts.items():
                np.testing.assert_allclose(stacked, 2.0 * one.shape_parts[task][0], rtol=1e-10)
            # re-mixed at temper 2, the evidence at 1 is the evidence read at 2
            np.testing.assert_allclose(
                partial_totals(one, (2.0,)), partial_totals(two, (1.0,)), rtol=1e-9, atol=1e-9
            )
            np.testing.assert_allclose(classify(lib, trial).final.values, w, atol=1e-12)
    finally:
        lib.partial_temper_ = t0


def test_the_partial_feature_weight_multiplies_the_counts_of_trials_in_progress_only(weighted):
    from motionpatterns.recognize.weights import merge_temper_tables, partial_totals

    lib, tests = weighted
    t0, w0 = lib.partial_temper_, lib.partial_feature_weight_
    try:
        lib.partial_temper_, lib.partial_feature_weight_ = 1.0, 1.0
        whole = [classify(lib, t).final.values for t in tests]
        for trial, w in zip(tests, whole, strict=True):
            half = _half(trial)
            one = evidence(lib, half, partial=True)
            counts = evidence(lib, half, partial=True, likelihood="features")
            lib.partial_feature_weight_ = {0.2: 0.25, 0.6: 0.25}  # 1/4 at every fraction
            quarter = evidence(lib, half, partial=True)
            lib.partial_feature_weight_ = 1.0
            for task in one.shape_parts:  # the shape is untouched
                np.testing.assert_allclose(
                    quarter.shape_parts[task][0], one.shape_parts[task][0], rtol=1e-12
                )
            np.testing.assert_allclose(
                quarter.draw_loglik - one.draw_loglik, -0.75 * counts.draw_loglik, atol=1e-9
            )
            # re-mixed at weight 1/4, the evidence at 1 is the evidence read at 1/4
            np.testing.assert_allclose(
                partial_totals(one, (1.0,), counts, (0.25,)),
                partial_totals(quarter, (1.0,)),
                rtol=1e-9,
                atol=1e-9,
            )
            lib.partial_feature_weight_ = 0.25  # complete trials keep the library's weight
            np.testing.assert_allclose(classify(lib, trial).final.values, w, atol=1e-12)
            lib.partial_feature_weight_ = 1.0
        with pytest.raises(ValueError, match="need the evidence of the counts alone"):
            partial_totals(one, (1.0,), None, (0.5,))
        # joined libraries weigh a trial in progress's counts at the smallest weight of each
        assert merge_temper_tables([{0.2: 0.5, 0.6: 1.0}, 0.25]) == {0.2: 0.25, 0.6: 0.25}
    finally:
        lib.partial_temper_, lib.partial_feature_weight_ = t0, w0


def test_the_partial_temper_is_chosen_saved_and_shown(weighted, tmp_path, rewrite_model):
    import json

    from motionpatterns.recognize.classify import partial_feature_weight
    from motionpatterns.recognize.library import LIBRARY_ATTR
    from motionpatterns.recognize.weights import (
        PARTIAL_FEATURE_WEIGHTS,
        PARTIAL_FRACTIONS,
        PARTIAL_TEMPERS,
    )

    lib, _ = weighted
    choice = lib.feature_weight_choice_["partial"]
    table = lib.partial_temper_
    weights = lib.partial_feature_weight_
    # a temper and a feature weight for each fraction read that has reads, together the best
    # held-out score there: the best over tempers at the weight chosen, and over weights at
    # the temper chosen
    assert table and set(table) <= set(PARTIAL_FRACTIONS)
    assert set(weights) == set(table)
    assert {float(f): t for f, t in choice["tempers"].items()} == table
    assert {float(f): w for f, w in choice["feature_weights"].items()} == weights
    # three tasks are too few to fill the budget of held-out sets at two each: every set of
    # each is read (the arcs' three performers, five lines, five zigzags), each at 3 fractions
    assert choice["reads"] == 3 * (5 + 5 + 5)
    for f, temper in table.items():
        assert temper in PARTIAL_TEMPERS
        assert weights[f] in PARTIAL_FEATURE_WEIGHTS
        scores = {float(k): v for k, v in choice["scores"][f"{f:g}"].items()}
        by_w = {float(k): v for k, v in choice["weight_scores"][f"{f:g}"].items()}
        assert sorted(scores) == sorted(PARTIAL_TEMPERS)
        assert sorted(by_w) == sorted(PARTIAL_FEATURE_WEIGHTS)
        assert scores[temper] >= max(scores.values()) - 1e-9  # ties keep the nearest to 1
        assert by_w[weights[f]] >= max(by_w.values()) - 1e-9
        assert by_w[weights[f]] == pytest.approx(scores[temper], abs=1e-9)
        assert partial_feature_weight(lib, f) == pytest.approx(weights[f])
    path = lib.save(tmp_path / "lib.nc")
    back = MotionLibrary.load(path)
    assert back.partial_temper_ == table
    assert back.partial_feature_weight_ == weights
    shown = describe_feature_weight(back)
    first = min(table)
    assert f"trials in progress at tempers {table[first]:g} after {100 * first:g} %" in shown
    assert f"their counts at weights {weights[first]:g} after {100 * first:g} %" in shown
    assert "chosen on" in shown

    def edit(groups) -> None:  # a file learned before the temper and the weight were chosen
        attrs = groups["posterior"].attrs
        meta = json.loads(attrs[LIBRARY_ATTR])
        del meta["partial_temper"]
        del meta["partial_feature_weight"]
        attrs[LIBRARY_ATTR] = json.dumps(meta, sort_keys=True)

    rewrite_model(path, edit)
    old = MotionLibrary.load(path)
    assert old.partial_temper_ == 1.0
    assert old.partial_feature_weight_ is None  # the counts weighed as complete trials'
    assert partial_feature_weight(old, 0.3) == old.feature_weight_

    def bad(groups) -> None:
        attrs = groups["posterior"].attrs
        meta = json.loads(attrs[LIBRARY_ATTR])
        meta["partial_feature_weight"] = {"0.2": -1.0}
        attrs[LIBRARY_ATTR] = json.dumps(meta, sort_keys=True)

    rewrite_model(path, bad)
    from motionpatterns.errors import ModelFileError

    with pytest.raises(ModelFileError, match=r"partial_feature_weight -1\.0 is not in"):
        MotionLibrary.load(path)


def test_a_sampled_library_chooses_its_temper_on_its_closed_form_twin(weighted, monkeypatch):
    # a NUTS posterior cannot take in a task learned with the closed forms: the held-out
    # tasks are added to the same tasks learned with them, at the library's weights
    from motionpatterns.recognize.weights import _closed_form_library

    lib, _ = weighted
    rng = np.random.default_rng(21)
    kinds = ("arc", "line", "zigzag")
    train = {k: demonstrations(k, rng, 5) for k in kinds}
    assert _closed_form_library(lib, train, 0) is lib
    monkeypatch.setattr(lib, "method", "nuts")
    twin = _closed_form_library(lib, train, 0)
    assert twin is not lib and twin.method == "fast" and twin.tasks == lib.tasks
    assert (twin.feature_weight_, twin.shape_temper_) == (lib.feature_weight_, lib.shape_temper_)
    assert twin.feature_weight_choice_ is None  # it serves the choice, makes none


def test_the_temper_of_trials_in_progress_follows_how_much_was_read():
    from motionpatterns.recognize.core import temper_at
    from motionpatterns.recognize.weights import check_temper_table, merge_temper_tables

    table = {0.2: 0.25, 0.4: 1.0, 0.6: 4.0}
    assert temper_at(table, 0.0) == 0.25 and temper_at(table, 0.9) == 4.0  # held at the ends
    assert temper_at(table, 0.3) == pytest.approx(0.5)  # halfway in the logarithm
    assert temper_at(2.0, 0.3) == 2.0  # one temper for every fraction
    # joined libraries take the least confident temper at each fraction either chose
    assert merge_temper_tables([table, 0.5]) == {0.2: 0.25, 0.4: 0.5, 0.6: 0.5}
    assert merge_temper_tables([2.0, 0.5]) == 0.5
    assert check_temper_table({"0.2": 1, "0.6": 2}) == {0.2: 1.0, 0.6: 2.0}  # from JSON
    for bad in ({"0.2": 0.0}, {"1.5": 1.0}, {}, 100.0):
        with pytest.raises(ValueError, match="partial_temper"):
            check_temper_table(bad)
