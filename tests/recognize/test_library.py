"""Library files: tasks added to a saved library keep their names and verify."""

from __future__ import annotations

import numpy as np

from motionpatterns.recognize import MotionLibrary, classify


def _trials_of(trials, task: str) -> list:
    return [t for t in trials if str(t.attrs["task"]) == task]


def test_added_task_with_a_longer_name_round_trips(small_trials, tmp_path):
    lifts = _trials_of(small_trials, "pick_and_lift")
    path = tmp_path / "lib.nc"
    MotionLibrary(trajectory=False).fit({"pick_and_lift": lifts}, random_seed=0).save(path)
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
