"""Several library files classified as one; each task's matching prototype kept in its file."""

from __future__ import annotations

import importlib
import shutil

import arviz as az
import numpy as np
import pytest

from motionpatterns.errors import InputError
from motionpatterns.io.format import hand_position, position_trial
from motionpatterns.model.io import check_trailer
from motionpatterns.recognize import MotionLibrary, classify, match
from motionpatterns.recognize.library import (
    FOLDER_CACHE,
    FOLDER_CACHE_SOURCES,
    library_files,
    load_libraries,
    merge_libraries,
)

library_module = importlib.import_module("motionpatterns.recognize.library")

POSITION_CONFIG = {"segment": {"n_phases": 3}}


def _by_task(trials) -> dict[str, list]:
    out: dict[str, list] = {}
    for t in trials:
        out.setdefault(str(t.attrs["task"]), []).append(t)
    return out


def _as_position(ds):
    pos = np.asarray(hand_position(ds).transpose("time", "axis").values, dtype=float)
    return position_trial(
        ds["time"].values, pos, task=str(ds.attrs["task"]), trial_id=str(ds.attrs["trial_id"])
    )


@pytest.fixture(scope="module")
def files(small_trials, tmp_path_factory):
    """One features-only library file per task, the same tasks learned together."""
    by = _by_task(small_trials)
    tasks = ("pick_and_lift", "pick_and_place")
    folder = tmp_path_factory.mktemp("libs")
    for task in tasks:
        lib = MotionLibrary(trajectory=False, method="fast").fit({task: by[task]}, random_seed=0)
        lib.save(folder / f"{task}.nc")
    joint = MotionLibrary(trajectory=False, method="fast").fit(
        {t: by[t] for t in tasks}, random_seed=0
    )
    return folder, joint


def test_merged_files_classify_as_one_library(files, small_trials):
    folder, joint = files
    merged = load_libraries(folder)
    assert merged.tasks == joint.tasks and merged.phases_ == joint.phases_
    assert merged.task_phases_ == joint.task_phases_
    assert set(merged.prototypes_) == set(joint.tasks)
    for trial in small_trials:
        # different draws of the same posterior: compare with all 1000 of them
        a, b = classify(merged, trial, max_draws=None), classify(joint, trial, max_draws=None)
        np.testing.assert_allclose(a.beliefs.values, b.beliefs.values, atol=0.02)


def test_one_file_loads_as_itself(files):
    folder, _ = files
    lib = load_libraries(folder / "pick_and_lift.nc")
    assert lib.tasks == ["pick_and_lift"]


def test_same_phases_concatenate_the_posteriors(small_trials):
    by = _by_task(_as_position(t) for t in small_trials)
    tasks = ("pick_and_place", "push_and_slide")
    libs = [
        MotionLibrary(POSITION_CONFIG, trajectory=False, method="fast").fit(
            {t: by[t]}, random_seed=0
        )
        for t in tasks
    ]
    merged = merge_libraries(libs)
    post = merged.model_.posterior
    for lib, task in zip(libs, tasks, strict=True):  # each task keeps its own draws
        own = lib.model_.posterior["theta_dir"].sel(task=task)
        np.testing.assert_array_equal(post["theta_dir"].sel(task=task).values, own.values)
    joint = MotionLibrary(POSITION_CONFIG, trajectory=False, method="fast").fit(
        {t: by[t] for t in tasks}, random_seed=0
    )
    reverse = merge_libraries(libs[::-1])
    for trial in by["pick_and_place"] + by["push_and_slide"]:
        # different draws of the same posterior: compare with all 1000 of them
        a, b = classify(merged, trial, max_draws=None), classify(joint, trial, max_draws=None)
        np.testing.assert_allclose(a.final.values, b.final.values, atol=0.05)
        # beliefs do not depend on the order of the files
        r = classify(reverse, trial, max_draws=None)
        np.testing.assert_allclose(
            r.final.sel(task=list(tasks)).values, a.final.sel(task=list(tasks)).values, atol=1e-12
        )


def test_different_draw_counts_are_subsampled(small_trials):
    by = _by_task(_as_position(t) for t in small_trials)
    big = MotionLibrary(POSITION_CONFIG, trajectory=False, method="fast")
    big.fit({"pick_and_lift": by["pick_and_lift"]}, 0)
    small = MotionLibrary(POSITION_CONFIG, trajectory=False, method="fast")
    small.fit({"pick_and_place": by["pick_and_place"]}, 1)
    post = small.model_.posterior.isel(draw=slice(0, 300))
    old = small.model_.idata
    small.model_._idata = az.InferenceData(
        posterior=post, observed_data=old.observed_data, constant_data=old.constant_data
    )
    one = merge_libraries([big, small], random_seed=3)
    two = merge_libraries([big, small], random_seed=3)
    assert one.model_.posterior.sizes["draw"] == 300
    assert one.model_.posterior.sizes["chain"] == 1
    np.testing.assert_array_equal(
        one.model_.posterior["theta_dir"].values, two.model_.posterior["theta_dir"].values
    )
    kept = one.model_.posterior["theta_dir"].sel(task="pick_and_place").values
    np.testing.assert_array_equal(kept, post["theta_dir"].sel(task="pick_and_place").values)


