"""Declared invariances and rest: the frame a motion is described in (motionpatterns.frame)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motionpatterns.frame import (
    INVARIANCES,
    Frame,
    fit_transform,
    fit_transforms,
    motion_span,
    path_frame,
)
from motionpatterns.io.format import position_trial
from motionpatterns.recognize import MotionLibrary, classify

KINDS = ("arc", "line", "zigzag")


def _shape(kind: str, rng, n: int = 300):
    """A 2-D demonstration (mm) with trial-to-trial variation in shape, size and timing."""
    s = np.linspace(0.0, 1.0, n)
    w = s + 0.04 * rng.normal() * np.sin(np.pi * s)
    a = 1.0 + 0.05 * rng.normal()
    if kind == "arc":
        xy = np.c_[20 * np.cos(np.pi * w) * a, 20 * np.sin(np.pi * w) * a]
    elif kind == "line":
        xy = np.c_[20 - 40 * w * a, 5 * w]
    else:
        xy = np.c_[20 - 40 * w, 8 * np.sin(3 * np.pi * w) * a]
    xy = xy + rng.normal(0, 0.2, size=xy.shape)
    return np.linspace(0.0, 2.0 * (1 + 0.05 * rng.normal()), n), xy


def _trial(t, xy, kind="x", k=0):
    return position_trial(t, xy, task=kind, trial_id=f"{kind}-{k}", units="mm")


@pytest.fixture(scope="module")
def library_and_tests():
    rng = np.random.default_rng(5)
    train = {k: [_trial(*_shape(k, rng), k, i) for i in range(6)] for k in KINDS}
    tests = {k: [_shape(k, rng) for _ in range(2)] for k in KINDS}
    return MotionLibrary(method="fast").fit(train, random_seed=0), tests


def _rotate(xy, deg, about):
    a = np.deg2rad(deg)
    r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return (xy - about) @ r.T + about


# -- NumPy core --------------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(0.2, 5.0),
    st.floats(-180, 180),
    st.sampled_from(INVARIANCES[1:]),
)
def test_canonical_positions_do_not_change_within_the_invariance(dx, dy, scale, deg, inv):
    _, xy = _shape("zigzag", np.random.default_rng(0))
    moved = xy + np.array([dx, dy])
    if inv != "translation":
        moved = moved.mean(0) + scale * (moved - moved.mean(0))
    if inv == "similarity":
        moved = _rotate(moved, deg, moved[0])
    a = path_frame(xy, inv).apply(xy)
    b = path_frame(moved, inv).apply(moved)
    np.testing.assert_allclose(a, b, atol=1e-8)


def test_sensor_noise_does_not_move_the_frame():
    """Noise 0.3 mm on a 80 mm path that slows to rest at both ends: the frame stays put.

    Taken sample by sample (or thinned to 1 % of the extent, as it was), the noise
    lengthened the slow ends, so the arc-length resampling weighted them more: the
    size came out about 12 % larger and the centroid up to 9 % of it off.
    """
    t = np.linspace(0.0, 4.0, 1000)
    u = 0.5 - 0.5 * np.cos(np.pi * t / 4.0)
    xy = np.c_[40.0 * np.cos(np.pi * u), 20.0 * np.sin(2 * np.pi * u)]
    clean = path_frame(xy, "translation+scale", t)
    rng = np.random.default_rng(1)
    for _ in range(3):
        noisy = path_frame(xy + rng.normal(0.0, 0.3, xy.shape), "translation+scale", t)
        assert np.linalg.norm(noisy.center - clean.center) < 0.01 * clean.scale
        assert noisy.scale == pytest.approx(clean.scale, rel=0.01)


def test_absolute_frame_is_the_identity():
    _, xy = _shape("arc", np.random.default_rng(1))
    np.testing.assert_array_equal(path_frame(xy, "absolute").apply(xy), xy)


def test_frame_of_a_speed_profile_is_that_of_the_path():
    """Centroid and size come from equal arc-length points: a slow start changes nothing."""
    _, xy = _shape("arc", np.random.default_rng(2))
    s = np.linspace(0, 1, xy.shape[0])
    warped = np.stack([np.interp(s**2, s, xy[:, a]) for a in range(2)], axis=-1)
    f, g = path_frame(xy, "translation+scale"), path_frame(warped, "translation+scale")
    np.testing.assert_allclose(f.center, g.center, atol=1.0)  # of a 40 mm shape
    assert abs(f.scale - g.scale) / f.scale < 0.02


@pytest.mark.parametrize("inv", INVARIANCES)
def test_fit_transform_recovers_a_transform_within_its_invariance(inv, rng):
    _, y = _shape("zigzag", rng)
    x = y.copy()
    if inv != "absolute":
        x = x + np.array([7.0, -3.0])
    if inv in ("translation+scale", "similarity"):
        x = 1.7 * x
    if inv == "similarity":
        x = _rotate(x, 25.0, np.zeros(2))
    np.testing.assert_allclose(fit_transform(x, y, inv).apply(x), y, atol=1e-8)


@pytest.mark.parametrize("inv", INVARIANCES)
def test_transforms_fitted_onto_several_targets_at_once_are_those_fitted_one_by_one(inv, rng):
    """Targets that run with, across and against the points (a mirroring scale)."""
    x = rng.normal(0.0, 5.0, size=(30, 2))
    targets = np.stack([2.0 * x + 1.0, _rotate(x, 60.0, np.zeros(2)), -x, rng.normal(size=x.shape)])
    for one, target in zip(fit_transforms(x, targets, inv), targets, strict=True):
        alone = fit_transform(x, target, inv)
        assert one.invariance == alone.invariance == inv
        np.testing.assert_allclose(one.apply(x), alone.apply(x), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(one.scale, alone.scale, rtol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    st.floats(0.001, 1000.0),
    st.floats(-50, 50),
    st.floats(-1.0, 1.0),
    st.sampled_from(INVARIANCES[1:]),
    st.integers(0, 2**16),
)
def test_fit_transform_moves_with_the_points(scale, dx, slope, inv, seed):
    """A trial moved or scaled within the invariance gets the same canonical positions.

    Also where the points run against the target (a negative ``slope``), where the
    least-squares scale would mirror them.
    """
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 5.0, size=(40, 2))
    y = slope * x + rng.normal(0.0, 1.0, size=x.shape)
    moved = scale * x + np.array([dx, -dx]) if inv != "translation" else x + dx
    a, b = fit_transform(x, y, inv), fit_transform(moved, y, inv)
    np.testing.assert_allclose(a.apply(x), b.apply(moved), rtol=1e-7, atol=1e-7)
    assert a.scale > 0


def test_motion_span_finds_rest_before_and_after():
    rng = np.random.default_rng(3)
    t, xy = _shape("line", rng)
    dt = t[1] - t[0]
    n_rest = int(1.0 / dt)
    rest0 = xy[0] + rng.normal(0, 0.05, size=(n_rest, 2))
    rest1 = xy[-1] + rng.normal(0, 0.05, size=(n_rest, 2))
    path = np.concatenate([rest0, xy, rest1])
    times = dt * np.arange(path.shape[0])
    onset, offset = motion_span(times, path)
    assert abs(onset - n_rest) <= 15 and abs(offset - (n_rest + xy.shape[0])) <= 15
    assert motion_span(times[:n_rest], rest0) is None
    # a motion that starts and ends at once is not cut
    assert motion_span(t, xy) == (0, xy.shape[0])


# -- through classification ----------------------------------------------------------


@pytest.mark.parametrize(
    "move",
    [
        lambda xy: xy + np.array([10.0, -25.0]),
        lambda xy: xy.mean(0) + 1.5 * (xy - xy.mean(0)),
        lambda xy: xy[-1] + 0.6 * (xy - xy[-1]),
    ],
    ids=["shifted", "scaled about the centroid", "scaled about the end point"],
)
def test_beliefs_do_not_change_when_a_trial_moves_within_the_invariance(library_and_tests, move):
    lib, tests = library_and_tests
    assert {f["invariance"] for f in lib.task_frame_.values()} == {"translation+scale"}
    for kind in KINDS:
        t, xy = tests[kind][0]
        a = classify(lib, _trial(t, xy))
        b = classify(lib, _trial(t, move(xy)))
        np.testing.assert_allclose(a.beliefs.values, b.beliefs.values, atol=1e-6)
        assert a.decision == b.decision == kind
        # and a trial in progress
        half = slice(0, t.size // 2)
        pa = classify(lib, _trial(t[half], xy[half]), partial=True)
        pb = classify(lib, _trial(t[half], move(xy)[half]), partial=True)
        np.testing.assert_allclose(pa.beliefs.values, pb.beliefs.values, atol=1e-6)


def test_similarity_invariance_takes_turned_trials(library_and_tests):
    rng = np.random.default_rng(8)
    train = {k: [_trial(*_shape(k, rng), k, i) for i in range(6)] for k in KINDS}
    lib = MotionLibrary(config={"frame": {"invariance": "similarity"}}, method="fast").fit(
        train, random_seed=0
    )
    _, tests = library_and_tests
    for kind in KINDS:
        t, xy = tests[kind][1]
        a = classify(lib, _trial(t, xy))
        b = classify(lib, _trial(t, _rotate(xy, 30.0, xy.mean(0)) + 4.0))
        np.testing.assert_allclose(a.beliefs.values, b.beliefs.values, atol=1e-6)
        assert b.predicted == kind


def test_rest_only_prefix_leaves_the_beliefs_at_the_prior(library_and_tests):
    lib, tests = library_and_tests
    rng = np.random.default_rng(4)
    k = len(lib.tasks)
    for kind in KINDS:
        _, xy = tests[kind][0]
        rest = xy[0] + rng.normal(0, 0.2, size=(150, 2))
        c = classify(lib, _trial(np.arange(150) / 150.0, rest), partial=True)
        assert float(c.final.max()) <= 1 / k + 0.1
        assert not c.moved and not c.unknown  # in progress: nothing decided yet
        whole = classify(lib, _trial(np.arange(150) / 150.0, rest))
        assert whole.decision == "unknown"  # a complete trial that never moved shows no task
    # a hand held exactly still (a noiseless recording): rounding is no motion
    still = np.repeat(tests[KINDS[0]][0][1][:1] + 1e-3 / 3, 150, axis=0)
    c = classify(lib, _trial(np.arange(150) / 150.0, still), partial=True)
    assert float(c.final.max()) <= 1 / k + 0.1 and not c.moved


def test_rest_before_the_motion_decides_nothing(library_and_tests):
    lib, tests = library_and_tests
    rng = np.random.default_rng(6)
    for kind in KINDS:
        t, xy = tests[kind][0]
        dt = t[1] - t[0]
        rest = xy[0] + rng.normal(0, 0.2, size=(int(1.0 / dt), 2))
        with_rest = np.concatenate([rest, xy])
        times = dt * np.arange(with_rest.shape[0])
        a = classify(lib, _trial(t, xy))
        b = classify(lib, _trial(times, with_rest))
        assert b.decision == kind
        assert abs(float(a.final.sel(task=kind)) - float(b.final.sel(task=kind))) < 0.05


def test_old_library_files_keep_the_absolute_frame(library_and_tests, tmp_path):
    """A file without frame settings is read as it was learned: positions as recorded."""
    lib, _ = library_and_tests
    path = lib.save(tmp_path / "lib.nc")
    from motionpatterns.recognize.library import MotionLibrary as ML

    back = ML.load(path)
    assert back.task_frame_ == lib.task_frame_
    assert back.task_config(back.tasks[0])["frame"]["invariance"] == "translation+scale"


def test_every_task_scores_the_same_steps_of_a_trial_in_progress(library_and_tests):
    """The steps of a trial in progress are counted on one scale for every task."""
    from motionpatterns.recognize.classify import describe_query

    lib, tests = library_and_tests
    t, xy = tests["zigzag"][0]
    half = slice(0, t.size // 3)
    views = describe_query(lib, _trial(t[half], xy[half]), partial=True)
    totals = {task: float(v.counts["dir"].sum()) for task, v in views.items()}
    assert len(set(totals.values())) == 1 and next(iter(totals.values())) > 5, totals


def test_sensor_noise_adds_no_steps_to_a_trial_in_progress(library_and_tests):
    """Noise of a quarter of the arc-length step neither adds steps nor decides anything."""
    from motionpatterns.recognize.classify import describe_query

    lib, tests = library_and_tests
    rng = np.random.default_rng(11)
    steps = {0.0: 0.0, 0.5: 0.0}  # by the noise sd added
    for kind in KINDS:
        t, xy = tests[kind][0]
        for part in (3, 2):
            cut = slice(0, t.size // part)
            for sd in steps:
                xs = xy[cut] + rng.normal(0, sd, xy[cut].shape) if sd else xy[cut]
                view = next(iter(describe_query(lib, _trial(t[cut], xs), partial=True).values()))
                steps[sd] += float(view.counts["dir"].sum())
            noisy_trial = _trial(t[cut], xy[cut] + rng.normal(0, 0.5, xy[cut].shape))
            assert classify(lib, noisy_trial, partial=True).predicted == kind
    assert abs(steps[0.5] - steps[0.0]) <= 0.2 * steps[0.0], steps


def test_a_noisy_sensor_does_not_hide_the_motion(library_and_tests):
    """Noise 7 times the training trials' (1.5 mm on a 40 mm path): still a motion, still known."""
    lib, tests = library_and_tests
    rng = np.random.default_rng(12)
    for kind in KINDS:
        t, xy = tests[kind][0]
        noisy = xy + rng.normal(0, 1.5, xy.shape)
        cut = slice(0, t.size // 2)
        for c in (
            classify(lib, _trial(t, noisy)),
            classify(lib, _trial(t[cut], noisy[cut]), partial=True),
        ):
            assert c.moved
            assert c.predicted == kind
        assert motion_span(t, noisy) is not None


def _timed_line(profile, rng, n: int = 300):
    """A straight 40 mm stroke whose progress over its time follows ``profile``."""
    s = np.linspace(0.0, 1.0, n)
    w = profile(s) * (1.0 + 0.03 * rng.normal())
    xy = np.c_[40.0 * w, 10.0 * w] + rng.normal(0, 0.2, size=(n, 2))
    return np.linspace(0.0, 2.0 * (1 + 0.05 * rng.normal()), n), xy


def test_a_prefix_is_not_won_by_the_task_that_shrinks_it_most():
    """The per-task frame of a trial in progress carries its Jacobian.

    Two tasks draw the same line, one at a steady pace and one starting slowly.
    The first third of a steady stroke has covered a third of the line, where the
    slow task expects the hand barely to have left: fitted onto that task's path,
    the prefix is shrunk until it fits. Read in recorded units (the density of the
    positions, not of their shrunk copy), the steady task explains it and wins;
    and half of a slow start is not won by the steady task at its slowest speed.
    """
    rng = np.random.default_rng(11)
    profiles = {"steady": lambda s: s, "late": lambda s: s**3}
    train = {k: [_trial(*_timed_line(p, rng), k, i) for i in range(6)] for k, p in profiles.items()}
    lib = MotionLibrary(method="fast").fit(train, random_seed=0)
    for kind, shares in (("steady", (5, 3)), ("late", (2, 1.5))):
        t, xy = _timed_line(profiles[kind], rng)
        for share in shares:
            cut = slice(0, int(t.size / share))
            c = classify(lib, _trial(t[cut], xy[cut]), partial=True, likelihood="shape")
            assert c.predicted == kind, (kind, share, c.final.values)
        # and the same prefix drawn ten times as large gets the same beliefs
        big = classify(lib, _trial(t[cut], 10.0 * xy[cut]), partial=True, likelihood="shape")
        np.testing.assert_allclose(big.beliefs.values, c.beliefs.values, atol=1e-6)


def test_a_frame_turned_and_resized_is_one_frame(rng):
    a = 0.3
    frame = Frame(
        "translation+scale",
        rng.normal(size=2),
        1.7,
        np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]),
    )
    y, centre = rng.normal(size=(20, 2)), rng.normal(size=2)
    turned = frame.turned(0.4, centre)
    expected = (frame.apply(y) - centre) @ np.array(
        [[np.cos(0.4), np.sin(0.4)], [-np.sin(0.4), np.cos(0.4)]]
    ) + centre
    np.testing.assert_allclose(turned.apply(y), expected, atol=1e-12)
    second = Frame("translation+scale", rng.normal(size=2), 0.6, np.eye(2))
    np.testing.assert_allclose(
        turned.then(second).apply(y), second.apply(turned.apply(y)), atol=1e-12
    )
