"""Trials to model inputs: segment, features and alignment chained with one config."""

from __future__ import annotations

import numpy as np
import pytest

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io import load_any, write_position_csv
from motionpatterns.pipeline import describe_trial, merge_config, prepare_task


@pytest.fixture(scope="module")
def place_trials(embedded_dir):
    return [load_any(p)[0] for p in sorted(embedded_dir.glob("pick_and_place-s1-*.nc"))[:4]]


def test_prepare_task_gives_the_model_inputs(place_trials):
    data = prepare_task(place_trials)
    phases = ["reach", "load", "lift", "transport", "release", "return"]
    assert list(data[dims.PHASE].values) == phases
    assert data["counts_dir"].dims == (dims.TRIAL, dims.PHASE, dims.DIRECTION)
    assert data["counts_dir"].sizes[dims.DIRECTION] == 27
    assert data["counts_ori"].sizes[dims.ORIENTATION] == 3
    assert data[dims.POSITION].dims == (dims.TRIAL, dims.NTIME, dims.AXIS)
    assert data[dims.POSITION].sizes[dims.NTIME] == 100
    bounds = data["phase_bounds"].values
    assert bounds[0] == 0.0 and bounds[-1] == 1.0 and np.all(np.diff(bounds) > 0)
    # lift is mostly upward, and every trial has steps in every moving phase
    lift = data["counts_dir"].sel({dims.PHASE: "lift"}).sum(dims.TRIAL)
    assert str(lift.idxmax().item()) == "up"
    assert (data["counts_dir"].sel({dims.PHASE: "reach"}).sum(dims.DIRECTION) > 5).all()
    assert data.attrs["task"] == "pick_and_place"


def test_position_only_csv_trials_go_through_all_stages(place_trials, tmp_path):
    folder = tmp_path / "pen_task"
    folder.mkdir()
    for k, ds in enumerate(place_trials):
        write_position_csv(ds, folder / f"demo{k}.csv")
    trials = load_any(folder)
    assert all(ds.attrs["task"] == "pen_task" for ds in trials)
    d = describe_trial(trials[0], {"segment": {"n_phases": 4}})
    assert len(d.phase_names) == 4 and "orientation" not in d.features
    data = prepare_task(trials, {"segment": {"n_phases": 4}})
    assert data["counts_dir"].sizes[dims.PHASE] == 4
    assert "counts_ori" not in data
    assert data[dims.POSITION].sizes[dims.AXIS] == 3


def test_bad_config_and_too_few_trials_are_errors(place_trials):
    with pytest.raises(InputError, match=r"features\.stepsize"):
        merge_config({"features": {"stepsize": 1}})
    with pytest.raises(InputError, match="unknown section"):
        merge_config({"plotting": {}})
    with pytest.raises(InputError, match="at least 2 trials"):
        prepare_task(place_trials[:1])


def test_descriptions_sharing_a_trials_steps_equal_descriptions_of_their_own(place_trials):
    """Several grammars of one trial: its frame and steps are computed once, labelled by each."""
    trial = place_trials[0]
    configs = [
        {"segment": {"grammar": g}} for g in ("pick_and_place", "pick_and_lift", "push_and_slide")
    ]
    shared: dict = {}
    for cfg in configs:
        alone = describe_trial(trial, cfg)
        reused = describe_trial(trial, cfg, shared=shared)
        assert reused.features.identical(alone.features)
        assert reused.segmentation.identical(alone.segmentation)
        assert reused.framed.identical(alone.framed)
    assert len(shared) == 1  # one frame and one set of steps for the three
    labels = {tuple(describe_trial(trial, c, shared=shared).phase_names) for c in configs}
    assert len(labels) == 3  # each labelled by its own segmentation
