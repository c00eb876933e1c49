"""Generalized trajectory as an arc-length space curve of the relevant points."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motionpatterns.errors import InputError
from motionpatterns.io.netcdf import load_trial, save_trial
from motionpatterns.io.positions import read_position_csv, write_position_csv
from motionpatterns.recognize.interpolate import (
    ARCLENGTH,
    arclength_curve,
    bin_points,
    curve_to_position_trial,
    generalized_from_points,
)

R, C, TURNS = 2.0, 0.5, 2


def _helix(theta: np.ndarray) -> np.ndarray:
    return np.column_stack([R * np.cos(theta), R * np.sin(theta), C * theta])


HELIX_LENGTH = np.hypot(R, C) * 2 * np.pi * TURNS
DENSE = _helix(np.linspace(0.0, 2 * np.pi * TURNS, 20001))


def _distance_to_helix(p: np.ndarray) -> np.ndarray:
    return np.min(np.linalg.norm(p[:, None, :] - DENSE[None, ::4], axis=2), axis=1)


def test_noisy_helix_is_recovered(rng):
    sigma = 0.05
    theta = np.linspace(0.0, 2 * np.pi * TURNS, 300)
    noisy = _helix(theta) + rng.normal(0.0, sigma, (theta.size, 3))
    curve = arclength_curve(noisy, n_out=300, smoothing=sigma * np.sqrt(3))
    rms = np.sqrt(np.mean(_distance_to_helix(curve.values) ** 2))
    assert rms < 0.5 * sigma
    assert curve.attrs["length"] == pytest.approx(HELIX_LENGTH, rel=0.02)
    # the ends stay near the helix ends
    assert np.linalg.norm(curve.values[0] - DENSE[0]) < 4 * sigma
    assert np.linalg.norm(curve.values[-1] - DENSE[-1]) < 4 * sigma


def test_exact_points_are_interpolated():
    theta = np.linspace(0.0, 2 * np.pi * TURNS, 60)
    curve = arclength_curve(_helix(theta), n_out=400)
    assert np.max(_distance_to_helix(curve.values)) < 1e-2
    assert curve.attrs["length"] == pytest.approx(HELIX_LENGTH, rel=1e-3)


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(2, 40),
    n_out=st.integers(2, 300),
    seed=st.integers(0, 2**31),
    smooth=st.sampled_from([None, 0.0, 0.1, 1.0]),
    ndim=st.sampled_from([2, 3]),
)
def test_arclength_is_monotone_and_ends_at_length(n, n_out, seed, smooth, ndim):
    g = np.random.default_rng(seed)
    pts = np.cumsum(g.normal(size=(n, ndim)), axis=0)
    curve = arclength_curve(pts, n_out=n_out, smoothing=smooth)
    s = curve[ARCLENGTH].values
    assert curve.dims == (ARCLENGTH, "axis") and s.shape == (n_out,)
    assert s[0] == 0.0 and np.all(np.diff(s) > 0)
    assert s[-1] == pytest.approx(curve.attrs["length"])
    # the output polyline is an inscribed approximation of the curve: never longer
    chords = np.linalg.norm(np.diff(curve.values, axis=0), axis=1).sum()
    assert chords <= s[-1] * (1 + 1e-9)
    nt = curve["ntime"].values
    assert nt[0] == pytest.approx(0.0) and nt[-1] == pytest.approx(1.0)
    assert np.all(np.diff(nt) >= 0)


def test_equal_steps_along_the_curve():
    theta = np.linspace(0.0, 2 * np.pi * TURNS, 80)
    curve = arclength_curve(_helix(theta), n_out=1000)
    chords = np.linalg.norm(np.diff(curve.values, axis=0), axis=1)
    np.testing.assert_allclose(chords, chords.mean(), rtol=1e-3)


def _relevant_frame(rng, n_trials=6, n=80):
    rows = []
    for k in range(n_trials):
        nt = np.sort(rng.uniform(0, 1, n))
        pos = _helix(nt * 2 * np.pi * TURNS) + rng.normal(0, 0.05, (n, 3))
        for kind in ("direction", "orientation"):
            rows.append(
                pd.DataFrame(
                    {
                        "trial": str(k),
                        "step": np.arange(n),
                        "kind": kind,
                        "phase": "all",
                        "feature": "c",
                        "x": pos[:, 0],
                        "y": pos[:, 1],
                        "z": pos[:, 2],
                        "time": nt * 5,
                        "ntime": nt,
                    }
                )
            )
    return pd.concat(rows, ignore_index=True)


def test_generalized_from_points(rng):
    df = _relevant_frame(rng)
    binned = bin_points(df, n_bins=40)
    assert binned["count"].sum() == 6 * 80  # direction rows only, each step once
    assert np.all(np.diff(binned["ntime"]) > 0)
    curve = generalized_from_points(df, n_bins=40, units="in")
    assert curve.attrs["units"] == "in" and curve.attrs["smoothing"] > 0
    rms = np.sqrt(np.mean(_distance_to_helix(curve.values) ** 2))
    assert rms < 0.05
    assert curve.attrs["length"] == pytest.approx(HELIX_LENGTH, rel=0.05)
    # the curve follows the points in time order
    assert np.all(np.diff(curve["ntime"].values) > 0)


def test_export_round_trip(rng, tmp_path):
    curve = generalized_from_points(_relevant_frame(rng), n_bins=40, units="in")
    ds = curve_to_position_trial(curve, task="helix")
    assert ds.attrs["task"] == "helix"
    path = write_position_csv(ds, tmp_path / "generalized.csv")
    assert path.read_text().splitlines()[0] == "time,x,y,z"
    back = read_position_csv(path, units="in")
    np.testing.assert_allclose(back["time"].values, curve["ntime"].values, atol=1e-9)
    np.testing.assert_allclose(back["position"].values, curve.values, atol=1e-6)
    nc = load_trial(save_trial(ds, tmp_path / "generalized.nc"))
    np.testing.assert_allclose(nc["position"].values, curve.values)


def test_two_dimensional_export(tmp_path):
    t = np.linspace(0, np.pi, 30)
    curve = arclength_curve(np.column_stack([np.cos(t), np.sin(t)]), n_out=50)
    path = write_position_csv(curve_to_position_trial(curve), tmp_path / "c.csv")
    assert path.read_text().splitlines()[0] == "time,x,y"
    assert read_position_csv(path)["position"].shape == (50, 2)


def test_bad_input():
    with pytest.raises(InputError):
        arclength_curve(np.zeros((5, 4)))
    with pytest.raises(InputError):
        arclength_curve(np.ones((5, 3)))  # a single distinct point
    with pytest.raises(InputError):
        arclength_curve(np.eye(3), n_out=1)
    with pytest.raises(InputError):
        arclength_curve(np.eye(3), smoothing=-1.0)
    with pytest.raises(InputError):
        arclength_curve(np.eye(3), ntime=[0.0, 0.5, 0.2])
    with pytest.raises(InputError):
        bin_points(pd.DataFrame(columns=["trial", "step", "kind", "x", "y", "ntime"]))
    with pytest.raises(InputError):
        generalized_from_points(_relevant_frame(np.random.default_rng(0)), smoothing="bad")
