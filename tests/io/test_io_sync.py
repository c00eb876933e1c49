"""Synchronisation of multi-sensor sessions: offsets, resampling, gaps, spikes, truth."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr
from io_synthetic import OFFSETS, PHASES, RATES, make_session, signal

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import SENSORS, validate_trial
from motionpatterns.io.session_io import read_session, write_session
from motionpatterns.io.sync import sync_session
from motionpatterns.io.truth import phase_truth_variables, phases_from_truth


def true_columns(ds: xr.Dataset, sensor: str, *, ramp: bool) -> np.ndarray:
    """The generator's values of a sensor's columns on the trial's timeline."""
    t = ds[dims.TIME].values
    cols = SENSORS[sensor].columns()
    return np.stack([signal(sensor, j, t, ramp) for j in range(len(cols))], axis=1)


def synced_columns(ds: xr.Dataset, sensor: str) -> np.ndarray:
    """A sensor's variables on the timeline as (time, columns) in CSV order."""
    s = SENSORS[sensor]
    by_col = {}
    for v in s.variables:
        arr = ds[v.name].values.reshape(ds.sizes[dims.TIME], -1)
        by_col.update(zip(v.columns(), arr.T, strict=True))
    return np.stack([by_col[c] for c in s.columns()], axis=1)


def test_meta_offsets_are_applied_exactly_and_ramp_is_exact() -> None:
    ds = sync_session(make_session(ramp=True), rate_hz=100.0)
    for name in SENSORS:
        for v in SENSORS[name].variables:
            assert ds[v.name].attrs["clock_offset_s"] == OFFSETS[name]
            assert ds[v.name].attrs["offset_method"] == "meta"
        np.testing.assert_allclose(
            synced_columns(ds, name), true_columns(ds, name, ramp=True), rtol=0, atol=1e-9
        )
    np.testing.assert_array_equal(ds[dims.TIME].values, np.arange(ds.sizes[dims.TIME]) / 100.0)
    assert ds.attrs["rate_hz"] == 100.0


def test_estimated_offsets_within_one_native_sample() -> None:
    s = make_session(meta_offsets=False, jitter=0.05, seed=3)
    ds = sync_session(s, clock_offsets="estimate")
    for name in SENSORS:
        v = SENSORS[name].variables[0].name
        err = ds[v].attrs["clock_offset_s"] - OFFSETS[name]
        assert 0 <= err + 0.05 / RATES[name] < 1.0 / RATES[name] * 1.1
        assert ds[v].attrs["offset_method"] == "estimate"
    # "meta" without meta offsets falls back to the estimate
    ds2 = sync_session(s)
    xr.testing.assert_identical(ds, ds2)


def test_explicit_offsets_and_native_rates() -> None:
    s = make_session(jitter=0.1, seed=5, meta_offsets=False)
    ds = sync_session(s, clock_offsets=OFFSETS)
    for name, rate in RATES.items():
        attrs = ds[SENSORS[name].variables[0].name].attrs
        assert attrs["offset_method"] == "given"
        assert attrs["native_rate_hz"] == pytest.approx(rate, rel=0.01)
        assert attrs["sensor"] == name
        assert attrs["units"] == SENSORS[name].variables[0].units
        np.testing.assert_allclose(
            synced_columns(ds, name), true_columns(ds, name, ramp=False), atol=2e-3
        )
    with pytest.raises(InputError, match="glove"):
        sync_session(s, clock_offsets={k: v for k, v in OFFSETS.items() if k != "glove"})


def test_timeline_is_the_intersection() -> None:
    s = make_session(duration=2.0)
    s.streams["glove"] = s.streams["glove"].iloc[:-30].reset_index(drop=True)
    ds = sync_session(s, rate_hz=120.0)
    glove_end = s.streams["glove"]["time"].iloc[-1] - OFFSETS["glove"]
    assert ds[dims.TIME].values[-1] <= glove_end + 1e-12
    assert ds[dims.TIME].values[-1] > glove_end - 1 / 120


