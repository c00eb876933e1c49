"""xarray layer of the DTW alignment: align_trials on trial Datasets."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from motionpatterns import dims
from motionpatterns.align import (
    PATH_PAIR,
    PATH_STEP,
    align_trials,
    core,
    to_ntime,
    to_trial_time,
    trial_path,
)
from motionpatterns.errors import InputError
from motionpatterns.io.format import hand_position, position_trial

FILLED = dims.FINGER_POSITION + dims.FILLED_SUFFIX


def test_structure_multisensor(make_multisensor):
    trials = make_multisensor(4, lengths=[100, 120, 90, 140])
    out = align_trials(trials)
    m = out.sizes[dims.NTIME]
    assert out.sizes[dims.TRIAL] == 4
    assert list(out[dims.TRIAL].values) == ["t0", "t1", "t2", "t3"]
    assert list(out["subject"].values) == ["s0", "s1", "s0", "s1"]
    assert set(out["task"].values) == {"pick_place"}
    ref = out.attrs["reference"]
    assert ref in out[dims.TRIAL].values
    assert m == trials[out.attrs["reference_index"]].sizes[dims.TIME]
    np.testing.assert_allclose(out[dims.NTIME].values, np.linspace(0, 1, m))
    assert out[dims.FINGER_POSITION].dims == (dims.TRIAL, dims.NTIME, dims.FINGER, dims.AXIS)
    assert out[dims.GLOVE_FLEXURE].dims == (dims.TRIAL, dims.NTIME, dims.JOINT)
    assert out[dims.TACTILE_FORCE].attrs["units"] == "N"
    assert out[dims.PHASE_START_TRUE].dims == (dims.TRIAL, dims.PHASE)
    assert out[FILLED].dtype == bool and out[FILLED].any()
    assert out[dims.PHASE_TRUE].dtype.kind == "i"
    assert set(np.unique(out[dims.PHASE_TRUE])) <= set(range(5))
    assert np.all(np.diff(out[dims.PHASE_TRUE].values, axis=1) >= 0)  # codes stay ordered
    assert out["warping_path"].dims == (dims.TRIAL, PATH_STEP, PATH_PAIR)
    assert dims.TIME not in out.dims
    for k, ds in enumerate(trials):
        t = ds[dims.TIME].values
        wt = out["warped_time"].values[k]
        # mean of the trial samples matched to the first and last reference samples
        assert t[0] <= wt[0] < t[5] and t[-6] < wt[-1] <= t[-1]
        assert np.all(np.diff(wt) >= 0)
        L = int(out["path_length"][k])
        assert np.all(out["warping_path"].values[k, L:] == -1)
        assert np.all(out["warping_path"].values[k, :L] >= 0)
    k_ref = out.attrs["reference_index"]
    assert out["dtw_distance"].values[k_ref] == 0.0
    np.testing.assert_array_equal(
        out[dims.PHASE_TRUE].values[k_ref], trials[k_ref][dims.PHASE_TRUE].values
    )
    # the Dataset is writable as netCDF (attrs and dtypes are netCDF-compatible)
    back = xr.load_dataset(out.to_netcdf(engine="h5netcdf"), engine="h5netcdf")
    xr.testing.assert_identical(back, out)


def test_recovers_known_warp(curve):
    n = 300
    rate = 50.0
    u = np.linspace(0.0, 1.0, n)
    ref = position_trial(u * (n - 1) / rate, curve(u), trial_id="ref")
    warped = position_trial(u * (n - 1) / rate, curve(u**1.5), trial_id="warped")
    out = align_trials([ref, warped], reference=0)
    s = out[dims.NTIME].values
    # trial time at which the warped copy reaches path parameter s: (t / T)^1.5 = s
    expected = (n - 1) / rate * s ** (1 / 1.5)
    got = out["warped_time"].sel(trial="warped").values
    err = got - expected
    assert np.sqrt(np.mean(err**2)) < 0.01 * (n - 1) / rate  # < 1 % RMS
    assert np.max(np.abs(err)) < 3.0 / rate  # within a few samples
    np.testing.assert_allclose(out["warped_time"].sel(trial="ref").values, ref[dims.TIME])
    np.testing.assert_allclose(
        out[dims.POSITION].sel(trial="warped"), out[dims.POSITION].sel(trial="ref"), atol=0.1
    )


def test_layers_agree(make_multisensor):
    trials = make_multisensor(5, lengths=[80, 100, 95, 110, 70])
    out = align_trials(trials, band="sakoe_chiba", radius=20)
    feats = [hand_position(ds).transpose(dims.TIME, dims.AXIS).values for ds in trials]
    feats = core.normalise(feats)
    r = core.medoid_index(feats, band="sakoe_chiba", radius=20)
    assert out.attrs["reference_index"] == r
    paths, dists = core.paths_to_reference(feats, feats[r], band="sakoe_chiba", radius=20)
    m = feats[r].shape[0]
    np.testing.assert_allclose(out["dtw_distance"].values, dists, rtol=1e-10)
    for k, ds in enumerate(trials):
        np.testing.assert_array_equal(trial_path(out, k), paths[k])
        for name in (dims.FINGER_POSITION, dims.TACTILE_FORCE, dims.GLOVE_FLEXURE):
            raw = ds[name].transpose(dims.TIME, ...).values
            np.testing.assert_allclose(
                out[name].values[k], core.warp(raw, paths[k], m), rtol=1e-10, equal_nan=True
            )
        np.testing.assert_array_equal(
            out[dims.PHASE_TRUE].values[k], core.warp(ds[dims.PHASE_TRUE].values, paths[k], m)
        )
        np.testing.assert_allclose(
            out["warped_time"].values[k],
            core.warp_time(paths[k], ds[dims.TIME].values, m),
            rtol=1e-10,
        )


def test_all_channels_share_the_path(make_multisensor):
    trials = make_multisensor(4, lengths=[90, 120, 100, 130])
    out = align_trials(trials, band="itakura")
    hand = out[dims.FINGER_POSITION].sel(finger=["thumb", "index", "middle"]).mean(dims.FINGER)
    # object_position = 2 * hand + 1 in every raw sample, so also after warping
    xr.testing.assert_allclose(out[dims.OBJECT_POSITION], 2.0 * hand + 1.0, rtol=1e-10)
    assert out.attrs["band"] == "itakura"


def test_sakoe_chiba_radius_in_attrs_and_respected(make_position):
    trials = make_position(4)
    out = align_trials(trials, band="sakoe_chiba", radius=4, reference=1)
    assert out.attrs["radius"] == 4 and out.attrs["band"] == "sakoe_chiba"
    for k in range(4):
        p = trial_path(out, k)
        assert np.abs(p[:, 0] - p[:, 1]).max() <= 4
    default = align_trials(trials, band="sakoe_chiba")
    assert default.attrs["radius"] == 12  # 10 % of 120 samples
    free = align_trials(trials)
    assert free.attrs["radius"] == -1 and free.attrs["band"] == "none"


def test_derivative_invariant_to_offset(make_multisensor):
    trials = make_multisensor(4, lengths=[90, 110, 100, 120])
    shifted = list(trials)
    shifted[2] = trials[2].assign(
        {dims.FINGER_POSITION: trials[2][dims.FINGER_POSITION] + np.array([5.0, -3.0, 2.0])}
    )
    a = align_trials(trials, derivative=True)
    b = align_trials(shifted, derivative=True)
    assert a.attrs["derivative"] == 1
    assert a.attrs["reference"] == b.attrs["reference"]
    np.testing.assert_array_equal(a["warping_path"].values, b["warping_path"].values)
    np.testing.assert_allclose(a["dtw_distance"], b["dtw_distance"], rtol=1e-9)
    np.testing.assert_allclose(a["warped_time"], b["warped_time"], rtol=1e-12)
    # plain DTW does see the offset
    c = align_trials(shifted)
    assert c["dtw_distance"].values[2] > 10 * align_trials(trials)["dtw_distance"].values[2]


def test_dba_reference(make_position):
    trials = make_position(5, lengths=[100, 120, 90, 110, 105])
    out = align_trials(trials, reference="dba", n_samples=64, dba_max_iter=10)
    assert out.attrs["reference"] == "dba" and out.attrs["reference_index"] == -1
    assert out.sizes[dims.NTIME] == 64
    assert out["reference_features"].shape == (64, 3)
    assert np.all(out["dtw_distance"].values > 0)
    assert np.all(np.isfinite(out[dims.POSITION].values))


def test_n_samples_resamples_the_reference(make_position):
    trials = make_position(3, lengths=[100, 120, 90])
    out = align_trials(trials, n_samples=50)
    assert out.sizes[dims.NTIME] == 50
    assert out[dims.POSITION].shape == (3, 50, 3)


def test_position_only_2d_different_lengths(make_position):
    trials = make_position(4, lengths=[60, 140, 100, 75], ndim=2)
    out = align_trials(trials, reference="medoid")
    assert out[dims.POSITION].dims == (dims.TRIAL, dims.NTIME, dims.AXIS)
    assert list(out[dims.AXIS].values) == ["x", "y"]
    assert out["original_time"].shape == (4, 140)
    assert np.isnan(out["original_time"].values[0, 60:]).all()
    assert list(out["path_length"].values) == [trial_path(out, k).shape[0] for k in range(4)]


def test_align_on_chosen_channels(make_multisensor):
    trials = make_multisensor(3, lengths=[90, 100, 110])
    out = align_trials(trials, on=[dims.GLOVE_FLEXURE, dims.OBJECT_POSITION])
    assert out.attrs["on"] == "glove_flexure,object_position"
    assert out.sizes["align_channel"] == len(dims.JOINTS) + 3
    assert out["align_channel"].values[0] == "glove_flexure/thumb_rotation"
    # object_position is an affine function of the hand: same paths as aligning on the hand
    a = align_trials(trials, on=dims.OBJECT_POSITION)
    b = align_trials(trials, on="hand")
    np.testing.assert_array_equal(a["warping_path"].values, b["warping_path"].values)


def test_to_trial_time_and_to_ntime(make_position):
    trials = make_position(3, lengths=[100, 130, 80])
    out = align_trials(trials, reference=0)
    # the reference trial maps back onto itself exactly
    back = to_trial_time(out, "p0", out[dims.POSITION])
    assert back.dims == (dims.TIME, dims.AXIS)
    np.testing.assert_allclose(back.values, trials[0][dims.POSITION].values)
    np.testing.assert_allclose(back[dims.TIME], trials[0][dims.TIME])
    np.testing.assert_allclose(to_ntime(out, 0, trials[0][dims.TIME].values), out[dims.NTIME])
    # another trial: its own warped values come back close to the original samples
    back = to_trial_time(out, "p1", out[dims.POSITION].sel(trial="p1"))
    assert back.sizes[dims.TIME] == 130
    err = np.abs(back.values - trials[1][dims.POSITION].values)
    assert np.median(err) < 0.05
    codes = to_trial_time(out, 1, np.arange(out.sizes[dims.NTIME]) // 20)
    assert codes.dtype.kind == "i" and np.all(np.diff(codes.values) >= 0)
    nt = to_ntime(out, "p1", [0.0, trials[1][dims.TIME].values[-1]])
    np.testing.assert_allclose(nt, [0.0, 1.0])
    with pytest.raises(InputError, match="no trial"):
        to_trial_time(out, "nope", out[dims.POSITION])
    with pytest.raises(InputError, match="samples"):
        to_trial_time(out, 0, np.zeros(3))


def test_bad_input(make_position, make_multisensor):
    trials = make_position(3)
    with pytest.raises(InputError, match="at least two"):
        align_trials([])
    with pytest.raises(InputError, match="at least two"):
        align_trials(trials[:1])
    mixed = [trials[0], make_multisensor(1)[0]]
    with pytest.raises(InputError, match="variables"):
        align_trials(mixed)
    flat = make_position(1, ndim=2)[0]
    flat.attrs["trial_id"] = "flat"
    with pytest.raises(InputError, match="axis"):
        align_trials([trials[0], flat])
    with pytest.raises(InputError, match="unique"):
        align_trials([trials[0], trials[0]])
    with pytest.raises(InputError, match="reference"):
        align_trials(trials, reference="mean")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="out of range"):
        align_trials(trials, reference=3)
    with pytest.raises(InputError, match="radius"):
        align_trials(trials, radius=3)
    with pytest.raises(InputError, match="n_samples"):
        align_trials(trials, n_samples=1)
    with pytest.raises(InputError, match="glove_flexure"):
        align_trials(trials, on=dims.GLOVE_FLEXURE)
    holes = trials[1].copy(deep=True)
    holes[dims.POSITION][5, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        align_trials([trials[0], holes])


def test_phases_register_every_trial_phase_by_phase_on_the_mean_bounds(make_position):
    trials = make_position(3, lengths=[90, 130, 110], ndim=2)
    fractions = np.array([[0.0, 0.2, 0.7], [0.0, 0.4, 0.5], [0.0, 0.3, 0.6]])
    starts = []
    for ds, f in zip(trials, fractions, strict=True):
        t = ds[dims.TIME].values
        starts.append(t[0] + f * (t[-1] - t[0]))
    out = align_trials(trials, reference="phases", phase_starts=starts, n_samples=201)
    assert out.attrs["reference"] == "phases"
    np.testing.assert_allclose(out.attrs["phase_bounds"], np.r_[fractions.mean(axis=0), 1.0])
    bounds = np.concatenate([fractions.mean(axis=0), [1.0]])
    for k, ds in enumerate(trials):
        # each trial's phases start at the trials' mean bounds of normalised time
        np.testing.assert_allclose(to_ntime(out, k, starts[k]), bounds[:-1], atol=1e-9)
        wt = out["warped_time"].values[k]
        assert wt[0] == ds[dims.TIME].values[0] and wt[-1] == ds[dims.TIME].values[-1]
        # the positions are the trial's own, read at those instants
        t, p = ds[dims.TIME].values, hand_position(ds).transpose(dims.TIME, ...).values
        expect = np.stack([np.interp(wt, t, p[:, a]) for a in range(2)], axis=-1)
        np.testing.assert_allclose(out[dims.POSITION].values[k], expect, atol=1e-12)
    # "time" maps each trial's span linearly, whatever its phases
    lin = align_trials(trials, reference="time", n_samples=201)
    t0 = trials[1][dims.TIME].values
    np.testing.assert_allclose(lin["warped_time"].values[1], np.linspace(t0[0], t0[-1], 201))
    with pytest.raises(InputError, match="phase starts"):
        align_trials(trials, reference="phases")
    with pytest.raises(InputError, match=r"'p1'.*phase starts"):
        align_trials(trials, reference="phases", phase_starts=[starts[0], starts[1][:2], starts[2]])
