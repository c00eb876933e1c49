"""Tests of the simulator of the reference experiment."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import FORMAT_VERSION, SENSORS, validate_trial
from motionpatterns.simulate import (
    NO_PHASE,
    PHASE_NAMES,
    TASKS,
    iter_sessions,
    simulate_dataset,
    simulate_session,
    simulate_trial,
    subject_style,
)

CLEAN = {"noise": False, "spikes": False, "dropouts": False, "nans": False, "jitter": False}
RATE = 240.0
CARRY = ("lift", "transport", "hold", "slide")


@pytest.fixture(scope="module")
def clean_trials() -> list[xr.Dataset]:
    """Noise-free trials of every task, three subjects, two trials each."""
    return simulate_dataset(subjects=3, trials=2, seed=11, rate_hz=RATE, noise=False)


@pytest.fixture(scope="module")
def sessions() -> list:
    """Default (defective) sessions of every task, three subjects, one trial each."""
    return list(iter_sessions(subjects=3, trials=1, seed=5))


def _bounds(ds: xr.Dataset) -> dict[str, tuple[float, float]]:
    return {
        str(p): (float(s), float(e))
        for p, s, e in zip(
            ds[dims.PHASE].values,
            ds.phase_start_true.values,
            ds.phase_end_true.values,
            strict=True,
        )
    }


def _carry(ds: xr.Dataset) -> tuple[float, float]:
    b = _bounds(ds)
    carry = [p for p in b if p in CARRY]
    return b[carry[0]][0], b[carry[-1]][1]


def _true_time(session, name: str) -> np.ndarray:
    return session.streams[name]["time"].to_numpy() - session.meta["clock_offsets_s"][name]


# -- tasks ------------------------------------------------------------------------------
def test_tasks_have_the_requested_phases():
    assert TASKS["pick_and_place"].phases == (
        "reach",
        "load",
        "lift",
        "transport",
        "release",
        "return",
    )
    assert TASKS["pick_and_lift"].phases == ("reach", "load", "lift", "hold", "release", "return")
    assert TASKS["push_and_slide"].phases == ("reach", "load", "slide", "release", "return")
    for spec in TASKS.values():
        assert all(p in PHASE_NAMES for p in spec.phases)


# -- determinism ---------------------------------------------------------------------------
def test_same_seed_gives_identical_sessions_and_other_seeds_differ():
    a = simulate_session("pick_and_place", 2, 3, seed=7)
    b = simulate_session("pick_and_place", 2, 3, seed=7)
    c = simulate_session("pick_and_place", 2, 3, seed=8)
    for name in SENSORS:
        pd.testing.assert_frame_equal(a.streams[name], b.streams[name])
        assert not a.streams[name].shape == c.streams[name].shape or not np.allclose(
            a.streams[name].to_numpy(), c.streams[name].to_numpy(), equal_nan=True
        )
    assert a.meta == b.meta
    assert a.meta["phases_true"] != c.meta["phases_true"]


def test_trial_does_not_depend_on_the_other_trials_generated():
    many = simulate_dataset(tasks=["push_and_slide", "pick_and_lift"], subjects=2, trials=3, seed=3)
    one = simulate_trial("pick_and_lift", 2, 3, seed=3)
    xr.testing.assert_identical(many[-1], one)
    assert [d.attrs["trial_id"] for d in many[:2]] == [
        "push_and_slide-s1-t01",
        "push_and_slide-s1-t02",
    ]


def test_switching_a_defect_off_leaves_the_rest_unchanged():
    with_spikes = simulate_session(
        "pick_and_lift", 1, 1, seed=2, dropouts=False, nans=False, spike_rate=4.0
    )
    without = simulate_session(
        "pick_and_lift", 1, 1, seed=2, dropouts=False, nans=False, spikes=False
    )
    for name in ("tactile", "glove"):
        pd.testing.assert_frame_equal(with_spikes.streams[name], without.streams[name])
    diff = with_spikes.streams["fingers"].to_numpy() - without.streams["fingers"].to_numpy()
    rows = np.flatnonzero(np.abs(diff).max(axis=1) > 0)
    assert 0 < rows.size <= 3 * 20
    # position offsets of a spike are between 0.5 and 2 inches
    pos = diff[rows][:, 1:].reshape(rows.size, 4, 6)[:, :, :3]
    size = np.linalg.norm(pos, axis=2).max(axis=1)
    assert np.all((size > 0.49) & (size < 2.01))


# -- layout and format ----------------------------------------------------------------------
def test_stream_columns_match_the_sensor_table(sessions):
    for s in sessions:
        assert set(s.streams) == set(SENSORS)
        for name, df in s.streams.items():
            assert list(df.columns) == ["time", *SENSORS[name].columns()]
        assert s.meta["subject"].startswith("s")
        assert s.meta["trial_id"] == f"{s.meta['task']}-{s.meta['subject']}-t01"
        assert set(s.meta["clock_offsets_s"]) == set(SENSORS)
        assert s.meta["grasp"] in ("top", "side")


def test_trial_follows_the_format(clean_trials):
    ds = clean_trials[0]
    validate_trial(ds)
    assert ds.attrs["format_version"] == FORMAT_VERSION
    assert ds.attrs["trial_id"] == "pick_and_place-s1-t01"
    assert ds.attrs["grasp"] == "top"
    assert ds[dims.TIME].attrs["units"] == "s"
    for sname, sensor in SENSORS.items():
        for v in sensor.variables:
            attrs = ds[v.name].attrs
            assert attrs["units"] == v.units
            assert attrs["sensor"] == sname
            assert attrs["native_rate_hz"] == sensor.default_rate_hz
            assert attrs["clock_offset_s"] == 0.0
    assert np.allclose(np.diff(ds[dims.TIME].values), 1 / RATE)


def test_phase_truth_is_consistent_with_the_phase_table(clean_trials):
    for ds in clean_trials:
        codes = ds.phase_true
        names = ds.phase_true.attrs["flag_meanings"].split()
        assert names == list(ds[dims.PHASE].values) == list(TASKS[ds.attrs["task"]].phases)
        values = list(ds.phase_true.attrs["flag_values"])
        assert values == list(range(len(names)))
        t = ds[dims.TIME].values
        for name, (start, end) in _bounds(ds).items():
            inside = (t >= start) & (t < end)
            assert np.all(codes.values[inside] == values[names.index(name)])
        assert np.all(codes.values != NO_PHASE)


# -- phases ---------------------------------------------------------------------------------
def test_phases_are_contiguous_and_cover_the_trial(sessions):
    for s in sessions:
        ph = s.meta["phases_true"]
        assert [p["name"] for p in ph] == list(TASKS[s.meta["task"]].phases)
        assert ph[0]["start"] == 0.0
        assert ph[-1]["end"] == pytest.approx(s.meta["duration_s"])
        for a, b in itertools.pairwise(ph):
            assert a["end"] == b["start"]
        assert all(p["end"] - p["start"] > 0.1 for p in ph)
        assert 3.0 < s.meta["duration_s"] < 8.0
        for name in SENSORS:  # every stream ends within a sample of the trial end
            t = _true_time(s, name)
            assert t[-1] <= ph[-1]["end"] + 0.002
            assert t[-1] > ph[-1]["end"] - 1.5 / SENSORS[name].default_rate_hz - 0.06


# -- clocks ----------------------------------------------------------------------------------
def test_native_rates_and_start_from_the_timestamps(sessions):
    for s in sessions:
        for name, sensor in SENSORS.items():
            t = s.streams[name]["time"].to_numpy()
            dt = np.diff(t)
            steps = np.round(dt / np.median(dt))
            rate = steps.sum() / (t[-1] - t[0])
            assert rate == pytest.approx(sensor.default_rate_hz, rel=0.01)
            first = _true_time(s, name)[0]
            assert -0.003 < first < 1.0 / sensor.default_rate_hz + 0.003
    offsets = sessions[0].meta["clock_offsets_s"]
    assert abs(offsets["fingers"] - offsets["object"]) < 0.005
    assert abs(offsets["tactile"] - offsets["glove"]) < 0.005


def test_dropouts_are_short_and_nan_cells_isolated(sessions):
    for s in sessions:
        for name, df in s.streams.items():
            rate = SENSORS[name].default_rate_hz
            dt = np.diff(df["time"].to_numpy())
            assert dt.max() < 0.06
            assert dt.min() > 0
            n_expected = int(s.meta["duration_s"] * rate)
            assert len(df) > 0.97 * n_expected
            nan_rows = np.flatnonzero(df.drop(columns="time").isna().any(axis=1).to_numpy())
            assert np.all(df.drop(columns="time").isna().sum(axis=1) <= 1)
            assert np.all(np.diff(nan_rows) > 1)
            assert not df["time"].isna().any()


# -- physics ---------------------------------------------------------------------------------
def test_force_only_between_load_start_and_release_end(sessions, clean_trials):
    for s in sessions:  # raw streams, noise on
        ph = {p["name"]: p for p in s.meta["phases_true"]}
        t = _true_time(s, "tactile")
        force = s.streams["tactile"].drop(columns="time").sum(axis=1, skipna=True).to_numpy()
        tol = 1.0 / SENSORS["tactile"].default_rate_hz + 0.002
        outside = (t < ph["load"]["start"] - tol) | (t > ph["release"]["end"] + tol)
        assert np.all(force[outside] <= 0.1)
        assert np.all(force[outside] == 0.0)
        held = (t > ph["load"]["end"]) & (t < ph["release"]["start"])
        assert np.all(force[held] > 2.0)
    for ds in clean_trials:
        b = _bounds(ds)
        t = ds[dims.TIME].values
        force = ds.tactile_force.sum(dims.REGION).values
        on = force > 0.1
        assert not on[(t < b["load"][0]) | (t > b["release"][1])].any()
        peak = force[(t > b["load"][1]) & (t < b["release"][0])].mean()
        assert 3.0 < peak < 10.0


def test_object_moves_only_while_grasped(clean_trials):
    for ds in clean_trials:
        t = ds[dims.TIME].values
        pos = ds.object_position.values
        disp = np.linalg.norm(pos - pos[0], axis=1)
        c0, c1 = _carry(ds)
        b = _bounds(ds)
        assert c0 == b["load"][1]
        before = t < c0
        assert np.all(disp[before] == 0.0)
        after = t > c1
        assert np.allclose(pos[after], pos[-1], atol=1e-9)
        assert disp.max() > 3.0
        # the object starts to move right after lift-off, not before
        assert np.all(disp[(t > c0 - 1e-9) & (t < c0 + 0.01)] < 0.1)


def test_lift_is_mostly_vertical(clean_trials):
    for ds in clean_trials:
        b = _bounds(ds)
        if "lift" not in b:
            continue
        t = ds[dims.TIME].values
        pos = ds.object_position.values
        i0, i1 = np.searchsorted(t, b["lift"][0]), np.searchsorted(t, b["lift"][1]) - 1
        d = pos[i1] - pos[i0]
        assert d[2] > 2.5
        assert np.linalg.norm(d[:2]) < 0.25 * d[2]
        lo, hi = TASKS[ds.attrs["task"]].lift_in
        assert lo - 0.3 < d[2] < hi + 0.3


def test_task_outcomes(clean_trials):
    for ds in clean_trials:
        pos = ds.object_position.values
        yaw = ds.object_orientation.sel(angle="azimuth").values
        task = ds.attrs["task"]
        moved = np.linalg.norm(pos[-1, :2] - pos[0, :2])
        turned = (yaw[-1] - yaw[0] + 180) % 360 - 180
        assert pos[-1, 2] == pytest.approx(pos[0, 2], abs=1e-9)
        if task == "pick_and_place":
            assert 7.0 < moved < 13.0
            assert -100 < turned < -80
        elif task == "pick_and_lift":
            assert moved < 0.6
            assert pos[:, 2].max() - pos[0, 2] > 5.5
        else:
            assert 4.5 < moved < 7.5
            assert np.ptp(pos[:, 2]) < 1e-9


def test_push_and_slide_keeps_the_object_on_the_table():
    s = simulate_session("push_and_slide", 2, 4, seed=1, **CLEAN)
    z = s.streams["object"]["z"].to_numpy()
    assert np.ptp(z) < 1e-9
    xy = s.streams["object"][["x", "y"]].to_numpy()
    assert np.linalg.norm(xy[-1] - xy[0]) > 4.0


def test_grasp_type_sets_the_fingertip_plane(clean_trials):
    seen = set()
    for ds in clean_trials:
        c0, c1 = _carry(ds)
        held = ds.sel(time=slice(c0, c1)).finger_position
        i, m, r = (held.sel(finger=f).values for f in ("index", "middle", "ring"))
        n = np.cross(m - i, r - i)
        nz = np.abs(n[:, 2]) / np.linalg.norm(n, axis=1)
        grasp = ds.attrs["grasp"]
        seen.add(grasp)
        if grasp == "top":
            assert np.all(nz > 0.8)
        else:
            assert np.all(nz < 0.4)
    assert seen == {"top", "side"}
    assert [subject_style(k).grasp for k in (1, 2, 3)] == ["top", "side", "top"]


def test_aperture_preshape_and_hold(clean_trials):
    for ds in clean_trials:
        b = _bounds(ds)
        fp = ds.finger_position
        ap = np.linalg.norm(fp.sel(finger="thumb") - fp.sel(finger="index"), axis=1)
        t = ds[dims.TIME].values
        reach = (t >= b["reach"][0]) & (t < b["reach"][1])
        assert 3.8 < ap[reach].max() < 5.3
        c0, c1 = _carry(ds)
        assert np.allclose(ap[(t > c0) & (t < c1)], 2.3, atol=0.05)
        assert ap[-1] > 2.5


def test_glove_is_stable_while_loading(clean_trials):
    for ds in clean_trials:
        b = _bounds(ds)
        g = ds.glove_flexure
        load = g.sel(time=slice(*b["load"])).std("time").mean().item()
        reach = g.sel(time=slice(*b["reach"])).std("time").mean().item()
        assert load < 1.5 < reach


def test_session_and_trial_share_the_motion():
    s = simulate_session("pick_and_place", 3, 2, seed=4, **CLEAN)
    ds = simulate_trial("pick_and_place", 3, 2, seed=4, rate_hz=RATE, noise=False)
    assert s.meta["phases_true"] == [
        {"name": str(p), "start": float(a), "end": float(e)}
        for p, a, e in zip(
            ds.phase.values, ds.phase_start_true.values, ds.phase_end_true.values, strict=True
        )
    ]
    obj = s.streams["object"]
    t = _true_time(s, "object")
    x_grid = np.interp(t, ds[dims.TIME].values, ds.object_position.sel(axis="x").values)
    assert np.abs(x_grid - obj["x"].to_numpy()).max() < 0.1


# -- errors ---------------------------------------------------------------------------------
def test_bad_arguments_raise_input_error():
    with pytest.raises(InputError, match="unknown task"):
        simulate_session("juggle", 1, 1, seed=0)
    with pytest.raises(InputError, match="unknown simulation option"):
        simulate_trial("pick_and_place", 1, 1, seed=0, nosie=False)
    with pytest.raises(InputError):
        simulate_trial("pick_and_place", 0, 1, seed=0)


@pytest.mark.parametrize("subjects", [True, 2.5, "3", [1, "a"], None])
def test_subjects_that_are_not_a_count_or_numbers_are_refused(subjects) -> None:
    from motionpatterns.errors import InputError
    from motionpatterns.simulate import iter_sessions

    with pytest.raises(InputError, match="subjects"):
        list(iter_sessions(tasks=["pick_and_lift"], subjects=subjects, trials=1, seed=0))
