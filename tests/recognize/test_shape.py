"""The trajectory-shape likelihood and classification of trials in progress."""

from __future__ import annotations

import numpy as np
import pytest
from evidence_paths import assert_same_evidence, stacked_and_task_by_task
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats
from shapes_synthetic import demonstration, demonstrations

from motionpatterns.io.format import position_trial
from motionpatterns.model import basis as _basis
from motionpatterns.model.basis import trial_coefficients
from motionpatterns.recognize import MotionLibrary, classify
from motionpatterns.recognize.shape import (
    fitted_directions,
    full_positions,
    partial_positions,
    phase_points,
    shape_loglik,
    shape_terms,
    student_t_logpdf,
    subject_groups,
    trial_spread,
    warp_rows,
    warped_times,
)

CONFIG = {"segment": {"method": "arclength", "n_phases": 4}, "align": {"reference": "time"}}


@pytest.fixture(scope="module")
def shapes_library():
    rng = np.random.default_rng(11)
    train = {k: demonstrations(k, rng, 7) for k in ("arc", "line", "zigzag")}
    test = {k: demonstrations(k, rng, 4, start=7) for k in ("arc", "line", "zigzag")}
    lib = MotionLibrary(config=CONFIG, model_config={"segments_per_phase": 2}, method="fast").fit(
        train, random_seed=0
    )
    return lib, test


def test_student_t_matches_scipy(rng):
    x, loc, scale = rng.normal(size=5), rng.normal(size=5), rng.uniform(0.5, 2, size=5)
    for nu in (1.0, 4.0, 30.0):
        want = stats.t.logpdf(x, nu, loc=loc, scale=scale)
        np.testing.assert_allclose(student_t_logpdf(x, loc, scale, nu), want, rtol=1e-10)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(0.05, 1.0), min_size=2, max_size=6), st.integers(1, 20))
def test_phase_points_lie_inside_their_phases(widths, k):
    b = np.concatenate([[0.0], np.cumsum(widths)]) / np.sum(widths)
    u = phase_points(b, k)
    assert u.shape == (len(widths), k)
    assert np.all(u > b[:-1, None]) and np.all(u < b[1:, None])


def test_full_positions_follow_the_trials_own_phases():
    t = np.linspace(0.0, 4.0, 401)
    y = np.c_[t, t**2]
    bounds = np.array([0.0, 0.5, 1.0])
    # the trial's first phase takes 1 s of 4: task time 0.25 is 0.5 s into the trial
    u, phase, pts = full_positions(t, y, bounds, [0.0, 1.0], [1.0, 4.0], k=2)
    np.testing.assert_allclose(u, [0.125, 0.375, 0.625, 0.875])
    np.testing.assert_array_equal(phase, [0, 0, 1, 1])
    np.testing.assert_allclose(pts[:, 0], [0.25, 0.75, 1.75, 3.25], atol=1e-9)


def test_partial_positions_are_evenly_spaced_in_the_trials_clock():
    t = np.linspace(10.0, 11.0, 101)
    elapsed, pts = partial_positions(t, np.c_[t, -t], spacing=0.1)
    np.testing.assert_allclose(elapsed, np.arange(10) * 0.1 + 0.05)
    np.testing.assert_allclose(pts[:, 0], 10.0 + elapsed)


def test_predictive_is_wide_where_trials_spread_and_narrow_where_they_agree(rng):
    edges = _basis.segment_edges(np.array([0.0, 0.5, 1.0]), 1)
    t = np.linspace(0, 1, 50)
    trials = []
    for _ in range(8):  # curves that agree at t = 1 and spread at t = 0
        start = rng.normal(0, 3.0)
        trials.append(np.c_[start * (1 - t) ** 2, np.zeros_like(t)])
    y = np.concatenate(trials)
    tt = np.tile(t, 8)
    r = np.repeat(np.arange(8), t.size)
    coefs = trial_coefficients(tt, y, r, edges, "C1")
    terms = shape_terms([0.0, 0.5, 1.0], edges, "C1", coefs.mean(0)[None], coefs, [0.01, 0.01])
    _, scale = terms.predictive(np.array([0.0, 1.0]))
    assert scale[0, 0] > 1.0 > 0.05 > scale[1, 0]
    assert terms.nu == 7


def _covariance(spread: np.ndarray) -> np.ndarray:
    """(axis, basis, basis): the trial covariance that ``spread`` rows stand for."""
    return np.einsum("rai,raj->aij", spread, spread)


