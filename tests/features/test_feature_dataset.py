"""The xarray layer: feature Datasets of trials, counts and frequencies."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.features import core
from motionpatterns.features.dataset import (
    POINT_NTIME,
    POINT_POSITION,
    POINT_TIME,
    WHOLE_TRIAL_PHASE,
    decode,
    default_step,
    flag_meanings,
    frequencies,
    phase_counts,
    step_directions,
    trial_features,
    trials_phase_counts,
)
from motionpatterns.io.format import position_trial

PHASES = ("reach", "load", "lift", "transport", "release")


def lift_trial(make_trial: Callable[..., xr.Dataset], rate: float = 120.0, **kw) -> xr.Dataset:
    """Reach along +x (towards the tracker's far side), then lift, hand tilting to the side."""
    t = np.arange(0.0, 2.0 + 1e-9, 1.0 / rate)
    u = np.clip(t, 0, 1)
    w = np.clip(t - 1, 0, 1)
    centre = np.column_stack([10 + 5 * u, 0 * t, 2 + 3 * w])
    phase = np.where(t < 1.0 + 0.5 / rate, 0, 2)
    return make_trial(t, centre, tilt_deg=80 * w, phase=phase, **kw)


def test_trial_features_of_a_multi_sensor_trial(make_trial: Callable[..., xr.Dataset]) -> None:
    ds = lift_trial(make_trial)
    f = trial_features(ds, phase_labels=dims.PHASE_TRUE)
    assert set(f.data_vars) == {dims.DIRECTION, dims.ORIENTATION, dims.PHASE}
    n = f.sizes[dims.STEP]
    assert n == 32  # 5 in + 3 in at 0.25 in (the default for inches)
    for v in f.data_vars.values():
        assert v.dims == (dims.STEP,) and v.dtype == np.int8
        assert "flag_meanings" in v.attrs and "flag_values" in v.attrs
    assert flag_meanings(f[dims.DIRECTION]) == core.DIRECTIONS
    assert flag_meanings(f[dims.PHASE]) == PHASES
    assert f[POINT_POSITION].dims == (dims.STEP, dims.AXIS)
    assert list(f[dims.AXIS].values) == ["x", "y", "z"]
    nt = f[POINT_NTIME].values
    assert (np.diff(f[POINT_TIME].values) > 0).all() and 0 < nt[0] and nt[-1] <= 1
    assert f.attrs["trial_id"] == ds.attrs["trial_id"]
    assert f[dims.DIRECTION].attrs["origin_mode"] == "tracker"  # multi-sensor default
    directions = decode(f[dims.DIRECTION]).values
    phases = decode(f[dims.PHASE]).values
    assert set(directions[phases == "reach"]) == {"further"}
    assert set(directions[phases == "lift"]) == {"up"}
    orient = list(decode(f[dims.ORIENTATION]).values)
    assert orient[0] == "top" and orient[-1] == "side" and "intermediate" in orient


def test_feature_points_are_the_ends_of_the_steps(make_trial: Callable[..., xr.Dataset]) -> None:
    ds = lift_trial(make_trial)
    f = trial_features(ds)
    pos = f[POINT_POSITION].values
    np.testing.assert_allclose(pos[0], [10.25, 0, 2], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(np.diff(pos, axis=0), axis=1)[:10], 0.25)
    np.testing.assert_allclose(f[POINT_TIME].values[0], 0.05, atol=1e-9)


def test_position_only_trials_2d_and_3d() -> None:
    t = np.linspace(0.0, 1.0, 101)
    p2 = np.column_stack([10 - 8 * t, 3 - 2 * t])
    f = trial_features(position_trial(t, p2))
    assert dims.ORIENTATION not in f.data_vars
    assert f.sizes[dims.STEP] == 200 and f.sizes[dims.AXIS] == 2
    assert flag_meanings(f[dims.DIRECTION]) == core.DIRECTIONS_2D
    assert f[dims.DIRECTION].attrs["origin_mode"] == "end"
    assert set(decode(f[dims.DIRECTION]).values) == {"closer"}
    p3 = np.column_stack([p2, 5 * t])
    f3 = trial_features(position_trial(t, p3, units="cm"), system="spherical")
    assert f3[dims.DIRECTION].attrs["step"] == pytest.approx(0.635)
    assert set(decode(f3[dims.DIRECTION]).values) == {"closer"}


def test_default_step() -> None:
    assert default_step("in") == (0.25, None)
    assert default_step("mm") == (pytest.approx(6.35), None)
    assert default_step("") == (None, core.DEFAULT_STEP_FRACTION)
    assert default_step("furlong") == (None, core.DEFAULT_STEP_FRACTION)


def test_step_directions_needs_named_dims() -> None:
    da = xr.DataArray(np.zeros((3, 3)), dims=("t", "axis"))
    with pytest.raises(InputError):
        step_directions(da)


def test_netcdf_round_trip(make_trial: Callable[..., xr.Dataset], tmp_path: Path) -> None:
    f = trial_features(lift_trial(make_trial), phase_labels=dims.PHASE_TRUE)
    path = tmp_path / "features.nc"
    f.to_netcdf(path)
    with xr.open_dataset(path) as g:
        back = g.load()
    for v in f.data_vars:
        np.testing.assert_array_equal(back[v].values, f[v].values)
        assert flag_meanings(back[v]) == flag_meanings(f[v])
    np.testing.assert_allclose(back[POINT_POSITION].values, f[POINT_POSITION].values)


def test_phase_counts(make_trial: Callable[..., xr.Dataset]) -> None:
    ds = lift_trial(make_trial)
    f = trial_features(ds, phase_labels=dims.PHASE_TRUE)
    c = phase_counts(f)
    assert c.dims == (dims.PHASE, dims.DIRECTION)
    assert tuple(c[dims.PHASE].values) == PHASES
    assert tuple(c[dims.DIRECTION].values) == core.DIRECTIONS
    assert int(c.sum()) == f.sizes[dims.STEP]
    assert int(c.sel(phase="reach", direction="further")) == 20
    assert int(c.sel(phase="lift", direction="up")) == 12
    assert int(c.sel(phase="load").sum()) == 0
    # the same from per-sample labels given separately
    xr.testing.assert_equal(phase_counts(trial_features(ds), ds[dims.PHASE_TRUE]), c)
    co = phase_counts(f, kind="orientation")
    assert co.dims == (dims.PHASE, dims.ORIENTATION) and int(co.sum()) == f.sizes[dims.STEP]
    whole = phase_counts(trial_features(ds))
    assert tuple(whole[dims.PHASE].values) == (WHOLE_TRIAL_PHASE,)


def test_trials_counts_and_frequencies(make_trial: Callable[..., xr.Dataset]) -> None:
    feats = [
        trial_features(lift_trial(make_trial, rate=r, trial_id=str(i)), phase_labels="phase_true")
        for i, r in enumerate((100.0, 240.0, 90.0))
    ]
    c = trials_phase_counts(feats)
    assert c.dims == (dims.TRIAL, dims.PHASE, dims.DIRECTION)
    assert list(c[dims.TRIAL].values) == ["0", "1", "2"]
    # the rate does not change the counts
    assert (c.sel(trial="0") == c.sel(trial="1")).all()
    p = frequencies(c)
    np.testing.assert_allclose(p.sel(phase="reach").sum(dims.DIRECTION), 1.0)
    assert p.sel(phase="load").isnull().all()
    assert float(p.sel(trial="0", phase="lift", direction="up")) == 1.0
    by_key = trials_phase_counts({"a": feats[0], "b": feats[1]}, kind="orientation")
    assert list(by_key[dims.TRIAL].values) == ["a", "b"]
