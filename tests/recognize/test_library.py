"""Library files: tasks added to a saved library keep their names; edited settings refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from motionpatterns.errors import ModelFileError
from motionpatterns.recognize import MotionLibrary, classify
from motionpatterns.recognize.library import LIBRARY_ATTR


def _trials_of(trials, task: str) -> list:
    return [t for t in trials if str(t.attrs["task"]) == task]


def test_added_task_with_a_longer_name_round_trips(small_trials, tmp_path):
    lifts = _trials_of(small_trials, "pick_and_lift")
    path = tmp_path / "lib.nc"
    MotionLibrary(trajectory=False, method="fast").fit(
        {"pick_and_lift": lifts}, random_seed=0
    ).save(path)
    lib = MotionLibrary.load(path)  # its labels read back from the file
    longer = "pick_and_lift_by_another_subject"
    lib.add_task(longer, lifts, random_seed=1)
    lib.save(path)
    back = MotionLibrary.load(path)
    assert back.tasks == ["pick_and_lift", longer]
    post = back.model_.posterior
    assert [str(t) for t in post["task"].values] == ["pick_and_lift", longer]
    result = classify(back, lifts[0])
    assert list(result.beliefs["task"].values) == ["pick_and_lift", longer]
    assert np.isfinite(result.beliefs.values).all()


@pytest.fixture(scope="module")
def lift_file(small_trials, tmp_path_factory) -> Path:
    lifts = _trials_of(small_trials, "pick_and_lift")
    path = tmp_path_factory.mktemp("lib") / "lift.nc"
    return (
        MotionLibrary(trajectory=False, method="fast")
        .fit({"pick_and_lift": lifts}, random_seed=0)
        .save(path)
    )


def _edit_meta(change):
    def edit(groups) -> None:
        attrs = groups["posterior"].attrs
        meta = json.loads(attrs[LIBRARY_ATTR])
        change(meta)
        attrs[LIBRARY_ATTR] = json.dumps(meta, sort_keys=True)

    return edit


def _drop_library_phase(meta) -> None:
    meta["phases"] = meta["phases"][:-1]


def _reverse_task_phases(meta) -> None:
    meta["task_phases"]["pick_and_lift"] = meta["task_phases"]["pick_and_lift"][::-1]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (_drop_library_phase, r"phases .* differ from the model's"),
        (_reverse_task_phases, r"phases .* of task 'pick_and_lift' are not in the model's"),
    ],
)
def test_phases_of_the_settings_and_the_model_must_agree(
    lift_file, tmp_path, rewrite_model, change, message
) -> None:
    path = tmp_path / "edited.nc"
    shutil.copyfile(lift_file, path)
    rewrite_model(path, _edit_meta(change))
    with pytest.raises(ModelFileError, match=rf"{path.name}: {LIBRARY_ATTR}: {message}"):
        MotionLibrary.load(path)


def test_rewritten_library_still_loads(lift_file, tmp_path, rewrite_model) -> None:
    path = tmp_path / "same.nc"
    shutil.copyfile(lift_file, path)
    rewrite_model(path, _edit_meta(lambda meta: None))
    assert MotionLibrary.load(path).tasks == ["pick_and_lift"]


def test_an_axis_that_never_moves_is_learned_saved_and_read(tmp_path, rewrite_model):
    """A planar task recorded in 3-D (its height held constant) keeps a positive spread on
    that axis: the file verifies on reading and new trials are recognised."""
    from shapes_synthetic import demonstration

    from motionpatterns.io.format import position_trial

    rng = np.random.default_rng(3)

    def flat(kind: str, k: int):
        xy, t = demonstration(kind, rng)
        xyz = np.c_[xy, np.full(len(t), 5.0)]
        return position_trial(t, xyz, task=kind, trial_id=f"{kind}-{k}", units="mm")

    trials = {kind: [flat(kind, k) for k in range(5)] for kind in ("arc", "zigzag")}
    lib = MotionLibrary(method="fast").fit(trials, random_seed=0)
    post = lib.model_.posterior
    assert float(post["traj_trial_sd"].min()) > 0 and float(post["traj_noise_sd"].min()) > 0
    back = MotionLibrary.load(lib.save(tmp_path / "flat.nc"))
    assert back.task_align_ == dict.fromkeys(trials, lib.alignment_choice_["reference"])
    for kind in trials:
        res = classify(back, flat(kind, 9))
        assert res.final.idxmax("task").item() == kind and res.decision == kind
    # a file of position-only tasks learned before the alignment was recorded: in time
    rewrite_model(tmp_path / "flat.nc", _edit_meta(_without_alignment))
    earlier = MotionLibrary.load(tmp_path / "flat.nc")
    assert earlier.task_align_ == dict.fromkeys(trials, "time")
    # a task added to it is aligned as its tasks are
    earlier.add_task("arc2", [flat("arc", k) for k in range(10, 14)], random_seed=0)
    assert earlier.task_align_["arc2"] == "time"


def _without_alignment(meta) -> None:
    meta.pop("task_align")
    meta.pop("alignment_choice")


def test_a_file_without_its_alignment_reads_as_the_default_it_was_learned_with(
    lift_file, tmp_path, rewrite_model
) -> None:
    assert MotionLibrary.load(lift_file).task_align_ == {"pick_and_lift": "medoid"}
    path = tmp_path / "earlier.nc"
    shutil.copyfile(lift_file, path)
    rewrite_model(path, _edit_meta(_without_alignment))
    lib = MotionLibrary.load(path)
    assert lib.task_align_ == {"pick_and_lift": "medoid"} and lib.alignment_choice_ is None
    assert lib.describe_alignment() == "alignment: by DTW onto the medoid trial"
    bad = tmp_path / "edited.nc"
    shutil.copyfile(lift_file, bad)
    rewrite_model(bad, _edit_meta(lambda meta: meta["task_align"].update(pick_and_lift="mean")))
    with pytest.raises(ModelFileError, match=r"edited\.nc: .*alignment 'mean'"):
        MotionLibrary.load(bad)
    rewrite_model(bad, _edit_meta(lambda meta: meta["task_align"].clear()))
    with pytest.raises(ModelFileError, match=r"edited\.nc: .*task_align names \[\], not the tasks"):
        MotionLibrary.load(bad)
