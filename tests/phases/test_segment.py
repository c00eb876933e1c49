"""Rule-based segmentation, constrained fit and kinematic fallback."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import position_trial
from motionpatterns.phases import GRAMMARS, segment, segment_kinematic
from motionpatterns.phases.rules import arclength_cuts, fit_boundaries, speed_minima_cuts
from motionpatterns.phases.segment import PHASE_CODE

TASKS = ("pick_and_place", "pick_and_lift", "push_and_slide")


def _score(ds: xr.Dataset, out: xr.Dataset) -> tuple[float, float]:
    """(fraction of samples correct, median |boundary error| in ms)."""
    tv = ds[dims.PHASE_TRUE]
    tmap = dict(
        zip(
            np.atleast_1d(tv.attrs["flag_values"]).tolist(),
            tv.attrs["flag_meanings"].split(),
            strict=False,
        )
    )
    true = np.array([tmap.get(int(c), "") for c in tv.values])
    names = out[PHASE_CODE].attrs["flag_meanings"].split()
    pred = np.array(names)[out[PHASE_CODE].values]
    acc = float((true == pred)[tv.values >= 0].mean())
    tn = [str(x) for x in ds[dims.PHASE].values][:-1]
    err = [
        float(out.phase_end.sel(phase=n)) - float(ds[dims.PHASE_END_TRUE].sel(phase=n)) for n in tn
    ]
    return acc, 1000 * float(np.median(np.abs(err)))


def _check_output(out: xr.Dataset, grammar_names: tuple[str, ...], n: int) -> None:
    code = out[PHASE_CODE]
    assert code.dims == (dims.TIME,) and code.size == n
    assert out[dims.PHASE].values.tolist() == list(grammar_names)
    assert code.attrs["flag_meanings"].split() == list(grammar_names)
    assert list(code.attrs["flag_values"]) == list(range(len(grammar_names)))
    s, e = out.phase_start.values, out.phase_end.values
    assert np.all(s <= e) and np.all(np.diff(s) >= 0)
    np.testing.assert_array_equal(e[:-1], s[1:])


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("seed", [0, 1])
def test_synthetic_trials_agree_with_truth(make_trial, task, seed):
    ds = make_trial(task, seed)
    out = segment(ds)
    _check_output(out, GRAMMARS[task].phase_names, ds.sizes[dims.TIME])
    assert GRAMMARS[task].allowed(out[PHASE_CODE].values)
    acc, med = _score(ds, out)
    assert acc >= 0.95
    assert med <= 50.0
    assert out.attrs["segmentation"] == "rules"
    assert out.attrs["rule_agreement"] > 0.8


@pytest.mark.parametrize(
    ("task", "subject", "trial"), [(t, s, s + 1) for t in TASKS for s in (1, 3)]
)
def test_simulated_trials_agree_with_truth(task, subject, trial):
    sim = pytest.importorskip("motionpatterns.simulate")
    ds = sim.simulate_trial(task, subject, trial, seed=0)
    out = segment(ds)
    assert out.attrs["grammar"] == task
    assert GRAMMARS[task].allowed(out[PHASE_CODE].values)
    acc, med = _score(ds, out)
    assert acc >= 0.95
    assert med <= 50.0


def test_grammar_given_by_name_dict_or_default(make_trial):
    ds = make_trial("pick_and_place", 3)
    a = segment(ds)
    b = segment(ds, "pick_and_place")
    c = segment(ds, GRAMMARS["pick_and_place"].to_dict())
    xr.testing.assert_identical(a[PHASE_CODE], b[PHASE_CODE])
    xr.testing.assert_identical(a[PHASE_CODE], c[PHASE_CODE])
    ds.attrs["task"] = "something_else"
    assert segment(ds).attrs["grammar"] == "default"


def test_bad_config_is_rejected(make_trial):
    ds = make_trial("pick_and_place", 0)
    with pytest.raises(InputError) as e:
        segment(ds, config={"force_on_n": 0.3})
    assert e.value.field == "force_on_n"
    with pytest.raises(InputError):
        segment(ds, config={"force_on_N": -1})


def test_nan_samples_are_tolerated(make_trial):
    ds = make_trial("pick_and_lift", 2)
    ds[dims.TACTILE_FORCE][50:53, 0] = np.nan
    ds[dims.OBJECT_POSITION][200, :] = np.nan
    acc, _ = _score(ds, segment(ds))
    assert acc >= 0.95


# -- the output order is always allowed ------------------------------------------------------
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    task=st.sampled_from(TASKS),
    n=st.integers(min_value=6, max_value=400),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
    kind=st.sampled_from(["noise", "steps", "zeros", "huge", "reversed"]),
)
def test_garbage_signals_give_an_allowed_order(task, n, seed, kind):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.001, 0.05, n))
    if kind == "noise":
        f = np.abs(rng.normal(0, 2, (n, 6)))
        o = rng.normal(0, 3, (n, 3))
    elif kind == "steps":
        f = np.repeat(rng.uniform(0, 5, (4, 6)), -(-n // 4), axis=0)[:n]
        o = np.repeat(rng.uniform(-5, 5, (5, 3)), -(-n // 5), axis=0)[:n]
    elif kind == "zeros":
        f = np.zeros((n, 6))
        o = np.zeros((n, 3))
    elif kind == "huge":
        f = rng.uniform(0, 1e6, (n, 6))
        o = rng.uniform(-1e6, 1e6, (n, 3))
    else:  # a plausible trial played backwards
        u = np.linspace(0, 1, n)
        f = np.outer(np.exp(-(((u - 0.5) / 0.2) ** 2)) * 4, np.ones(6))
        o = np.outer(np.clip((0.7 - u) * 10, 0, 4), [0, 0, 1])
    ds = xr.Dataset(
        {
            dims.TACTILE_FORCE: ((dims.TIME, dims.REGION), f),
            dims.OBJECT_POSITION: ((dims.TIME, dims.AXIS), o),
            dims.FINGER_POSITION: ((dims.TIME, dims.FINGER, dims.AXIS), rng.normal(size=(n, 4, 3))),
        },
        coords={
            dims.TIME: t,
            dims.REGION: list(dims.REGIONS),
            dims.AXIS: list(dims.AXES_3D),
            dims.FINGER: list(dims.FINGERS),
        },
        attrs={"task": task},
    )
    out = segment(ds)
    g = GRAMMARS[task]
    codes = out[PHASE_CODE].values
    assert codes.size == n
    assert g.allowed(codes)
    # every required phase holds at least one sample
    present = set(codes.tolist())
    assert all(p.optional or i in present for i, p in enumerate(g.phases))


@given(
    cands=st.lists(
        st.one_of(st.none(), st.floats(min_value=-50, max_value=500, allow_nan=False)),
        min_size=5,
        max_size=5,
    ),
    n=st.integers(min_value=5, max_value=300),
    min_len=st.integers(min_value=1, max_value=40),
)
def test_fit_boundaries_obeys_the_constraints(cands, n, min_len):
    optional = (False,) * 5 + (True,)
    b = fit_boundaries(cands, n, optional, min_len)
    assert b[0] == 0 and b[-1] == n and b.size == 7
    d = np.diff(b)
    assert np.all(d[:-1] >= 1) and d[-1] >= 0


def test_fit_boundaries_keeps_good_detections():
    b = fit_boundaries([10, 20, 30, 40, 50], 100, (False,) * 5 + (True,))
    np.testing.assert_array_equal(b, [0, 10, 20, 30, 40, 50, 100])
    # a missing let-go leaves the optional return empty
    b = fit_boundaries([10, 20, 30, 40, None], 100, (False,) * 5 + (True,))
    assert b[-2] == 100


def test_too_short_trial_raises():
    with pytest.raises(InputError):
        fit_boundaries([None] * 5, 3, (False,) * 5 + (True,))


# -- kinematic fallback --------------------------------------------------------------------
def _strokes(stops: list[float], rate: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """A path of minimum-jerk strokes between corners, stopping at times ``stops``."""
    edges = [0.0, *stops]
    corners = np.array([[0, 0], [4, 1], [5, 5], [1, 6], [-2, 3], [0, 0], [3, -2]], dtype=float)
    t = np.arange(0, edges[-1] + 1e-9, 1 / rate)
    pos = np.zeros((t.size, 2))
    for k in range(len(edges) - 1):
        sel = (t >= edges[k]) & (t <= edges[k + 1])
        u = (t[sel] - edges[k]) / (edges[k + 1] - edges[k])
        m = 10 * u**3 - 15 * u**4 + 6 * u**5
        pos[sel] = corners[k] + (corners[k + 1] - corners[k]) * m[:, None]
    return t, pos


def test_speed_minima_found():
    stops = [0.8, 1.7, 2.3, 3.4, 4.2]
    t, pos = _strokes(stops)
    pos = pos + np.random.default_rng(0).normal(0, 0.002, pos.shape)
    b = speed_minima_cuts(t, pos, n_phases=5)
    np.testing.assert_allclose(t[b[1:-1]], stops[:-1], atol=0.03)


def test_segment_position_only_trial():
    stops = [0.8, 1.7, 2.3, 3.4, 4.2]
    t, pos = _strokes(stops)
    ds = position_trial(t, pos, task="drawing")
    out = segment(ds)
    assert out.attrs["segmentation"] == "kinematic:speed_minima"
    assert out[dims.PHASE].values.tolist() == [f"phase_{i}" for i in range(1, 6)]
    np.testing.assert_allclose(out.phase_end.values[:-1], stops[:-1], atol=0.03)
    names = ["a", "b", "c"]
    out = segment(ds, names=names)
    assert out[dims.PHASE].values.tolist() == names
    assert out[PHASE_CODE].attrs["flag_meanings"] == "a b c"
    out = segment(ds, n_phases=3)
    assert out.sizes[dims.PHASE] == 3
    assert GRAMMARS["default"].allowed(list(range(6)))
    out = segment(ds, "pick_and_place")
    assert out[dims.PHASE].values.tolist() == list(GRAMMARS["pick_and_place"].phase_names)
    with pytest.raises(InputError):
        segment(ds, fallback=False)
    with pytest.raises(InputError):
        segment(ds, n_phases=2, names=["a", "b", "c"])


@pytest.mark.parametrize("n_phases", [1, 2, 5, 9])
def test_equal_arclength_segments(n_phases):
    t, pos = _strokes([0.8, 1.7, 2.3, 3.4, 4.2], rate=400.0)
    ds = position_trial(t, pos)
    out = segment_kinematic(ds, n_phases=n_phases, method="arclength")
    b = arclength_cuts(pos, n_phases, t)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    lengths = [step[b[k] : b[k + 1]].sum() for k in range(n_phases)]
    total = step.sum()
    np.testing.assert_allclose(lengths, total / n_phases, atol=2 * step.max())
    assert np.array_equal(out[PHASE_CODE].values, np.repeat(np.arange(n_phases), np.diff(b)))


def test_sensor_noise_does_not_move_the_arclength_cuts():
    """Noise adds length where the hand is slow and densely sampled, unless it is measured away.

    Strokes that stop at their corners, sampled at 400 Hz, with noise 1 % of a
    stroke: the cuts stay within 2 % of the duration of the clean path's, where the
    plain sum of sample-to-sample distances puts them over 5 % off.
    """
    t, pos = _strokes([0.8, 1.7, 2.3, 3.4, 4.2], rate=400.0)
    noisy = pos + np.random.default_rng(5).normal(0, 0.04, pos.shape)
    clean = arclength_cuts(pos, 5, t)
    off = np.abs(t[arclength_cuts(noisy, 5, t)[1:-1]] - t[clean[1:-1]]).max() / t[-1]
    assert off < 0.02
    raw = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(noisy, axis=0), axis=1))])
    plain = np.searchsorted(raw, raw[-1] * np.arange(1, 5) / 5)
    assert np.abs(t[plain] - t[clean[1:-1]]).max() / t[-1] > 0.05


def test_kinematic_is_used_when_a_sensor_is_missing(make_trial):
    ds = make_trial("pick_and_place", 0).drop_vars(dims.TACTILE_FORCE)
    out = segment(ds)
    assert out.attrs["segmentation"].startswith("kinematic")
    assert out[dims.PHASE].values.tolist() == list(GRAMMARS["pick_and_place"].phase_names)
    with pytest.raises(InputError) as e:
        segment(ds, fallback=False)
    assert e.value.field == dims.TACTILE_FORCE
    out = segment(ds, n_phases=4, method="arclength")
    assert out.sizes[dims.PHASE] == 4


def test_unknown_kinematic_method():
    t, pos = _strokes([1.0, 2.0])
    with pytest.raises(InputError, match="method"):
        segment_kinematic(position_trial(t, pos), method="wavelets")
