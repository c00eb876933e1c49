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


def _path_trial(rng, ndim: int, units: str, n: int = 400, *, ragged: bool = False):
    """A curved reach of ``ndim`` axes with rest before and after and sensor noise;
    ``ragged``: at irregular times, with a run of missing samples and some scattered ones."""
    from motionpatterns.io.format import position_trial

    t = np.linspace(0.0, 4.0, n)
    if ragged:
        t = np.concatenate([[0.0], np.sort(rng.uniform(0.0, 4.0, n - 1))])
    s = np.clip((t - 0.8) / 2.4, 0.0, 1.0)
    s = s * s * (3 - 2 * s)
    path = np.stack([40 * s, 15 * np.sin(np.pi * s), 5 * s**2][:ndim], axis=-1)
    path = path + rng.normal(0.0, 0.05, path.shape) + 7.0
    if ragged:
        path[n // 3 : n // 3 + 15] = np.nan
        path[rng.choice(n, 10, replace=False)] = np.nan
    return position_trial(t, path, task="reach", units=units, source="reach-7.csv")


@pytest.mark.parametrize(
    ("ndim", "units", "config"),
    [
        (2, "mm", {}),
        (3, "ragged", {"segment": {"method": "speed_minima"}}),
        (2, "", {"frame": {"invariance": "absolute", "trim_rest": False}}),
        (3, "mm", {"frame": {"invariance": "translation"}, "segment": {"method": "speed_minima"}}),
        (
            3,
            "cm",
            {
                "frame": {"invariance": "similarity"},
                "segment": {"names": ["out", "over", "down"]},
                "features": {"system": "spherical", "fraction": 0.03, "origin": "centroid"},
            },
        ),
        (2, "px", {"segment": {"n_phases": 4}, "features": {"step": 0.05}}),
    ],
)
def test_a_path_described_in_numpy_equals_its_dataset_description(rng, ndim, units, config):
    """describe_path gives the arrays of describe_trial for a position-only trial."""
    from motionpatterns.features import phase_counts
    from motionpatterns.io.format import hand_position
    from motionpatterns.pipeline import describe_path, describes_as_path

    trial = _path_trial(rng, ndim, "mm" if units == "ragged" else units, ragged=units == "ragged")
    assert describes_as_path(trial)
    d = describe_trial(trial, config)
    shared: dict = {}
    p = describe_path(trial, config, shared=shared)
    assert p is not None
    np.testing.assert_array_equal(p.times, d.framed[dims.TIME].values)
    np.testing.assert_array_equal(
        p.positions,
        hand_position(d.framed).transpose(dims.TIME, ...).values,  # NaN too
    )
    assert p.phase_names == tuple(d.phase_names)
    assert p.segmentation == d.segmentation.attrs["segmentation"]
    np.testing.assert_array_equal(p.phase_code, d.segmentation["phase_code"].values)
    np.testing.assert_array_equal(p.phase_start, d.segmentation["phase_start"].values)
    np.testing.assert_array_equal(p.phase_end, d.segmentation["phase_end"].values)
    phases = list(reversed(p.phase_names))  # selected by name, in any order
    counts = phase_counts(d.features, d.segmentation["phase_code"]).sel({dims.PHASE: phases})
    assert p.counts(phases).sum() >= 5
    np.testing.assert_array_equal(p.counts(phases), counts.values)
    again = describe_path(trial, config, shared=shared)  # the steps shared
    assert again is not None and again.positions is p.positions


def test_a_resting_path_has_no_description_and_bad_settings_name_the_file(rng):
    from motionpatterns.io.format import position_trial
    from motionpatterns.pipeline import describe_path

    still = position_trial(np.linspace(0, 2, 50), np.full((50, 2), 3.0), source="still.csv")
    with pytest.raises(InputError, match="never moves"):
        describe_trial(still)
    assert describe_path(still) is None
    short = _path_trial(rng, 2, "mm", n=4)
    cfg = {"frame": {"trim_rest": False}}
    for describe in (describe_trial, describe_path):
        with pytest.raises(InputError, match="fewer than 5 phases") as err:
            describe(short, cfg)
        assert str(err.value.path) == "reach-7.csv" and err.value.field == "time"