def test_trial_spread_without_subjects_is_the_trials_sample_covariance(rng):
    dev = rng.normal(size=(6, 2, 4))
    dev -= dev.mean(0)
    spread, nu = trial_spread(dev)
    want = np.stack([np.cov(dev[:, a, :], rowvar=False) for a in range(2)])
    np.testing.assert_allclose(_covariance(spread), want, rtol=1e-12)
    assert nu == 5
    # one subject, or one trial per subject: nothing to tell subjects from trials
    for groups in ("aaaaaa", "abcdef"):
        again, nu_again = trial_spread(dev, list(groups))
        np.testing.assert_allclose(_covariance(again), want, rtol=1e-12)
        assert nu_again == 5


def test_trial_spread_of_subjects_is_a_new_subjects_covariance(rng):
    groups = list("aaabbbbcc")
    dev = rng.normal(size=(9, 2, 3))
    dev -= dev.mean(0)
    spread, nu = trial_spread(dev, groups)
    labels = np.array(groups)
    means = np.stack([dev[labels == g].mean(0) for g in "abc"])
    between = np.stack([np.cov(means[:, a, :], rowvar=False) for a in range(2)])
    within = dev - means[["abc".index(g) for g in groups]]
    w = np.einsum("rai,raj->aij", within, within) / (9 - 3)
    # B + (1 - 1/n) W, n = 3 trials per subject on average
    np.testing.assert_allclose(_covariance(spread), between + (1 - 3 / 9) * w, rtol=1e-12)
    assert nu == 2


def test_two_subjects_are_too_few_to_predict_a_new_ones_trial():
    # held out one at a time, the other could not show how subjects differ
    assert subject_groups(list("aabbb")) is None
    assert subject_groups(list("aabbc")) == list("aabbc")
    assert subject_groups(None) is None


def test_a_new_subjects_trial_lies_in_the_predictive_band_as_often_as_it_says():
    """Trials share their subject's style: a band from 3 subjects x 7 trials covers a new
    subject's trial at its nominal rate only when it is predicted as a new subject's."""
    rng = np.random.default_rng(5)
    n_rep, n_sub, n_trial = 4000, 3, 7
    groups = np.repeat(np.arange(n_sub), n_trial)
    hit = {"subject": 0, "trial": 0}
    for _ in range(n_rep):
        style = rng.normal(0.0, 1.0, n_sub)  # between subjects
        x = style[groups] + rng.normal(0.0, 0.3, groups.size)  # within a subject
        new = rng.normal(0.0, 1.0) + rng.normal(0.0, 0.3)
        dev = (x - x.mean())[:, None, None]
        for kind, g in (("subject", list(groups)), ("trial", None)):
            spread, nu = trial_spread(dev, g)
            half = stats.t.ppf(0.95, nu) * np.sqrt(np.sum(spread**2))
            hit[kind] += abs(new - x.mean()) <= half
    # the 90 % band (Monte Carlo sd about 0.005); by trial, about 0.71
    assert 0.88 < hit["subject"] / n_rep < 0.925
    assert hit["trial"] / n_rep < 0.80


@pytest.mark.parametrize(
    ("invariance", "n_axis", "n_dir"),
    [
        ("absolute", 2, 0),
        ("translation", 3, 3),
        ("translation+scale", 2, 3),
        ("similarity", 2, 4),
        ("similarity", 3, 5),
    ],
)
def test_fitted_directions_are_orthonormal_shifts_sizes_and_turns(rng, invariance, n_axis, n_dir):
    path = rng.normal(size=(12, n_axis))
    e = fitted_directions(path, invariance)
    assert e.shape == (n_dir, 12, n_axis)
    gram = np.einsum("ipa,jpa->ij", e, e)
    np.testing.assert_allclose(gram, np.eye(n_dir), atol=1e-12)
    # a small shift, change of size and turn within the invariance lies in their span
    centred = path - path.mean(0)
    turn = np.zeros_like(path)  # in the x-y plane (about the vertical in 3-D)
    turn[:, 0], turn[:, 1] = -centred[:, 1], centred[:, 0]
    move = {
        "translation": np.array([0.3, -0.2, 0.1][:n_axis]) + 0 * path,
        "translation+scale": 0.4 - 0.05 * centred,
        "similarity": 0.2 + 0.05 * centred + 0.02 * turn,
    }.get(invariance)
    if move is not None:
        left = move - np.einsum("dpa,d->pa", e, np.einsum("pa,dpa->d", move, e))
        np.testing.assert_allclose(left, 0.0, atol=1e-12)