def test_merge_refuses_settings_that_differ_and_repeated_tasks(small_trials):
    by = _by_task(small_trials)
    a = MotionLibrary(trajectory=False, method="fast").fit(
        {"pick_and_lift": by["pick_and_lift"]}, 0
    )
    b = MotionLibrary({"features": {"step": 0.5}}, trajectory=False, method="fast")
    b.fit({"pick_and_place": by["pick_and_place"]}, 0)
    with pytest.raises(InputError, match=r"features\.step") as e:
        merge_libraries([a, b], names=["a.nc", "b.nc"])
    assert "b.nc" in str(e.value)
    with pytest.raises(InputError, match=r"pick_and_lift.*a\.nc"):
        merge_libraries([a, a], names=["a.nc", "c.nc"])
    with pytest.raises(InputError):
        merge_libraries([])


def test_load_libraries_bad_paths(tmp_path):
    with pytest.raises(InputError, match="no library files"):
        load_libraries(tmp_path)
    with pytest.raises(InputError, match="no such"):
        load_libraries(tmp_path / "missing.nc")


def test_prototype_is_stored_with_the_library(files, small_trials, tmp_path):
    folder, joint = files
    lib = MotionLibrary.load(folder / "pick_and_lift.nc")
    assert lib.resolve_task() == "pick_and_lift"
    stored = lib.prototype()
    fresh = MotionLibrary(trajectory=False, method="fast").fit(
        {"pick_and_lift": _by_task(small_trials)["pick_and_lift"]}, random_seed=0
    )
    trial = small_trials[0]
    assert match(stored, trial).probability == match(fresh.prototype(), trial).probability
    np.testing.assert_array_equal(stored.position, fresh.prototype().position)
    with pytest.raises(InputError, match="several tasks"):
        joint.prototype()
    with pytest.raises(InputError, match="unknown task"):
        joint.prototype("juggling")


def test_edited_prototype_is_refused(files, tmp_path, monkeypatch):
    from motionpatterns.errors import ModelFileError

    folder, _ = files
    lib = MotionLibrary.load(folder / "pick_and_lift.nc")
    meta = lib._meta()
    meta["prototypes"]["pick_and_lift"]["ntime"] = ["x"]
    monkeypatch.setattr(lib, "_meta", lambda: meta)
    lib.save(tmp_path / "bad.nc")  # settings that verify, with a malformed prototype
    with pytest.raises(ModelFileError, match=r"prototype\.ntime"):
        MotionLibrary.load(tmp_path / "bad.nc")


# -- a folder read again: its merged copy -----------------------------------------------


@pytest.fixture(scope="module")
def position_files(small_trials, tmp_path_factory):
    """One position-only library file per task, with trajectories (the shape evidence)."""
    by = _by_task(_as_position(t) for t in small_trials)
    folder = tmp_path_factory.mktemp("position-libs")
    for seed, task in enumerate(sorted(by)):
        lib = MotionLibrary(POSITION_CONFIG, method="fast").fit({task: by[task]}, random_seed=seed)
        lib.save(folder / f"{task}.nc")
    return folder, by


def _copy(folder, tmp_path):
    out = tmp_path / "tasks"
    out.mkdir()
    for f in library_files(folder):
        shutil.copy(f, out / f.name)
    return out


def _beliefs(lib, trials):
    return np.stack([classify(lib, t).beliefs.values for t in trials])


def test_a_folder_is_read_again_as_its_merged_copy(position_files, tmp_path, monkeypatch):
    folder, by = position_files
    tasks = _copy(folder, tmp_path)
    trials = [ts[-1] for ts in by.values()]
    first = load_libraries(tasks)
    assert (tasks / FOLDER_CACHE).is_file() and (tasks / FOLDER_CACHE_SOURCES).is_file()
    assert library_files(tasks) == sorted(tasks.glob("[!.]*.nc"))  # the copy is no library

    def no_merge(*args, **kwargs):
        raise AssertionError("merged again")

    monkeypatch.setattr(library_module, "merge_libraries", no_merge)
    again = load_libraries(tasks)
    assert again.tasks == first.tasks and again.task_phases_ == first.task_phases_
    np.testing.assert_allclose(_beliefs(again, trials), _beliefs(first, trials), atol=1e-12)
    for t in trials:
        a, b = classify(again, t, partial=True), classify(first, t, partial=True)
        np.testing.assert_allclose(a.beliefs.values, b.beliefs.values, atol=1e-12)
    # another seed is another merge
    with pytest.raises(AssertionError, match="merged again"):
        load_libraries(tasks, random_seed=1)


def test_the_merged_copy_follows_the_files(position_files, tmp_path):
    folder, _ = position_files
    tasks = _copy(folder, tmp_path)
    everything = load_libraries(tasks).tasks
    gone = tasks / f"{everything[0]}.nc"
    kept = gone.read_bytes()
    gone.unlink()
    assert load_libraries(tasks).tasks == everything[1:]
    gone.write_bytes(kept)
    assert load_libraries(tasks).tasks == everything
    # a damaged copy is not used: the files are merged again and the copy rewritten
    cache = tasks / FOLDER_CACHE
    data = bytearray(cache.read_bytes())
    data[len(data) // 2] ^= 0xFF
    cache.write_bytes(bytes(data))
    assert load_libraries(tasks).tasks == everything
    check_trailer(cache)


def test_a_folder_that_cannot_be_written_is_still_read(position_files, tmp_path, monkeypatch):
    folder, _ = position_files
    tasks = _copy(folder, tmp_path)

    def refuse(self, path):
        raise PermissionError(13, "read-only", str(path))

    monkeypatch.setattr(MotionLibrary, "save", refuse)
    lib = load_libraries(tasks)
    assert len(lib.tasks) == len(library_files(tasks)) and not (tasks / FOLDER_CACHE).exists()
