"""Frequentist selection of relevant features."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.features.core import DIRECTIONS
from motionpatterns.features.dataset import trials_phase_counts
from motionpatterns.features.relevance import (
    TABLE_COLUMNS,
    relevance,
    relevance_by_kind,
    relevance_table,
    relevant_points,
)

UP, LEFT, STILL, DOWN = (DIRECTIONS.index(n) for n in ("up", "left", "still", "down"))


def task_trials(
    make_features: Callable[..., xr.Dataset], n_trials: int, n_up: int, n_left: int
) -> list[xr.Dataset]:
    """Trials of 20 reach steps (phase 0): "up" in n_up trials, "left" in n_left, else still."""
    out = []
    for k in range(n_trials):
        codes = np.full(20, STILL)
        codes[:5] = UP if k < n_up else STILL
        codes[5:9] = LEFT if k < n_left else STILL
        codes[19] = DOWN  # 1 step in 20: below the 0.1 frequency
        out.append(make_features(codes, np.zeros(20, dtype=int), trial_id=f"t{k}"))
    return out


def test_six_of_seven_is_relevant_four_of_seven_is_not(
    make_features: Callable[..., xr.Dataset],
) -> None:
    trials = task_trials(make_features, 7, n_up=6, n_left=4)
    table = relevance_table(trials)
    assert tuple(table.columns) == TABLE_COLUMNS
    reach = table[(table["phase"] == "reach") & (table["kind"] == "direction")].set_index("feature")
    assert reach.loc["up", "relevant"] and reach.loc["up", "fraction_of_trials"] == 6 / 7
    assert not reach.loc["left", "relevant"]
    assert reach.loc["left", "fraction_of_trials"] == pytest.approx(4 / 7)
    assert reach.loc["still", "relevant"]
    assert not reach.loc["down", "relevant"]  # present everywhere but never frequent
    assert set(table.loc[table["relevant"], "feature"]) == {"up", "still"}
    # phases without steps are never relevant
    assert not table.loc[table["phase"] != "reach", "relevant"].any()


def test_threshold_and_min_frequency_are_adjustable(
    make_features: Callable[..., xr.Dataset],
) -> None:
    trials = task_trials(make_features, 7, n_up=6, n_left=4)
    counts = trials_phase_counts(trials)
    low = relevance(counts, threshold=0.5).sel(phase="reach")
    assert bool(low["relevant"].sel(direction="left"))
    tiny = relevance(counts, min_frequency=0.05).sel(phase="reach")
    assert bool(tiny["relevant"].sel(direction="down"))
    # exactly at the threshold counts: 7 of 10 at 0.7
    ten = trials_phase_counts(task_trials(make_features, 10, n_up=7, n_left=6))
    rel = relevance(ten).sel(phase="reach")
    assert bool(rel["relevant"].sel(direction="up"))
    assert not bool(rel["relevant"].sel(direction="left"))
    with pytest.raises(InputError):
        relevance(counts, threshold=1.5)


def test_xarray_version(make_features: Callable[..., xr.Dataset]) -> None:
    counts = trials_phase_counts(task_trials(make_features, 7, n_up=6, n_left=4))
    rel = relevance(counts)
    assert rel["relevant"].dims == (dims.PHASE, dims.DIRECTION)
    assert rel["frequent"].dims == (dims.TRIAL, dims.PHASE, dims.DIRECTION)
    assert rel.attrs["kind"] == "direction" and rel.attrs["n_trials"] == 7
    assert int(rel["n_frequent"].sel(phase="reach", direction="up")) == 6
    by_kind = relevance_by_kind(task_trials(make_features, 7, n_up=6, n_left=4))
    assert list(by_kind) == ["direction"]  # these features have no orientation


def test_relevant_points(make_features: Callable[..., xr.Dataset]) -> None:
    trials = task_trials(make_features, 7, n_up=6, n_left=4)
    table = relevance_table(trials)
    pts = relevant_points(trials, table)
    assert set(pts["feature"]) == {"up", "still"}
    assert set(pts["phase"]) == {"reach"} and set(pts["kind"]) == {"direction"}
    for c in ("trial", "step", "x", "y", "z", "time", "ntime"):
        assert c in pts.columns
    t0 = pts[pts["trial"] == "t0"]
    assert list(t0.loc[t0["feature"] == "up", "step"]) == [0, 1, 2, 3, 4]
    assert len(pts) == 6 * 5 + (4 * 10 + 2 * 14 + 19)  # "up" steps, then "still" steps
    np.testing.assert_allclose(t0["x"], t0["step"].astype(float))
    # the same from the xarray version
    counts = trials_phase_counts(trials)
    pd.testing.assert_frame_equal(relevant_points(trials, relevance(counts)), pts)


def test_orientation_is_selected_separately(make_trial: Callable[..., xr.Dataset]) -> None:
    from motionpatterns.features.dataset import trial_features

    trials = []
    for k in range(7):
        t = np.linspace(0.0, 1.0, 101)
        centre = np.column_stack([10 + 4 * t, 0 * t, 2 + 0 * t])
        tilt = 80.0 if k < 5 else 0.0  # side grasp in 5 of 7 trials
        trials.append(trial_features(make_trial(t, centre, tilt_deg=tilt, trial_id=str(k))))
    table = relevance_table(trials)
    assert set(table["kind"]) == {"direction", "orientation"}
    orient = table[table["kind"] == "orientation"].set_index("feature")
    assert orient.loc["side", "relevant"] and not orient.loc["top", "relevant"]
    assert orient.loc["side", "fraction_of_trials"] == pytest.approx(5 / 7)
    assert orient.loc["top", "phase"] == "all"  # no phase labels: one phase
