"""Many trials and tasks on a Dask cluster: the results of one process (motionpatterns.batch)."""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest

from motionpatterns.batch import classify_many, corpus_tasks, learn_many, open_client
from motionpatterns.cli import main
from motionpatterns.errors import InputError
from motionpatterns.io.load import load_any
from motionpatterns.recognize import MotionLibrary, classify
from motionpatterns.recognize.library import load_libraries, merge_libraries
from motionpatterns.recognize.store import weights_summary

pytestmark = pytest.mark.slow

TASKS = ("pick_and_lift", "pick_and_place")


@pytest.fixture(scope="module")
def client():
    """A local cluster of 2 single-threaded worker processes on loopback."""
    with open_client(n_workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def corpus(embedded_dir, tmp_path_factory):
    """One folder of 4 of subject 1's trials per task, and a task whose folder holds no trial."""
    root = tmp_path_factory.mktemp("corpus")
    for task in TASKS:
        (root / task).mkdir()
        for f in sorted(embedded_dir.glob(f"{task}-s1-t0[1-4].nc")):
            shutil.copy(f, root / task / f.name)
    (root / "empty_task").mkdir()
    (root / "empty_task" / "notes.txt").write_text("no trials here")
    return root


@pytest.fixture(scope="module")
def learned(client, corpus, tmp_path_factory):
    out = tmp_path_factory.mktemp("libs") / "tasks"
    outcomes = learn_many(corpus_tasks(corpus), out, client=client, method="fast", random_seed=3)
    return out, outcomes


def test_tasks_learned_on_workers_are_those_of_one_process(learned, corpus):
    out, outcomes = learned
    by = {o.name: o for o in outcomes}
    assert [o.name for o in outcomes] == ["empty_task", *TASKS]  # in the corpus's order
    assert not by["empty_task"].ok and "empty_task" in by["empty_task"].error
    for task in TASKS:
        assert by[task].ok and by[task].result["trials"] == 4
        alone = MotionLibrary(method="fast").fit({task: load_any(corpus / task)}, random_seed=3)
        there = MotionLibrary.load(out / f"{task}.nc")
        for name in ("theta_dir", "traj_task_coef"):
            np.testing.assert_allclose(
                there.model_.posterior[name].values,
                alone.model_.posterior[name].values,
                rtol=1e-10,
                atol=1e-12,
            )
    # the weights of the evidence, chosen on the tasks together and written into every file
    trials = {task: load_any(corpus / task) for task in TASKS}
    want = weights_summary(MotionLibrary.load(out / f"{TASKS[0]}.nc"))
    assert want["chosen"]
    assert want == weights_summary(
        merge_libraries(
            [MotionLibrary(method="fast").fit({t: trials[t]}, random_seed=3) for t in TASKS],
            random_seed=3,
        ).choose_weights(trials, random_seed=3)
    )
    for task in TASKS:
        assert by[task].result["weights"] == json.loads(json.dumps(want))
        assert weights_summary(MotionLibrary.load(out / f"{task}.nc")) == want
    assert weights_summary(load_libraries(out)) == want
    # a task that is already there is refused before anything is fitted
    with pytest.raises(InputError, match="already in this library folder: pick_and_lift"):
        learn_many({"pick_and_lift": [corpus / "pick_and_lift"]}, out, client=client)


def test_trials_classified_on_workers_get_the_beliefs_of_one_process(
    learned, client, embedded_dir, tmp_path
):
    out, _ = learned
    trials = [embedded_dir / f"{task}-s2-t0{k}.nc" for task in TASKS for k in (1, 2)]
    bad = tmp_path / "broken.nc"
    bad.write_bytes(b"not a netCDF file")
    names = [trials[0], bad, *trials[1:]]
    outcomes = classify_many(out, names, client=client, random_seed=5)
    assert [o.name for o in outcomes] == [str(n) for n in names]
    assert not outcomes[1].ok and str(bad) in outcomes[1].error
    lib = load_libraries(out, random_seed=5)
    for path, o in zip(names, outcomes, strict=True):
        if path == bad:
            continue
        here = classify(lib, load_any(path)[0], random_seed=5).to_dict()
        assert o.result["decision"] == here["decision"]
        for a, b in zip(o.result["phases"], here["phases"], strict=True):
            assert a["name"] == b["name"]
            for task in TASKS:
                assert a["beliefs"][task] == pytest.approx(b["beliefs"][task], abs=1e-12)
    # and they tell the tasks apart (learned from 4 trials each, one may be unknown)
    assert set(TASKS) <= {o.result["decision"] for o in outcomes if o.ok}


def test_the_command_line_on_a_running_scheduler(learned, client, embedded_dir, capsys):
    out, _ = learned
    trial = embedded_dir / "pick_and_place-s3-t01.nc"
    address = client.scheduler.address
    args = ["batch", "classify", str(trial), "missing.nc", "--models", str(out), "--json"]
    code = main([*args, "--scheduler", address])
    captured = capsys.readouterr()
    assert code == 2
    docs = [json.loads(line) for line in captured.out.splitlines()]
    assert [d["name"] for d in docs] == [str(trial)] and docs[0]["decision"] == "pick_and_place"
    assert "missing.nc: no such file" in captured.err and "1 of 2 failed" in captured.err


def test_without_the_cluster_extra_the_batch_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if it were not installed
    with pytest.raises(InputError, match=r"pip install 'motionpatterns\[cluster\]'"):
        with open_client(n_workers=1):
            pass


def test_a_corpus_store_is_learned_and_classified_as_its_files(
    learned, client, corpus, embedded_dir, tmp_path
):
    """Packed into one store, the corpus gives the library of its folder, trial by trial."""
    from motionpatterns.batch import pack_corpus
    from motionpatterns.io.store import TrialStore

    store = tmp_path / "corpus.nc"
    ids = pack_corpus(corpus, store)
    assert len(ids) == 4 * len(TASKS)  # the empty task folder adds nothing
    tasks = corpus_tasks(store)
    assert sorted(tasks) == sorted(TASKS) and all(len(v) == 4 for v in tasks.values())
    out = tmp_path / "from_store"
    outcomes = learn_many(tasks, out, client=client, method="fast", random_seed=3)
    assert all(o.ok for o in outcomes), [o.error for o in outcomes]
    folder_out, _ = learned
    for task in TASKS:
        there = MotionLibrary.load(out / f"{task}.nc").model_.posterior
        here = MotionLibrary.load(folder_out / f"{task}.nc").model_.posterior
        for name in ("theta_dir", "traj_task_coef"):
            np.testing.assert_allclose(there[name].values, here[name].values, atol=1e-12)
    # classified from the store: the beliefs of its trials read from their files
    files = [embedded_dir / f"{task}-s2-t01.nc" for task in TASKS]
    test_store = tmp_path / "test.nc"
    from motionpatterns.io.store import write_store

    write_store((load_any(f)[0] for f in files), test_store)
    got = classify_many(folder_out, [test_store], client=client, random_seed=5)
    with TrialStore(test_store) as s:
        assert [o.name for o in got] == [f"{test_store}/{tid}" for tid in s.trial_ids]
    lib = load_libraries(folder_out, random_seed=5)
    for f, o in zip(files, got, strict=True):
        here = classify(lib, load_any(f)[0], random_seed=5).to_dict()
        assert o.ok and o.result["decision"] == here["decision"]
        for a, b in zip(o.result["phases"], here["phases"], strict=True):
            for task in TASKS:
                assert a["beliefs"][task] == pytest.approx(b["beliefs"][task], abs=1e-12)


def test_a_broken_trial_is_named_and_its_task_learned_from_the_others(
    client, embedded_dir, tmp_path, capsys
):
    root = tmp_path / "corpus" / "pick_and_lift"
    root.mkdir(parents=True)
    good = sorted(embedded_dir.glob("pick_and_lift-s1-t0[12].nc"))
    for f in good:
        shutil.copy(f, root / f.name)
    (root / "pick_and_lift-s1-t00.nc").write_bytes(b"not a netCDF file")
    out = tmp_path / "lib"
    argv = ["batch", "learn", str(root.parent), "--out", str(out), "--method", "fast"]
    code = main([*argv, "--scheduler", client.scheduler.address, "--json", "--seed", "1"])
    captured = capsys.readouterr()
    assert code == 2
    docs = [json.loads(line) for line in captured.out.splitlines()]
    assert [(d["name"], d["trials"]) for d in docs] == [("pick_and_lift", 2)]
    assert (out / "pick_and_lift.nc").is_file()
    assert "pick_and_lift-s1-t00.nc" in captured.err and "1 of 2 failed" in captured.err