def test_attrs_and_truth() -> None:
    ds = sync_session(make_session())
    validate_trial(ds)
    assert ds.attrs["task"] == "pour" and ds.attrs["subject"] == "s01"
    assert ds.attrs["trial_id"] == "t001" and ds.attrs["format_version"] == "1"
    assert json.loads(ds.attrs["grasp"]) == {"type": "power"}
    assert ds.attrs["repeat"] == 2
    assert json.loads(ds.attrs["gaps"]) == [] and json.loads(ds.attrs["spikes"]) == []
    assert ds[dims.PHASE_TRUE].dtype == np.int16
    assert list(ds[dims.PHASE].values) == ["reach", "load", "lift"]
    assert ds[dims.PHASE_TRUE].attrs["flag_meanings"] == "reach load lift"
    t = ds[dims.TIME].values
    code = ds[dims.PHASE_TRUE].values
    assert np.all(code[t < 0.6] == 0) and np.all(code[(t >= 0.6) & (t < 0.9)] == 1)
    assert np.all(code[t > 1.6] == -1)
    assert phases_from_truth(ds) == PHASES
    for name in ("finger_position", "object_position"):
        assert ds[name + dims.SPIKE_SUFFIX].dtype == bool
    for s in SENSORS.values():
        for v in s.variables:
            assert not ds[v.name + dims.FILLED_SUFFIX].values.any()


def test_phase_truth_helper_round_trip() -> None:
    t = np.arange(0, 2, 0.01)
    out = phase_truth_variables(t, PHASES)
    ds = xr.Dataset(out, coords={dims.TIME: t})
    assert phases_from_truth(ds) == PHASES
    assert ds[dims.PHASE_TRUE].values[-1] == -1
    with pytest.raises(InputError, match="phases_true"):
        phase_truth_variables(t, [{"name": "a b", "start": 0, "end": 1}])
    with pytest.raises(InputError, match="twice"):
        phase_truth_variables(t, [PHASES[0], PHASES[0]])


def test_short_gaps_filled_and_flagged() -> None:
    s = make_session(ramp=True)
    f = s.streams["fingers"]
    t_true = f["time"] - OFFSETS["fingers"]
    drop = (t_true > 0.5) & (t_true < 0.55)  # missing rows
    s.streams["fingers"] = f[~drop].reset_index(drop=True)
    g = s.streams["glove"]
    tg = g["time"] - OFFSETS["glove"]
    g.loc[(tg > 1.0) & (tg < 1.06), "index_mcp"] = np.nan  # NaN cells in one column
    ds = sync_session(s)
    t = ds[dims.TIME].values
    kept = t_true[~drop].to_numpy()
    before, after = kept[kept <= 0.5].max(), kept[kept >= 0.55].min()
    expected = (t > before) & (t < after)
    assert expected.any()
    np.testing.assert_array_equal(ds["finger_position_filled"].values, expected)
    np.testing.assert_array_equal(ds["finger_orientation_filled"].values, expected)
    assert ds["glove_flexure_filled"].values.any()
    assert not ds["tactile_force_filled"].values.any()
    # the ramp is interpolated exactly across the gaps
    for name in ("fingers", "glove"):
        np.testing.assert_allclose(
            synced_columns(ds, name), true_columns(ds, name, ramp=True), atol=1e-9
        )
    gaps = json.loads(ds.attrs["gaps"])
    assert {"sensor": "fingers", "column": "*", "start": before, "end": after} in gaps
    assert any(g["sensor"] == "glove" and g["column"] == "index_mcp" for g in gaps)


def test_long_gap_is_an_error_naming_file_column_and_time(tmp_path) -> None:
    s = make_session()
    f = s.streams["object"]
    t_true = f["time"] - OFFSETS["object"]
    rows = np.flatnonzero((t_true > 0.8) & (t_true < 1.0))
    f.loc[rows, "z"] = np.nan
    folder = write_session(s, tmp_path / "sess")
    with pytest.raises(InputError) as e:
        sync_session(read_session(folder))
    msg = str(e.value)
    assert str(folder / "object.csv") in msg
    assert f":{rows[0] + 2}:" in msg and "'z'" in msg and "max_gap_s" in msg
    assert f"t={f['time'][rows[0] - 1]:.6g}" in msg
    # a larger max_gap_s accepts it
    ds = sync_session(read_session(folder), max_gap_s=0.3)
    assert ds["object_position_filled"].values.any()