def test_a_fitted_prefix_is_predicted_without_the_trials_differences_in_place_and_size():
    """Training trials that differ only in where and how large they were made: once a
    trial in progress is fitted onto the mean path, only the noise is left to predict it."""
    edges = _basis.segment_edges(np.array([0.0, 1.0]), 2)
    t = np.linspace(0, 1, 80)
    path = np.c_[np.cos(2 * t), np.sin(3 * t)]
    rng = np.random.default_rng(2)
    trials = [rng.normal(0, 2.0, 2) + rng.uniform(0.5, 2.0) * path for _ in range(8)]
    r = np.repeat(np.arange(8), t.size)
    coefs = trial_coefficients(np.tile(t, 8), np.concatenate(trials), r, edges, "C1")
    noise = np.array([0.01, 0.01])
    terms = shape_terms([0.0, 1.0], edges, "C1", coefs.mean(0)[None], coefs, noise)
    u = np.linspace(0.02, 0.3, 10)
    _, plain = terms.predictive(u)
    _, fitted = terms.predictive(u, fitted="translation+scale")
    assert plain.min() > 1.0  # the trials' places and sizes
    # each trial is the mean path moved and scaled: the noise alone is left
    np.testing.assert_allclose(fitted, 0.01, rtol=1e-6)
    _, shifted = terms.predictive(u, fitted="translation")
    assert shifted.max() > 10 * fitted.max()  # a shift alone leaves the sizes
    # every reading (time scale) is fitted on its own
    _, two = terms.predictive(np.stack([u, 0.5 * u]), fitted="translation+scale")
    np.testing.assert_allclose(two[:10], fitted)
    np.testing.assert_allclose(two[10:], terms.predictive(0.5 * u, fitted="translation+scale")[1])


def test_tempered_phase_weight_is_one_point(rng):
    edges = _basis.segment_edges(np.array([0.0, 1.0]), 1)
    coefs = rng.normal(size=(5, 2, _basis.n_basis(1, "C1")))
    terms = shape_terms([0.0, 1.0], edges, "C1", coefs.mean(0)[None], coefs, [0.1, 0.1])
    u = np.linspace(0.05, 0.95, 10)
    pts = rng.normal(size=(10, 2))
    step, lp = shape_loglik(terms, u, np.zeros(10, dtype=int), pts, weight=1 / 10)
    np.testing.assert_allclose(step[0, 0], lp.mean())


def test_a_noisier_sensor_widens_the_predictive_by_its_own_noise(rng):
    edges = _basis.segment_edges(np.array([0.0, 1.0]), 1)
    coefs = rng.normal(size=(5, 2, _basis.n_basis(1, "C1")))
    u = np.linspace(0.05, 0.95, 10)
    pts = rng.normal(size=(10, 2))

    def lp(noise, sensor=None):
        terms = shape_terms([0.0, 1.0], edges, "C1", coefs.mean(0)[None], coefs, noise)
        return shape_loglik(terms, u, np.zeros(10, dtype=int), pts, 0.1, sensor_sd=sensor)[1]

    # quieter than the training trials' noise: nothing changes
    np.testing.assert_allclose(lp([0.3, 0.3], [0.1, 0.2]), lp([0.3, 0.3]), rtol=1e-12)
    # noisier on one axis: that axis is read with the trial's own noise
    np.testing.assert_allclose(lp([0.3, 0.3], [2.0, 0.1]), lp([2.0, 0.3]), rtol=1e-12)


def test_a_noisy_recording_of_a_known_shape_is_not_refuted(shapes_library):
    """Sensor noise 5 times the training trials' leaves the right task likely."""
    lib, test = shapes_library
    rng = np.random.default_rng(3)
    for task, trials in test.items():
        for trial in trials:
            noisy = trial.copy()
            noisy["position"] = trial["position"] + rng.normal(0, 1.5, trial["position"].shape)
            c = classify(lib, noisy, likelihood="shape", max_draws=200)
            assert c.predicted == task
            assert float(c.final.sel(task=task)) > 0.5


def test_shape_likelihood_recognises_new_demonstrations(shapes_library):
    lib, test = shapes_library
    for task, trials in test.items():
        for trial in trials:
            for likelihood in ("shape", "both"):
                c = classify(lib, trial, likelihood=likelihood, max_draws=200)
                assert c.predicted == task
                assert c.decision == task
                assert np.allclose(c.beliefs.sum("task"), 1.0)


