"""Classification 1:N phase by phase, and the library that it uses."""

from __future__ import annotations

import numpy as np
import pytest
from evidence_paths import assert_same_evidence, stacked_and_task_by_task

from motionpatterns.errors import ModelFileError
from motionpatterns.io import load_any
from motionpatterns.recognize import TaskClassifier
from motionpatterns.recognize.classify import STEP, classify
from motionpatterns.recognize.library import MotionLibrary, merge_phase_orders


@pytest.fixture(scope="module")
def embedded(embedded_dir):
    return load_any(embedded_dir)


def _split(trials, tasks, held_out="t07"):
    train, test = {}, []
    for t in trials:
        if t.attrs["task"] not in tasks:
            continue
        if t.attrs["trial_id"].endswith(held_out):
            test.append(t)
        else:
            train.setdefault(t.attrs["task"], []).append(t)
    return train, test


@pytest.fixture(scope="module")
def table1(embedded):
    """Table I: pick-and-place and pick-and-lift learned from 7 trials each (subject 1)."""
    s1 = [t for t in embedded if t.attrs["subject"] == "s1"]
    train = {
        task: [t for t in s1 if t.attrs["task"] == task]
        for task in ("pick_and_place", "pick_and_lift")
    }
    lib = MotionLibrary(method="fast").fit(train, random_seed=0)
    return lib


def test_table_one_belief_in_the_true_task_rises_to_078(table1, embedded):
    new = [
        t for t in embedded if t.attrs["task"] == "pick_and_place" and t.attrs["subject"] == "s2"
    ]
    for trial in new[:3]:
        c = classify(table1, trial)
        b = c.beliefs.sel(task="pick_and_place").values
        assert b[-1] >= 0.78
        assert b[-1] > b[0]
        assert np.allclose(c.beliefs.sum("task"), 1.0)
        assert np.all(c.low <= c.beliefs + 1e-12) and np.all(c.beliefs <= c.high + 1e-12)
        assert list(c.beliefs[STEP].values)[:3] == ["reach", "load", "lift"]


def test_held_out_trials_of_three_tasks_are_recognised(embedded):
    train, test = _split(embedded, ("pick_and_place", "pick_and_lift", "push_and_slide"))
    clf = TaskClassifier(random_state=1, method="fast").fit(
        [t for ts in train.values() for t in ts]
    )
    proba = clf.predict_proba(test)
    assert np.allclose(proba.sum(axis=1), 1.0)
    truth = np.array([t.attrs["task"] for t in test])
    assert np.mean(clf.predict(test) == truth) == 1.0


def test_beliefs_do_not_depend_on_task_order(embedded):
    train, test = _split(embedded, ("pick_and_place", "pick_and_lift"))
    a = MotionLibrary(trajectory=False, method="fast").fit(train, random_seed=2)
    b = MotionLibrary(trajectory=False, method="fast").fit(
        dict(reversed(list(train.items()))), random_seed=2
    )
    ca = classify(a, test[0]).final
    cb = classify(b, test[0]).final
    assert ca.sel(task=cb.task.values).values == pytest.approx(cb.values, abs=0.02)


def test_library_save_load_round_trip_and_edit_refused(table1, embedded, tmp_path, rewrite_model):
    path = table1.save(tmp_path / "lib.nc")
    back = MotionLibrary.load(path)
    assert back.tasks == table1.tasks and back.task_phases_ == table1.task_phases_
    trial = embedded[0]
    np.testing.assert_allclose(
        classify(back, trial).beliefs.values, classify(table1, trial).beliefs.values, rtol=1e-12
    )

    def rename_phase(groups) -> None:
        attrs = groups["posterior"].attrs
        attrs["mp_library"] = attrs["mp_library"].replace("reach", "reech")

    # every other hash recomputed: the settings' own checksum refuses the edit
    rewrite_model(path, rename_phase, keep=("mp_library_sha256",))
    with pytest.raises(ModelFileError, match="mp_library does not match its checksum"):
        MotionLibrary.load(path)