def test_missing_rows_longer_than_max_gap(tmp_path) -> None:
    s = make_session()
    f = s.streams["tactile"]
    t_true = f["time"] - OFFSETS["tactile"]
    s.streams["tactile"] = f[(t_true < 0.7) | (t_true > 0.9)].reset_index(drop=True)
    with pytest.raises(InputError, match=r"tactile\.csv:\d+: field 'thumb': missing samples"):
        sync_session(s)


def test_spikes_removed_and_flagged() -> None:
    rng = np.random.default_rng(1)
    s = make_session()
    f = s.streams["fingers"]
    cols = [c for c in f.columns if c.endswith(("_x", "_y", "_z"))]
    f[cols] += rng.normal(0, 0.003, (len(f), len(cols)))
    clean = sync_session(s)
    assert not clean["finger_position_spike"].values.any()
    assert not clean["object_position_spike"].values.any()
    f.loc[200:201, ["index_x", "index_y", "index_z"]] += [1.5, -0.8, 0.6]
    s.streams["object"].loc[100, "y"] += 0.9
    ds = sync_session(s)
    t_spike = f["time"][200] - OFFSETS["fingers"]
    flag = ds["finger_position_spike"].values
    t = ds[dims.TIME].values
    assert flag.any() and np.all(np.abs(t[flag] - t_spike) < 0.02)
    assert ds["object_position_spike"].values.sum() >= 1
    np.testing.assert_allclose(
        ds["finger_position"].values, clean["finger_position"].values, atol=0.02
    )
    np.testing.assert_allclose(
        ds["object_position"].values, clean["object_position"].values, atol=0.02
    )
    spikes = json.loads(ds.attrs["spikes"])
    assert {sp["column"] for sp in spikes} == {"index", "object"}
    raw = sync_session(s, despike=False)
    assert not raw["finger_position_spike"].values.any()
    assert np.abs(raw["finger_position"] - clean["finger_position"]).max() > 0.5


def test_missing_fingers_stream_and_unknown_sensor() -> None:
    s = make_session(sensors=("object", "glove"))
    with pytest.raises(InputError, match="fingers"):
        sync_session(s)
    s = make_session()
    s.streams["eye"] = s.streams["glove"]
    with pytest.raises(InputError, match="'eye'"):
        sync_session(s)


def test_a_wrong_measured_clock_offset_is_corrected_or_refused() -> None:
    """Every sensor starts and stops with the finger tracker: a stream shifted at both ends
    has a wrong measured offset, corrected up to 0.5 s and refused beyond, naming the sensor."""
    from motionpatterns.simulate.core import simulate_session

    right = sync_session(simulate_session("pick_and_lift", 1, 1, 5))
    session = simulate_session("pick_and_lift", 1, 1, 5)
    session.meta["clock_offsets_s"]["tactile"] -= 0.3  # the tactile clock read 0.3 s late
    fixed = sync_session(session)
    (corr,) = json.loads(fixed.attrs["clock_corrections"])
    assert corr["sensor"] == "tactile" and abs(corr["correction_s"] - 0.3) < 0.02
    assert fixed["tactile_force"].attrs["offset_method"] == "corrected"
    n = min(right.sizes["time"], fixed.sizes["time"])
    err = np.abs(fixed["tactile_force"].values[:n] - right["tactile_force"].values[:n])
    assert np.nanmax(err) < 0.25 * np.nanmax(right["tactile_force"].values)
    assert "clock_corrections" not in right.attrs
    session.meta["clock_offsets_s"]["tactile"] -= 0.5  # now 0.8 s
    with pytest.raises(InputError, match="sensor 'tactile' runs") as e:
        sync_session(session)
    assert e.value.field == "clock_offsets_s.tactile"
