"""Round trips through session folders, position CSVs, NetCDF, sets of trials and tslearn."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from io_synthetic import make_session

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io import (
    export_csv,
    from_tslearn,
    load_any,
    load_trial,
    load_trials,
    read_position_csv,
    read_session,
    save_trial,
    save_trials,
    sync_session,
    to_tslearn,
    write_position_csv,
    write_session,
)
from motionpatterns.io.format import hand_position


def write_text(path, text: str):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_session_folder_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(0)
    s = make_session(jitter=0.2)
    s.streams["glove"].loc[5:7, "wrist_yaw"] = np.nan
    s.streams["fingers"].iloc[:, 1:] *= 1 + rng.normal(0, 1e-3, s.streams["fingers"].shape)[:, 1:]
    folder = write_session(s, tmp_path / "trial" / "t001")
    back = read_session(folder)
    assert set(back.streams) == set(s.streams)
    for name, df in s.streams.items():
        pd.testing.assert_frame_equal(back.streams[name], df, check_exact=True)
    assert back.meta.pop("source") == str(folder)
    assert back.meta == s.meta
    assert sorted(p.name for p in folder.iterdir()) == [
        "fingers.csv",
        "glove.csv",
        "object.csv",
        "session.json",
        "tactile.csv",
    ]
    with pytest.raises(FileExistsError):
        write_session(s, folder)
    write_session(s, folder, overwrite=True)
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(".")]


def test_session_csv_to_netcdf_identical(tmp_path) -> None:
    folder = write_session(make_session(), tmp_path / "pour" / "t001")
    ds = sync_session(read_session(folder))
    path = save_trial(ds, tmp_path / "t001.nc")
    back = load_trial(path)
    xr.testing.assert_identical(back, ds)
    for name in ds.variables:
        assert back[name].dtype == ds[name].dtype, name
    assert back["finger_position_filled"].dtype == bool


def test_position_csv_to_netcdf_identical(tmp_path) -> None:
    t = [float(a) for a in np.arange(50) / 60]
    rows = "\n".join(f"{a!r},{float(np.sin(a))!r},{float(np.cos(a))!r},{a / 3!r}" for a in t)
    rows = rows.replace(f"{t[10]!r},{float(np.sin(t[10]))!r}", f"{t[10]!r},")
    path = write_text(tmp_path / "reach" / "demo7.csv", "time,x,y,z\n" + rows + "\n")
    ds = read_position_csv(path, units="cm")
    assert ds.attrs["task"] == "reach" and ds.attrs["trial_id"] == "demo7"
    assert ds.attrs["subject"] == "unknown"
    assert ds["position"].attrs["units"] == "cm"
    flag = ds["position_filled"].values
    assert flag[10] and flag.sum() == 1
    assert ds["position"].sel(axis="x").values[10] == pytest.approx(np.sin(t[10]), abs=1e-3)
    back = load_trial(save_trial(ds, tmp_path / "demo7.nc"))
    xr.testing.assert_identical(back, ds)
    out = write_position_csv(back, tmp_path / "out.csv")
    again = read_position_csv(out, task="reach", trial_id="demo7")
    np.testing.assert_array_equal(again["position"].values, ds["position"].values)
    np.testing.assert_array_equal(again[dims.TIME].values, ds[dims.TIME].values)


def test_position_csv_2d_and_multisensor_hand_position(tmp_path) -> None:
    path = write_text(tmp_path / "a.csv", "time,x,y\n0,1,2\n0.1,2,3\n0.2,3,4\n")
    ds = read_position_csv(path, task="t", subject="s", trial_id="7")
    assert list(ds[dims.AXIS].values) == ["x", "y"]
    trial = sync_session(make_session())
    out = write_position_csv(trial, tmp_path / "hand.csv")
    back = read_position_csv(out)
    np.testing.assert_array_equal(back["position"].values, hand_position(trial).values)


def test_a_path_along_one_axis_is_held_in_the_plane_and_written_back_with_its_axis(
    tmp_path,
) -> None:
    """``time,x``: a coordinate tracked alone (a hand in video, a slider, a joint angle)."""
    from motionpatterns.io.format import recorded_axes

    t = np.arange(40) / 30
    rows = "\n".join(f"{float(a)!r},{float(np.sin(a))!r}" for a in t)
    path = write_text(tmp_path / "draw" / "g1.csv", "time,x\n" + rows + "\n")
    ds = read_position_csv(path)
    assert list(ds[dims.AXIS].values) == ["x", "y"] and recorded_axes(ds) == 1
    np.testing.assert_array_equal(ds["position"].sel(axis="x").values, np.sin(t))
    assert not ds["position"].sel(axis="y").values.any()
    back = load_trial(save_trial(ds, tmp_path / "g1.nc"))
    xr.testing.assert_identical(back, ds)
    out = write_position_csv(back, tmp_path / "out.csv")
    assert out.read_text().splitlines()[0] == "time,x"
    read_back = read_position_csv(out, task="draw", trial_id="g1")
    xr.testing.assert_identical(read_back.assign_attrs(source=ds.attrs["source"]), ds)
    arr = to_tslearn([ds, ds])
    assert arr.shape == (2, 40, 1)
    again = from_tslearn(arr, time=t, task="draw")[0]
    assert recorded_axes(again) == 1
    np.testing.assert_array_equal(again["position"].values, ds["position"].values)
    moved = ds.assign(position=ds["position"] + 1.0)  # y no longer 0: not a path along x
    with pytest.raises(InputError, match=r"field 'recorded_axes'.*y that is not 0"):
        write_position_csv(moved, tmp_path / "moved.csv")
    assert not (tmp_path / "moved.csv").exists()


def test_position_csv_long_nan_run(tmp_path) -> None:
    lines = [f"{i / 100!r},{'' if 20 <= i < 40 else i},{i}" for i in range(60)]
    path = write_text(tmp_path / "a.csv", "time,x,y\n" + "\n".join(lines) + "\n")
    with pytest.raises(InputError) as e:
        read_position_csv(path)
    assert str(e.value).startswith(f"{path}:22: field 'x': NaN run")
    assert "t=0.19" in str(e.value)
    assert read_position_csv(path, max_gap_s=0.5)["position_filled"].sum() == 20


def _trials_of_different_lengths() -> list[xr.Dataset]:
    a = sync_session(make_session(duration=1.0, seed=1))
    b = sync_session(make_session(duration=1.5, seed=2))
    b.attrs["trial_id"] = "t/002 b"
    c = from_tslearn(np.random.default_rng(0).normal(size=(1, 17, 2)), rate_hz=30.0)[0]
    return [b, a, c]


def test_trial_set_round_trip(tmp_path) -> None:
    trials = _trials_of_different_lengths()
    path = save_trials(trials, tmp_path / "set.nc")
    back = load_trials(path)
    assert [d.sizes[dims.TIME] for d in back] == [d.sizes[dims.TIME] for d in trials]
    for x, y in zip(back, trials, strict=True):
        xr.testing.assert_identical(x, y)
    assert [d.attrs["trial_id"] for d in load_any(path)] == ["t/002 b", "t001", "0"]
    with pytest.raises(InputError, match="load_trials"):
        load_trial(path)
    # a single-trial file read as a set
    single = save_trial(trials[1], tmp_path / "one.nc")
    xr.testing.assert_identical(load_trials(single)[0], trials[1])


def test_tslearn_round_trip() -> None:
    rng = np.random.default_rng(4)
    X = rng.normal(size=(3, 20, 3))
    X[1, 12:] = np.nan
    X[2, 5:] = np.nan
    trials = from_tslearn(X, rate_hz=50.0, task="wipe", trial_ids=["a", "b", "c"])
    assert [d.sizes[dims.TIME] for d in trials] == [20, 12, 5]
    assert trials[1].attrs["trial_id"] == "b" and trials[0].attrs["task"] == "wipe"
    np.testing.assert_array_equal(trials[0][dims.TIME].values, np.arange(20) / 50.0)
    np.testing.assert_array_equal(to_tslearn(trials), X)
    multi = [sync_session(make_session(duration=d)) for d in (0.5, 0.7)]
    Y = to_tslearn(multi)
    assert Y.shape == (2, multi[1].sizes[dims.TIME], 3)
    np.testing.assert_array_equal(Y[0, : multi[0].sizes[dims.TIME]], hand_position(multi[0]))
    assert np.isnan(Y[0, multi[0].sizes[dims.TIME] :]).all()
    assert to_tslearn(multi, "glove_flexure").shape[2] == 22
    t = np.linspace(0, 1, 20)
    np.testing.assert_array_equal(from_tslearn(X[:1], time=t)[0][dims.TIME].values, t)


@pytest.mark.parametrize(
    ("X", "match"),
    [
        (np.zeros((3, 4)), "ndim 2"),
        (np.zeros((2, 4, 4)), "must be 1, 2 or 3, got 4"),
        (np.array([[[0.0, 1.0], [np.nan, 1.0], [2.0, 2.0]]]), "sample 1"),
        (np.full((1, 3, 2), np.nan), "empty"),
    ],
)
def test_tslearn_bad_arrays(X, match) -> None:
    with pytest.raises(InputError, match=match) as e:
        from_tslearn(X)
    assert "'X'" in str(e.value)


def test_export_csv_reads_back_to_the_same_values(tmp_path) -> None:
    s = make_session(jitter=0.1)
    s.streams["fingers"].loc[40:45, "ring_z"] = np.nan
    ds = sync_session(s, rate_hz=100.0)
    folder = export_csv(ds, tmp_path / "exported")
    back = load_any(folder)[0]
    assert back.attrs["rate_hz"] == 100.0
    assert set(back.data_vars) == set(ds.data_vars)
    for name in ds.data_vars:
        if name.endswith((dims.FILLED_SUFFIX, dims.SPIKE_SUFFIX)):
            continue
        np.testing.assert_array_equal(back[name].values, ds[name].values, err_msg=name)
        assert back[name].dims == ds[name].dims
    np.testing.assert_array_equal(back[dims.TIME].values, ds[dims.TIME].values)
    for a in ("task", "subject", "trial_id", "grasp", "repeat", "ok", "json_attrs"):
        assert back.attrs[a] == ds.attrs[a]
    same = sync_session(read_session(folder), rate_hz=100.0)
    np.testing.assert_array_equal(same["finger_position"].values, ds["finger_position"].values)
    # a position-only trial goes to <trial_id>.csv
    pos = read_position_csv(write_text(tmp_path / "p" / "d1.csv", "time,x,y\n0,1,2\n1,2,3\n"))
    out = export_csv(pos, tmp_path / "csvs")
    assert out == tmp_path / "csvs" / "d1.csv"
    np.testing.assert_array_equal(read_position_csv(out)["position"], pos["position"])


def test_load_any_folder(tmp_path) -> None:
    root = tmp_path / "data"
    write_session(make_session(duration=0.5), root / "b_session")
    save_trials(_trials_of_different_lengths()[:2], root / "a_set.nc")
    write_text(root / "reach" / "d1.csv", "time,x,y\n0,1,2\n0.1,2,3\n")
    write_text(root / "reach" / "d2.csv", "time,x,y\n0,1,2\n0.1,2,3\n")
    write_text(root / "notes.txt", "not data\n")
    write_text(root / "deep" / "deeper" / "d3.csv", "time,x,y\n0,1,2\n0.1,2,3\n")
    trials = load_any(root)
    ids = [d.attrs["trial_id"] for d in trials]
    assert ids == ["t/002 b", "t001", "t001", "d1", "d2"]
    assert [d.attrs["task"] for d in trials[3:]] == ["reach", "reach"]
    assert len(load_any(root / "b_session")) == 1
    assert len(load_any(root / "reach" / "d1.csv")) == 1
    with pytest.raises(InputError, match="unsupported"):
        load_any(root / "notes.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no trials"):
        load_any(tmp_path / "empty")


def test_position_csv_pauses_and_event_timestamps_are_resampled(tmp_path) -> None:
    """Event-driven rows (a mouse writes nothing while still) are a pause, not a gap."""
    rng = np.random.default_rng(0)
    moving = np.sort(rng.uniform(0.0, 1.0, 80))
    t = np.concatenate([moving, [1.8], 1.8 + np.sort(rng.uniform(0.01, 0.5, 30))])
    x = np.concatenate([moving / moving[-1], [1.0], 1.0 + (t[81:] - 1.8)])
    lines = [f"{a:.9f},{b:.9f},{2 * b:.9f}" for a, b in zip(t, x, strict=True)]
    path = write_text(tmp_path / "mouse.csv", "time,x,y\n" + "\n".join(lines) + "\n")
    ds = read_position_csv(path)  # the 0.8 s pause is longer than max_gap_s: kept, not refused
    steps = np.diff(ds[dims.TIME].values)
    np.testing.assert_allclose(steps, steps[0], rtol=1e-9)  # a uniform clock
    assert ds.attrs["resampled_hz"] == pytest.approx(1.0 / np.median(np.diff(t)))
    # the position during the pause is the position where the pointer stopped
    during = ds["position"].sel(time=slice(1.1, 1.7)).values
    np.testing.assert_allclose(during[:, 0], 1.0, atol=1e-9)
    assert ds["position_filled"].sel(time=slice(1.1, 1.7)).all()
    np.testing.assert_allclose(
        ds["position"].values[:, 0], np.interp(ds[dims.TIME].values, t, x), atol=1e-8
    )