def test_early_classification_from_a_fifth_of_the_trial(shapes_library):
    lib, test = shapes_library
    hits = 0
    for task, trials in test.items():
        for trial in trials:
            part = trial.isel(time=slice(0, trial.sizes["time"] // 5))
            c = classify(lib, part, likelihood="both", partial=True, max_draws=200)
            hits += c.predicted == task
            assert not c.unknown  # novelty is judged on complete trials only
    assert hits >= 11  # of 12


def test_partial_mode_on_a_whole_trial_agrees_with_batch(shapes_library):
    lib, test = shapes_library
    trial = test["zigzag"][0]
    batch = classify(lib, trial, likelihood="both", max_draws=200)
    online = classify(lib, trial, likelihood="both", partial=True, max_draws=200)
    assert online.predicted == batch.predicted == "zigzag"


def test_unknown_shape_is_reported(shapes_library):
    lib, _ = shapes_library
    t = np.linspace(0.0, 2.0, 400)
    spiral = np.c_[t * 10 * np.cos(6 * t), t * 10 * np.sin(6 * t)][::-1]
    trial = position_trial(t, spiral - spiral[-1], task="spiral", trial_id="s", units="mm")
    c = classify(lib, trial, likelihood="both", max_draws=200)
    assert c.unknown and c.decision == "unknown"
    assert c.unknown_kind == "shape"
    assert c.to_dict()["decision"] == "unknown"


def test_shape_needs_a_trajectory_part(shapes_library):
    lib, test = shapes_library
    no_traj = MotionLibrary(config=CONFIG, trajectory=False, method="fast").fit(
        {k: v[:3] for k, v in test.items()}, random_seed=0
    )
    with pytest.raises(Exception, match="trajectory"):
        classify(no_traj, test["arc"][0], likelihood="shape")
    with pytest.raises(Exception, match="likelihood"):
        classify(lib, test["arc"][0], likelihood="nonsense")


def test_online_tracker_with_shape_equals_batch(shapes_library):
    from motionpatterns.recognize import OnlineTracker
    from motionpatterns.recognize.classify import beliefs_from_evidence, evidence

    lib, test = shapes_library
    trial = test["arc"][1]
    ev = evidence(lib, trial, likelihood="both", max_draws=200)
    batch = beliefs_from_evidence(ev)
    tracker = OnlineTracker(lib, max_draws=200)
    history = tracker.run(ev.counts, ev.shape_parts)
    np.testing.assert_allclose(history, batch.beliefs.values, atol=1e-9)
    only_shape = evidence(lib, trial, likelihood="shape", max_draws=200)
    history = OnlineTracker(lib, max_draws=200).run(None, only_shape.shape_parts)
    np.testing.assert_allclose(history, beliefs_from_evidence(only_shape).beliefs, atol=1e-9)


def test_multi_modal_task_has_one_curve_per_mode(rng):
    # demonstrations from two separate start regions of one task
    trials = []
    for k in range(8):
        xy, t = demonstration("line", rng)
        if k % 2:
            xy = xy * np.array([-1.0, 1.0])  # the mirrored way
        trials.append(position_trial(t, xy, task="two_ways", trial_id=f"w{k}", units="mm"))
    lib = MotionLibrary(config=CONFIG, model_config={"segments_per_phase": 2}, method="fast").fit(
        {"two_ways": trials[:6], "arc": demonstrations("arc", rng, 5)}, random_seed=0
    )
    assert sorted(set(lib.task_modes_["two_ways"])) == [0, 1]
    assert set(lib.task_modes_["arc"]) == {0}
    starts = [lib.generalized("two_ways", mode=m)["mean"].values[0, 0] for m in (0, 1)]
    assert starts[0] * starts[1] < 0  # one curve per way, not their average near 0
    for trial in trials[6:]:
        c = classify(lib, trial, likelihood="both", max_draws=100)
        assert c.decision == "two_ways"
        own = int(np.sign(trial["position"].values[0, 0]) != np.sign(starts[0]))
        assert np.argmax(c.modes["two_ways"]) == own


@pytest.mark.parametrize("partial", [False, True])
def test_cached_descriptions_and_predictives_give_the_beliefs_of_a_cold_library(
    shapes_library, partial
):
    lib, test = shapes_library
    trial = test["line"][1]
    if partial:
        trial = trial.isel(time=slice(0, trial.sizes["time"] // 2))
    warm = [classify(lib, trial, likelihood="both", partial=partial, max_draws=200)]
    warm.append(classify(lib, trial, likelihood="both", partial=partial, max_draws=200))
    for attr in ("_shape_cache", "_count_cache"):
        if hasattr(lib, attr):
            delattr(lib, attr)
    cold = classify(lib, trial, likelihood="both", partial=partial, max_draws=200)
    for c in warm:
        np.testing.assert_allclose(c.beliefs.values, cold.beliefs.values, rtol=0, atol=1e-9)
        np.testing.assert_allclose(c.low.values, cold.low.values, rtol=0, atol=1e-9)


def test_the_predictive_cache_is_bounded(rng):
    from motionpatterns.recognize.shape import PREDICTIVE_CACHE_SIZE

    edges = _basis.segment_edges(np.array([0.0, 1.0]), 1)
    coefs = rng.normal(size=(5, 2, _basis.n_basis(1, "C1")))
    terms = shape_terms([0.0, 1.0], edges, "C1", coefs.mean(0)[None], coefs, [0.1, 0.1])
    first = terms.predictive(np.linspace(0, 1, 7))
    assert terms.predictive(np.linspace(0, 1, 7)) is first  # the same times: computed once
    for n in range(3, 30):
        terms.predictive(np.linspace(0, 1, n))
    assert len(terms._cache) == PREDICTIVE_CACHE_SIZE


def test_a_reading_that_begins_a_kept_one_takes_its_basis_rows_and_no_other(rng):
    """A trial in progress is read at the same instants every time, one more as it goes
    on: the basis rows of a reading are kept and a later reading that begins with the
    same instants takes them, value by value; one that differs anywhere does not."""
    edges = _basis.segment_edges(np.array([0.0, 1.0]), 3)
    coefs = rng.normal(size=(6, 2, _basis.n_basis(3, "C1")))
    draws = coefs.mean(0) + 0.1 * rng.normal(size=(40, 2, coefs.shape[-1]))
    terms = shape_terms([0.0, 1.0], edges, "C1", draws, coefs, [0.1, 0.1])
    fresh = lambda u: shape_terms([0.0, 1.0], edges, "C1", draws, coefs, [0.1, 0.1]).predictive(  # noqa: E731
        u, fitted="translation+scale"
    )
    grid = np.minimum(0.05 * (np.arange(30) + 0.5), 1.0)  # clipped: the task is over
    for n in (30, 12, 20, 3):
        u = np.stack([grid[:n], 0.7 * grid[:n]])
        loc, scale = terms.predictive(u, fitted="translation+scale")
        ref_loc, ref_scale = fresh(u)
        np.testing.assert_allclose(loc, ref_loc, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(scale, ref_scale, rtol=1e-12)
    moved = grid[:12].copy()
    moved[-1] -= 1e-3  # the same first instants, another last one
    loc, scale = terms.predictive(moved[None], fitted="translation+scale")
    ref_loc, ref_scale = fresh(moved[None])
    np.testing.assert_allclose(loc, ref_loc, rtol=1e-12, atol=1e-14)
    assert not np.allclose(loc[:, -1], fresh(grid[None, :12])[0][:, -1])


@pytest.fixture(scope="module")
def two_ways():
    """A task drawn two ways (two modes) beside an arc, and two more trials of it."""
    rng = np.random.default_rng(5)
    trials = []
    for k in range(8):
        xy, t = demonstration("line", rng)
        xy = xy * np.array([-1.0, 1.0]) if k % 2 else xy
        trials.append(position_trial(t, xy, task="two_ways", trial_id=f"w{k}", units="mm"))
    lib = MotionLibrary(config=CONFIG, model_config={"segments_per_phase": 2}, method="fast").fit(
        {"two_ways": trials[:6], "arc": demonstrations("arc", rng, 5)}, random_seed=0
    )
    return lib, trials


@pytest.mark.parametrize("shape_points", [False, True])
def test_every_mode_at_once_scores_a_trial_as_mode_by_mode(
    two_ways, rng, monkeypatch, shape_points
):
    """Jointly, and point by point (the feature weight's choice reads complete trials so)."""
    lib, trials = two_ways
    assert len(lib.shape_terms("two_ways")[0]) == 2
    noisy = trials[6].copy()
    noisy["position"] = noisy["position"] + rng.normal(0, 2.0, noisy["position"].shape)
    for trial in (trials[6], trials[7], noisy):
        kw = {"likelihood": "both", "max_draws": 100, "shape_points": shape_points}
        assert_same_evidence(*stacked_and_task_by_task(monkeypatch, lib, trial, **kw))


def test_a_trial_in_progress_is_scored_at_once_as_task_by_task(two_ways, monkeypatch):
    """Every mode, task and time scale stacked equals each scored on its own."""
    lib, trials = two_ways
    assert len(lib.shape_terms("two_ways")[0]) == 2
    n = trials[6].sizes["time"]
    for trial, share in ((trials[6], 0.3), (trials[7], 0.6), (trials[6], 1.0)):
        part = trial.isel(time=slice(0, max(3, int(share * n))))
        # moved and scaled: the tasks' frames and Jacobians differ
        part = part.assign(position=3.0 * part["position"] + 40.0)
        stacked, single = stacked_and_task_by_task(
            monkeypatch, lib, part, likelihood="both", partial=True, max_draws=100
        )
        assert_same_evidence(stacked, single)


def test_a_trial_in_progress_is_counted_as_its_features_dataset(shapes_library):
    """The steps classed about each task's origin in NumPy: the counts of trial_features."""
    import importlib

    from motionpatterns.features import phase_counts, trial_features
    from motionpatterns.frame import frame_dataset

    mod = importlib.import_module("motionpatterns.recognize.classify")
    lib, test = shapes_library
    trial = test["zigzag"][0]
    part = trial.isel(time=slice(0, trial.sizes["time"] // 2))
    views = mod.describe_query(lib, part, partial=True)
    frames = mod._partial_frames(lib, part)
    common = mod._common_scale(frames)
    configs = mod._task_configs(lib)
    for task in lib.tasks:
        moving, frame, _, _ = frames[task]
        f = configs[task][0]["features"]
        origin = common.apply(frame.invert(np.asarray(lib.task_timing_[task]["end"])))
        described = frame_dataset(moving, common)
        feats = trial_features(
            described, system=f["system"], step=f["step"], fraction=f["fraction"], origin=origin
        )
        timing = lib.task_timing_[task]
        t = described["time"].values
        edges = t[0] + np.asarray(timing["time_bounds"]) * timing["duration"]
        labels = mod._labels_from_edges(t, edges, lib.task_phases_[task])
        want = phase_counts(feats, labels, kind="direction").sel(phase=lib.task_phases_[task])
        np.testing.assert_array_equal(views[task].counts["dir"], want.values)
        assert views[task].counts["dir"].sum() > 5


def test_a_trial_in_progress_is_framed_on_the_mode_it_follows(two_ways):
    import importlib

    classify_mod = importlib.import_module("motionpatterns.recognize.classify")
    lib, trials = two_ways
    modes = classify_mod.shape_terms_of(lib)["two_ways"][0]  # those the frames are fitted on
    chosen = []
    for trial in (trials[6], trials[7]):  # drawn one way and mirrored
        part = trial.isel(time=slice(0, int(0.4 * trial.sizes["time"])))
        path = (part["time"].values, part["position"].transpose("time", "axis").values)
        _, job = classify_mod._partial_frame(lib, "two_ways", path, "translation+scale")
        assert job is not None  # the default turn prior
        chosen.append(next(m for m, tm in enumerate(modes) if tm is job.terms))
    assert sorted(chosen) == [0, 1]


@pytest.fixture(scope="module")
def tight_and_loose():
    """A task drawn two ways: one tight and evenly paced, one loose that starts slowly."""
    rng = np.random.default_rng(11)
    trials = []
    for k in range(8):
        s = np.linspace(0.0, 1.0, 400)
        if k % 2:  # the second way: mirrored, bent by a different amount each time, slow start
            w = s**1.6
            xy = np.c_[-20 + 40 * w, 5 * w + rng.normal(0, 3.0) * np.sin(np.pi * w)]
        else:
            xy = np.c_[20 - 40 * s, 5 * s]
        xy = xy + rng.normal(0, 0.2, size=xy.shape)
        t = np.linspace(0.0, 2.0, 400)
        trials.append(position_trial(t, xy, task="two_ways", trial_id=f"w{k}", units="mm"))
    lib = MotionLibrary(config=CONFIG, model_config={"segments_per_phase": 2}, method="fast").fit(
        {"two_ways": trials, "arc": demonstrations("arc", rng, 5)}, random_seed=0
    )
    return lib


def test_each_mode_is_read_with_its_own_spread_and_timing(tight_and_loose):
    from motionpatterns.pipeline import PHASE_START_NTIME
    from motionpatterns.recognize.library import mode_bounds

    lib = tight_and_loose
    labels = np.asarray(lib.task_modes_["two_ways"])
    assert sorted(set(labels)) == [0, 1] and np.all(labels == np.arange(8) % 2)
    # each mode's phase bounds are its own trials' mean; the slow start passes them later
    starts = lib.data_["two_ways"][PHASE_START_NTIME].values
    bounds = mode_bounds(lib, "two_ways")
    for m in (0, 1):
        np.testing.assert_allclose(bounds[m][1:-1], starts[labels == m, 1:].mean(0), atol=1e-9)
    assert np.all(bounds[1][1:-1] > bounds[0][1:-1] + 0.05)
    terms, _ = lib.shape_terms("two_ways")
    assert [tm.bounds.tolist() for tm in terms] == [b.tolist() for b in bounds]
    # the tight way's band is narrower than the loose way's (not pooled over the ways)
    u = np.linspace(0.05, 0.95, 10)
    tight, loose = (terms[m].predictive(u)[1] for m in (0, 1))
    assert np.mean(loose**2) > 3 * np.mean(tight**2)
    # and its held-out trials score higher (the calibration reads each trial as a new one)
    scores = np.asarray(lib.calibration_["two_ways"]["shape"])
    assert scores[labels == 0].min() > scores[labels == 1].max()
    # a file keeps them
    assert lib.task_timing_["two_ways"]["mode_bounds"] == [b.tolist() for b in bounds]


def test_mode_bounds_of_a_file_are_checked(tight_and_loose, tmp_path):
    from motionpatterns.errors import ModelFileError

    lib = tight_and_loose
    path = lib.save(tmp_path / "two.nc")
    again = MotionLibrary.load(path)
    kept = again.task_timing_["two_ways"]["mode_bounds"]
    assert kept == lib.task_timing_["two_ways"]["mode_bounds"]
    again.task_timing_["two_ways"]["mode_bounds"] = [[0.0, 0.6, 0.5, 0.7, 1.0]] * 2
    bad = again.save(tmp_path / "bad.nc")
    with pytest.raises(ModelFileError, match="mode_bounds"):
        MotionLibrary.load(bad)


def test_modes_are_distinct_ways_not_small_differences(rng):
    from motionpatterns.recognize.modes import split_modes

    s = np.linspace(0.0, 1.0, 100)
    # one straight stroke drawn at five paces: the trials differ along it only
    paces = [s + 0.04 * rng.normal() * np.sin(np.pi * s) for _ in range(5)]
    one_way = np.stack([np.c_[2 * w - 1, 0.2 * w - 0.1] for w in paces])
    one_way[3] = np.c_[2 * s**1.3 - 1, 0.2 * s**1.3 - 0.1]  # one a little slower at first
    assert np.all(split_modes(one_way) == 0)
    assert split_modes(one_way, min_separation=0.0).max() > 0  # by their variance alone
    # the same strokes drawn two ways, left to right and right to left
    two_ways = np.concatenate([one_way, one_way[:, :, ::-1] * [-1, 1]])
    two_ways[5:] = -one_way
    labels = split_modes(two_ways)
    assert np.all(labels == (np.arange(10) >= 5))
    # a separation asked for beyond theirs keeps them one
    assert np.all(split_modes(two_ways, min_separation=1.5) == 0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.05, 2.0), min_size=2, max_size=6), st.floats(0.2, 3.0))
def test_a_trial_timed_as_a_training_trial_is_read_at_the_bounds_that_trial_was_registered_on(
    widths, stretch
):
    """Its phase starts fall on the bounds, mid-phase on mid-bounds, and after its end on 1."""
    seconds = np.concatenate([[0.0], np.cumsum(widths)])
    bounds = np.concatenate([[0.0], np.cumsum(np.sort(widths))[:-1] / np.sum(widths), [1.0]])
    rows = np.stack([seconds, stretch * seconds])
    np.testing.assert_allclose(warped_times(seconds, rows, bounds)[0], bounds, atol=1e-12)
    np.testing.assert_allclose(warped_times(stretch * seconds, rows, bounds)[1], bounds, atol=1e-12)
    mid = (seconds[:-1] + seconds[1:]) / 2
    want = (bounds[:-1] + bounds[1:]) / 2
    np.testing.assert_allclose(warped_times(mid, rows, bounds)[0], want, atol=1e-12)
    late = warped_times([4.0 * max(stretch, 1.0) * seconds[-1]], rows, bounds)
    np.testing.assert_array_equal(late, [[1.0], [1.0]])


def test_the_timings_read_are_the_training_trials_own_spread_over_their_durations(rng):
    def timings(n):
        return np.concatenate([np.zeros((n, 1)), np.cumsum(rng.uniform(0.1, 1, (n, 4)), 1)], 1)

    few = timings(5)
    np.testing.assert_array_equal(warp_rows(few, n=8), few)
    many = timings(40)
    kept = warp_rows(many, n=8)
    assert kept.shape == (8, 5)
    assert all(np.any(np.all(many == row, axis=1)) for row in kept)
    durations = np.sort(many[:, -1])  # one row from each eighth of the durations, in order
    for j, row in enumerate(kept):
        assert durations[5 * j] <= row[-1] <= durations[5 * j + 4]


@pytest.fixture(scope="module")
def registered():
    """Two tasks registered phase by phase, one of more trials than the timings read."""
    rng = np.random.default_rng(7)
    config = {**CONFIG, "align": {"reference": "phases"}}
    train = {"line": demonstrations("line", rng, 11), "arc": demonstrations("arc", rng, 5)}
    lib = MotionLibrary(config=config, model_config={"segments_per_phase": 2}, method="fast")
    lib.fit(train, random_seed=0)
    return lib, {k: demonstrations(k, rng, 1, start=20)[0] for k in train}


def test_a_trial_in_progress_under_tasks_registered_by_phase_is_read_at_their_trials_timings(
    registered, shapes_library, monkeypatch
):
    import importlib

    classify_mod = importlib.import_module("motionpatterns.recognize.classify")
    from motionpatterns.recognize.shape import N_TIME_SCALES, N_TIME_WARPS

    lib, test = registered
    assert set(lib.task_align_.values()) == {"phases"}
    elapsed = np.linspace(0.0, 2.0, 7)
    for task, n_train in (("line", 11), ("arc", 5)):
        timing = lib.task_timing_[task]
        stored = np.asarray(timing["phase_times"])
        assert stored.shape == (n_train, len(timing["bounds"]))
        np.testing.assert_allclose(stored[:, -1].mean(), timing["duration"], atol=1e-6)
        u = classify_mod.partial_times(lib, task, elapsed, np.asarray(timing["bounds"]))
        assert u.shape == (min(n_train, N_TIME_WARPS), elapsed.size)
    for task, trial in test.items():
        n = trial.sizes["time"]
        for share in (0.3, 0.6, 1.0):
            part = trial.isel(time=slice(0, int(share * n)))
            part = part.assign(position=2.0 * part["position"] - 15.0)
            stacked, single = stacked_and_task_by_task(
                monkeypatch, lib, part, likelihood="both", partial=True, max_draws=100
            )
            assert_same_evidence(stacked, single)
            if share >= 0.6:
                assert classify(lib, part, partial=True, max_draws=100).predicted == task
    in_time = shapes_library[0]  # aligned in time: read at its mean duration's speeds
    bounds = np.asarray(in_time.task_timing_["arc"]["bounds"])
    assert classify_mod.partial_times(in_time, "arc", elapsed, bounds).shape[0] == N_TIME_SCALES


def test_the_timings_of_a_file_are_checked(registered, tmp_path):
    import importlib

    from motionpatterns.errors import ModelFileError

    classify_mod = importlib.import_module("motionpatterns.recognize.classify")
    from motionpatterns.recognize.shape import N_TIME_SCALES

    lib, test = registered
    trial = test["arc"].isel(time=slice(0, 200))
    again = MotionLibrary.load(lib.save(tmp_path / "two.nc"))
    assert again.task_timing_["arc"]["phase_times"] == lib.task_timing_["arc"]["phase_times"]
    np.testing.assert_allclose(
        classify(again, trial, partial=True, max_draws=50).final.values,
        classify(lib, trial, partial=True, max_draws=50).final.values,
        rtol=1e-12,
    )
    again.task_timing_["arc"]["phase_times"][0][2] = -1.0
    bad = again.save(tmp_path / "bad.nc")
    with pytest.raises(ModelFileError, match="phase_times"):
        MotionLibrary.load(bad)
    # a file learned before the timings were kept reads at the mean duration's speeds
    del again.task_timing_["arc"]["phase_times"]
    older = MotionLibrary.load(again.save(tmp_path / "older.nc"))
    bounds = np.asarray(older.task_timing_["arc"]["bounds"])
    u = classify_mod.partial_times(older, "arc", np.linspace(0, 1, 5), bounds)
    assert u.shape[0] == N_TIME_SCALES
    assert classify(older, trial, partial=True, max_draws=50).final.notnull().all()
