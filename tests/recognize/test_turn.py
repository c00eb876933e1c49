"""A turn of a trial that its task does not decide, integrated out of the shape evidence."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import t as student_t
from shapes_synthetic import demonstrations

from motionpatterns.errors import InputError
from motionpatterns.frame import DEFAULT_TURN_SD, resolve_turn_sd
from motionpatterns.pipeline import merge_config
from motionpatterns.recognize import MotionLibrary, classify
from motionpatterns.recognize.shape import (
    TURN_PRIOR_DF,
    TURN_PRIOR_SDS,
    turn_laplace,
    turn_points,
)

CONFIG = {"segment": {"method": "arclength", "n_phases": 4}, "align": {"reference": "time"}}
TASKS = ("arc", "line", "zigzag")


def _surrogate(x, mu, var, w, theta):
    """The tempered Gaussian log-likelihood of ``x`` turned by each of ``theta``, directly."""
    out = []
    for a in np.atleast_1d(theta):
        r = turn_points(x, np.full(x.shape[0], a)) - mu
        out.append(-0.5 * np.sum(w[:, None] * r * r / var))
    return np.array(out)


@pytest.mark.parametrize("n_axis", [2, 3])
def test_turn_laplace_is_the_integral_of_the_surrogate_over_the_prior(rng, n_axis):
    sizes, sds, turns = [40, 60], np.radians([10.0, 20.0]), np.radians([12.0, -25.0])
    xs, mus, vars_, ws = [], [], [], []
    for n, turn in zip(sizes, turns, strict=True):
        s = np.linspace(0, 1, n)
        mu = np.column_stack([np.cos(3 * s), np.sin(2 * s), s][:n_axis]) - 0.3
        var = rng.uniform(0.5, 2.0, size=(n, n_axis)) * 1e-4
        x = turn_points(mu, np.full(n, -turn)) + rng.normal(0, 1e-3, size=mu.shape)
        xs.append(x)
        mus.append(mu)
        vars_.append(var)
        ws.append(np.full(n, 1 / 16))
    x, mu, var, w = (np.concatenate(a) for a in (xs, mus, vars_, ws))
    start = np.array([0, sizes[0], sum(sizes)])
    theta, added = turn_laplace(x, mu, var, w, start, sds)
    for c in range(2):
        part = slice(start[c], start[c + 1])
        reach = min(TURN_PRIOR_SDS * sds[c], np.pi)
        grid = np.linspace(-reach, reach, 80001)
        ll = _surrogate(x[part], mu[part], var[part], w[part], grid)
        log_prior = student_t.logpdf(grid, TURN_PRIOR_DF, scale=sds[c])
        best = grid[np.argmax(ll + log_prior)]
        assert theta[c] == pytest.approx(best, abs=2e-4)
        assert abs(best - turns[c]) < sds[c]  # the points' own turn, shrunk by the prior
        # the log of the integral of the likelihood relative to its value at the turn found
        at_hat = _surrogate(x[part], mu[part], var[part], w[part], theta[c])[0]
        exact = logsumexp(ll - at_hat + log_prior) + np.log(grid[1] - grid[0])
        assert added[c] == pytest.approx(exact, abs=0.02)


def test_no_turn_prior_adds_nothing(rng):
    x = rng.normal(size=(10, 2))
    theta, added = turn_laplace(x, x + 0.1, np.ones((10, 2)), np.ones(10), [0, 4, 10], [0.0, 0.0])
    assert np.all(theta == 0) and np.all(added == 0)


def test_the_turn_sd_is_a_checked_setting_used_only_by_centred_frames():
    assert merge_config({"frame": {"turn_sd": 15}})["frame"]["turn_sd"] == 15
    assert merge_config({"frame": {"turn_sd": {"arc": 5}}})["frame"]["turn_sd"] == {"arc": 5}
    for bad in (-1, 91, "10", {"arc": -2}):
        with pytest.raises(InputError, match=r"frame\.turn_sd"):
            merge_config({"frame": {"turn_sd": bad}})
    assert resolve_turn_sd(12, "arc", "translation+scale") == 12.0
    assert resolve_turn_sd({"arc": 7}, "arc", "translation") == 7.0
    assert resolve_turn_sd({"arc": 7}, "line", "translation") == DEFAULT_TURN_SD
    assert resolve_turn_sd(None, "line", "translation+scale") == DEFAULT_TURN_SD > 0
    assert resolve_turn_sd(12, "arc", "absolute") == 0.0  # a turn needs a centre
    assert resolve_turn_sd(12, "arc", "similarity") == 0.0  # every turn is already ignored


def _turned(trial, degrees):
    a = np.radians(degrees)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    pos = trial["position"].transpose("time", "axis")
    return trial.assign(position=pos.copy(data=pos.values @ rot.T))


@pytest.fixture(scope="module")
def libraries():
    """The same trials learned without a turn prior and with one of 15 degrees."""
    rng = np.random.default_rng(5)
    train = {k: demonstrations(k, rng, 6) for k in TASKS}
    test = {k: demonstrations(k, rng, 1, start=6)[0] for k in TASKS}
    fit = {"model_config": {"segments_per_phase": 2}, "method": "fast"}
    plain = MotionLibrary(config={**CONFIG, "frame": {"turn_sd": 0.0}}, **fit).fit(
        train, random_seed=0
    )
    turned = MotionLibrary(config={**CONFIG, "frame": {"turn_sd": 15.0}}, **fit).fit(
        train, random_seed=0
    )
    return plain, turned, test


def test_a_turn_within_the_prior_costs_what_the_prior_says(libraries):
    plain, turned, test = libraries
    assert turned.task_frame_["arc"]["turn_sd"] == 15.0
    for task, trial in test.items():
        g = list(plain.tasks).index(task)
        ev = {
            name: (
                float(classify(lib, trial).log_evidence[g]),
                float(classify(lib, _turned(trial, 30.0)).log_evidence[g]),
            )
            for name, lib in (("plain", plain), ("turned", turned))
        }
        # 30 degrees is 2 prior sds: about 2 nats less than the trial as drawn
        assert -4.0 < ev["turned"][1] - ev["turned"][0] < -0.5
        # without the prior the turned trial is far less likely under its own task
        assert ev["plain"][1] - ev["plain"][0] < ev["turned"][1] - ev["turned"][0] - 5.0


def test_the_laplace_integral_agrees_with_a_quadrature_over_turned_trials(libraries):
    plain, turned, test = libraries
    sd = 15.0
    grid = np.arange(-60.0, 60.01, 1.0)
    # the prior's mass in each 1-degree cell (beyond 60 degrees the turned trial fits no task)
    log_prior = student_t.logpdf(grid, TURN_PRIOR_DF, scale=sd)
    for task, trial in test.items():
        query = _turned(trial, 20.0)
        e = np.array([classify(plain, _turned(query, a)).log_evidence.values for a in grid])
        quadrature = logsumexp(e + log_prior[:, None], axis=0)
        laplace = classify(turned, query).log_evidence.values
        g = list(plain.tasks).index(task)
        assert laplace[g] == pytest.approx(quadrature[g], abs=1.0)
        beliefs = np.exp(laplace - logsumexp(laplace))
        exact = np.exp(quadrature - logsumexp(quadrature))
        np.testing.assert_allclose(beliefs, exact, atol=0.05)


def test_a_turn_prior_survives_the_model_file(libraries, tmp_path):
    _, turned, test = libraries
    path = turned.save(tmp_path / "turned.nc")
    back = MotionLibrary.load(path)
    assert back.task_frame_["line"]["turn_sd"] == 15.0
    trial = _turned(test["line"], 25.0)
    np.testing.assert_allclose(
        classify(back, trial).final.values, classify(turned, trial).final.values, atol=1e-12
    )


def test_a_turned_trial_in_progress_costs_what_the_prior_says(libraries, monkeypatch):
    plain, turned, test = libraries
    for lib in (plain, turned):  # the turn's cost, in units of the untempered shape
        monkeypatch.setattr(lib, "partial_temper_", 1.0)
    for task, trial in test.items():
        half = trial.isel(time=slice(0, trial.sizes["time"] // 2))
        g = list(plain.tasks).index(task)
        ev = {
            name: [
                float(classify(lib, q, partial=True).log_evidence[g])
                for q in (half, _turned(half, 30.0))
            ]
            for name, lib in (("plain", plain), ("turned", turned))
        }
        # about the prior's 2 nats (and a change of the Occam factor) below the half as drawn
        assert ev["turned"][1] - ev["turned"][0] > -5.0
        assert ev["plain"][1] - ev["plain"][0] < ev["turned"][1] - ev["turned"][0] - 5.0


def test_a_turn_far_beyond_the_priors_scale_is_still_found(libraries):
    # 70 degrees is 4.7 scales of the prior: past where a normal prior of that sd was cut
    # (4 sds); the Student-t's cost grows with the log of the angle
    _, turned, test = libraries
    for task, trial in test.items():
        g = list(turned.tasks).index(task)
        c, far = classify(turned, trial), classify(turned, _turned(trial, 70.0))
        assert far.predicted == task and not far.unknown
        cost = float(c.log_evidence[g] - far.log_evidence[g])
        prior = 1.5 * np.log1p((70.0 / 15.0) ** 2 / 2)  # the prior's log density falls 3.7
        assert prior - 2.0 < cost < prior + 3.0


def test_a_known_shape_turned_within_its_prior_is_known_and_a_new_one_unknown(libraries):
    from motionpatterns.io.format import position_trial

    plain, turned, test = libraries
    for trial in test.values():
        query = _turned(trial, 25.0)
        assert not classify(turned, query).unknown
        assert classify(plain, query).unknown  # without the prior it matches no task
    t = np.linspace(0.0, 2.0, 400)
    spiral = np.c_[t * 10 * np.cos(6 * t), t * 10 * np.sin(6 * t)][::-1]
    trial = position_trial(t, spiral - spiral[-1], task="spiral", trial_id="s", units="mm")
    c = classify(turned, trial)
    assert c.unknown and c.unknown_kind == "shape"


def test_held_out_trials_are_read_turned_as_new_trials_are(libraries):
    plain, turned, _ = libraries
    for task in TASKS:
        before = np.asarray(plain.calibration_[task]["shape"])
        after = np.asarray(turned.calibration_[task]["shape"])
        # each held-out trial fits its task at least as well once its best turn is taken
        assert np.all(after >= before - 0.05) and np.mean(after - before) > 0


def test_the_frames_say_what_turn_they_allow(libraries):
    plain, turned, _ = libraries
    assert plain.describe_frames() == "frame: translation+scale"
    assert turned.describe_frames() == (
        "frame: translation+scale, a turn integrated over a Student-t prior of scale 15 degrees"
    )


@pytest.mark.parametrize(("partial", "points"), [(False, False), (False, True), (True, False)])
def test_a_turned_trial_is_scored_at_once_as_task_by_task(libraries, monkeypatch, partial, points):
    from evidence_paths import assert_same_evidence, stacked_and_task_by_task

    _, turned, test = libraries
    trial = _turned(test["zigzag"], 12.0)
    if partial:
        trial = trial.isel(time=slice(0, trial.sizes["time"] // 2))
    kw = {"partial": partial, "shape_points": points}
    stacked, single = stacked_and_task_by_task(monkeypatch, turned, trial, **kw)
    assert_same_evidence(stacked, single)


def _reach_3d(kind: str, rng, n: int = 200):
    """A 3-D reach of one of two kinds: over an arch or along a dip."""
    from motionpatterns.io.format import position_trial

    s = np.linspace(0.0, 1.0, n)
    lift = (12 if kind == "arch" else -6) * np.sin(np.pi * s) * (1 + 0.05 * rng.normal())
    xyz = np.c_[30 * s, 8 * np.sin(2 * np.pi * s) * (kind == "arch"), lift]
    xyz = xyz + rng.normal(0, 0.1, size=xyz.shape)
    return position_trial(2 * s, xyz, task=kind, trial_id=str(rng.integers(1e9)), units="mm")


def test_a_3d_trial_is_turned_about_the_vertical(rng):
    train = {k: [_reach_3d(k, rng) for _ in range(5)] for k in ("arch", "dip")}
    fit = {"config": CONFIG, "model_config": {"segments_per_phase": 2}, "method": "fast"}
    lib = MotionLibrary(**fit).fit(train, random_seed=0)
    flat = MotionLibrary(**{**fit, "config": {**CONFIG, "frame": {"turn_sd": 0.0}}}).fit(
        train, random_seed=0
    )
    trial = _reach_3d("arch", rng)
    a = np.radians(12.0)
    about_z = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    pos = trial["position"].transpose("time", "axis")
    query = trial.assign(position=pos.copy(data=pos.values @ about_z.T))
    g = list(lib.tasks).index("arch")
    drop = {
        name: float(classify(m, trial).log_evidence[g] - classify(m, query).log_evidence[g])
        for name, m in (("turn", lib), ("none", flat))
    }
    # 12 degrees is 2.4 prior sds of the default: about 3 nats, far less than without a turn
    assert drop["turn"] < 6.0 and drop["none"] > drop["turn"] + 5.0
    assert classify(lib, query).predicted == "arch"