def test_relevance_lists_only_each_tasks_own_phases(table1):
    table = table1.relevance()
    for task, phases in table1.task_phases_.items():
        assert set(table[table.task == task].phase) <= set(phases)
    lift_up = table[(table.phase == "lift") & (table.feature == "up")]
    assert lift_up.relevant.all()


def test_phase_orders_merge():
    merged = merge_phase_orders(
        [["reach", "load", "lift", "release"], ["reach", "slide", "release"]]
    )
    assert merged.index("reach") < merged.index("slide") < merged.index("release")
    assert merged.index("load") < merged.index("lift") < merged.index("release")
    with pytest.raises(ValueError, match="conflict"):
        merge_phase_orders([["a", "b"], ["b", "a"]])


@pytest.mark.parametrize(
    "missing", [("tactile_force",), ("object_position", "object_orientation")], ids=str
)
def test_a_trial_without_a_sensor_of_the_grammar_is_still_recognised(table1, embedded, missing):
    """Its phases are placed by alignment onto each task's curve, not by kinematic cuts."""
    from motionpatterns.recognize.classify import describe_query

    new = [t for t in embedded if t.attrs["subject"] == "s2" and t.attrs["task"] in table1.tasks]
    right = known = 0
    for trial in new[::3]:
        drop = [v for v in trial.data_vars if str(v).startswith(missing)]
        c = classify(table1, trial.drop_vars(drop))
        right += c.predicted == trial.attrs["task"]
        known += c.decision != "unknown"
        full = describe_query(table1, trial)[trial.attrs["task"]]
        part = describe_query(table1, trial.drop_vars(drop))[trial.attrs["task"]]
        # the phases found by alignment lie near those of the sensor events
        assert np.max(np.abs(part.phase_start - full.phase_start)) < 0.6
    assert right == len(new[::3])
    assert known >= len(new[::3]) - 1


def test_a_posterior_with_nan_is_refused_not_answered(table1, embedded, tmp_path):
    """NaN parameters (an edited file with a recomputed checksum) give an error, not 'nan'."""
    from motionpatterns.errors import ModelFileError
    from motionpatterns.model.io import Groups

    lib = MotionLibrary.load(table1.save(tmp_path / "lib.nc"))
    groups = lib.model_._idata
    post = groups.posterior.copy(deep=True)
    post["conc_dir"].loc[{"task": "pick_and_lift"}] = np.nan
    lib.model_._idata = Groups({**{g: groups[g] for g in groups.groups()}, "posterior": post})
    with pytest.raises(ModelFileError, match="pick_and_lift"):
        classify(lib, embedded[0], likelihood="features")


@pytest.fixture(scope="module")
def three_tasks(embedded):
    """The three embedded tasks of subject 1: 6, 6 and 5 phases."""
    s1 = [t for t in embedded if t.attrs["subject"] == "s1"]
    train, test = {}, []
    for t in s1:
        if t.attrs["trial_id"].endswith("t07"):
            test.append(t)
        else:
            train.setdefault(t.attrs["task"], []).append(t)
    return MotionLibrary(method="fast").fit(train, random_seed=0), test


@pytest.mark.parametrize("likelihood", ["features", "shape", "both"])
def test_all_tasks_at_once_score_a_trial_as_each_task_on_its_own(
    three_tasks, monkeypatch, likelihood
):
    lib, test = three_tasks
    assert len({len(p) for p in lib.task_phases_.values()}) == 2
    for trial in test:
        stacked, single = stacked_and_task_by_task(monkeypatch, lib, trial, likelihood=likelihood)
        assert_same_evidence(stacked, single)
    # the weight of the shape reaches every task alike
    stacked, single = stacked_and_task_by_task(
        monkeypatch, lib, test[0], likelihood="both", shape_weight=3
    )
    assert_same_evidence(stacked, single)
