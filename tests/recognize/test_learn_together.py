"""Learning tasks together into a library file, from the API and from ``learn CORPUS/``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapes_synthetic import demonstrations

from motionpatterns.cli import EXIT_BAD_INPUT, EXIT_OK, main
from motionpatterns.errors import InputError
from motionpatterns.io import write_position_csv
from motionpatterns.io.load import load_any
from motionpatterns.recognize import MotionLibrary, classify
from motionpatterns.recognize.library import merge_libraries
from motionpatterns.recognize.store import learn_tasks, weights_summary

KINDS = ("arc", "line", "zigzag")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """A corpus folder: one folder of position CSVs per shape, 5 trials each."""
    root = tmp_path_factory.mktemp("corpus") / "shapes"
    rng = np.random.default_rng(17)
    for kind in KINDS:
        (root / kind).mkdir(parents=True)
        for k, trial in enumerate(demonstrations(kind, rng, 5)):
            write_position_csv(trial, root / kind / f"{kind}-{k}.csv")
    return root


def _learn(*args) -> list[str]:
    return ["learn", "--method", "fast", *map(str, args)]


def test_tasks_learned_together_have_their_weights_chosen(corpus, tmp_path, capsys):
    out = tmp_path / "lib.nc"
    assert main(_learn(corpus, "--out", out, "--json")) == EXIT_OK
    summary = json.loads(capsys.readouterr().out)
    assert summary["tasks"] == list(KINDS)
    assert summary["trials"] == {k: 5 for k in KINDS}
    lib = MotionLibrary.load(out)
    # chosen on held-out trials: complete trials' weights and trials in progress' tables
    assert lib.feature_weight_choice_["trials"] > 0
    assert lib.feature_weight_choice_["partial"]["reads"] > 0
    assert isinstance(lib.partial_temper_, dict)
    assert isinstance(lib.partial_feature_weight_, dict)
    assert summary["weights"] == json.loads(json.dumps(weights_summary(lib)))
    assert summary["weights"]["chosen"]
    # and the alignment, said in the output and by relevance
    assert summary["alignment"] == json.loads(json.dumps(lib.alignment_choice_))
    assert set(summary["alignment"]["scores"]) == {"phases", "time"}
    assert main(["relevance", "--model", str(out)]) == EXIT_OK
    assert "alignment: " in capsys.readouterr().out
    # the same tasks learned one by one into one file keep the first task's (unchosen) weights
    one = tmp_path / "one.nc"
    for kind in KINDS:
        assert main(_learn(corpus / kind, "--task", kind, "--out", one)) == EXIT_OK
    err = capsys.readouterr().err
    assert err.count("joins the library at the weights of the evidence already there") == 2
    assert not weights_summary(MotionLibrary.load(one))["chosen"]
    assert main(["relevance", "--model", str(one)]) == EXIT_OK
    shown = capsys.readouterr().out
    assert "not chosen on data" in shown
    # each task learned alone is aligned phase by phase (no choice without other tasks)
    assert "alignment: phase by phase onto the mean phase bounds" in shown
    assert "chosen on" not in shown.split("alignment: ")[1].splitlines()[0]


def test_tasks_learned_apart_and_joined_choose_the_weights_of_tasks_learned_together(corpus):
    trials = {k: load_any(corpus / k) for k in KINDS}
    together = MotionLibrary(method="fast").fit(trials, random_seed=2)
    apart = [MotionLibrary(method="fast").fit({k: trials[k]}, random_seed=2) for k in KINDS]
    joined = merge_libraries(apart)
    assert not weights_summary(joined)["chosen"]
    posterior = joined.model_.posterior["traj_task_coef"].values.copy()
    assert joined.choose_weights(trials, random_seed=2) is joined
    # chosen on as many held-out trials and reads as learning the tasks together chooses on
    got, want = weights_summary(joined), weights_summary(together)
    assert got["chosen"]
    assert isinstance(joined.partial_temper_, dict)
    assert isinstance(joined.partial_feature_weight_, dict)
    for key in ("trials",):
        assert joined.feature_weight_choice_[key] == together.feature_weight_choice_[key]
    assert (
        joined.feature_weight_choice_["partial"]["reads"]
        == together.feature_weight_choice_["partial"]["reads"]
    )
    # the posteriors of the fast method are each task's own, the shared hyperparameters
    # estimated apart: the complete trials' pair is the same here
    assert (got["feature_weight"], got["shape_temper"]) == (
        want["feature_weight"],
        want["shape_temper"],
    )
    np.testing.assert_array_equal(joined.model_.posterior["traj_task_coef"].values, posterior)
    # the trials must be those of the library's tasks
    with pytest.raises(InputError, match="without trials: zigzag"):
        joined.choose_weights({k: trials[k] for k in KINDS[:2]})
    with pytest.raises(InputError, match="not in the library: circle"):
        joined.choose_weights({**trials, "circle": trials["arc"]})


def test_tasks_learned_together_into_a_folder_join_its_files(corpus, tmp_path, capsys):
    folder = tmp_path / "models"
    assert main(_learn(corpus / "arc", "--task", "arc", "--out", f"{folder}/", "-q")) == EXIT_OK
    # a corpus whose task the folder already holds is refused before fitting
    assert main(_learn(corpus, "--out", folder)) == EXIT_BAD_INPUT
    assert "task 'arc' is already in this library" in capsys.readouterr().err
    rest = tmp_path / "rest"
    rest.mkdir()
    for kind in ("line", "zigzag"):
        (rest / kind).symlink_to(corpus / kind, target_is_directory=True)
    assert main(_learn(rest, "--out", folder, "--json")) == EXIT_OK
    summary = json.loads(capsys.readouterr().out)
    assert summary["model"] == str(folder / "rest.nc")
    assert summary["library_tasks"] == ["arc", "line", "zigzag"]


def test_learning_together_refuses_an_existing_file_or_a_single_task(corpus, tmp_path, capsys):
    out = tmp_path / "lib.nc"
    out.write_bytes(b"")
    assert main(_learn(corpus, "--out", out)) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert str(out) in err and "go into a new library file; this one exists" in err
    trials = {"arc": demonstrations("arc", np.random.default_rng(1), 3)}
    with pytest.raises(InputError, match="needs two tasks or more"):
        learn_tasks(trials, tmp_path / "x.nc", method="fast")
    assert main(_learn(corpus / "arc", "--out", tmp_path / "y.nc")) == EXIT_BAD_INPUT
    assert "needs two tasks or more" in capsys.readouterr().err  # the folder of one task
    assert not (tmp_path / "x.nc").exists() and not (tmp_path / "y.nc").exists()


def test_trials_that_name_their_task_are_learned_together(embedded_dir, tmp_path, capsys):
    from motionpatterns.io import load_any

    files = sorted(embedded_dir.glob("pick_and_lift-s1-*.nc"))[:4]
    files += sorted(embedded_dir.glob("push_and_slide-s1-*.nc"))[:4]
    out = tmp_path / "lib.nc"
    assert main(_learn(*files, "--out", out, "--json")) == EXIT_OK
    summary = json.loads(capsys.readouterr().out)
    assert summary["trials"] == {"pick_and_lift": 4, "push_and_slide": 4}
    assert MotionLibrary.load(out).tasks == ["pick_and_lift", "push_and_slide"]
    # a trial that names no task cannot be placed
    unnamed = load_any(files[0])[0]
    unnamed.attrs["task"] = ""
    unnamed.to_netcdf(tmp_path / "unnamed.nc")
    assert main(_learn(tmp_path / "unnamed.nc", *files[1:], "--out", tmp_path / "z.nc")) == (
        EXIT_BAD_INPUT
    )
    err = capsys.readouterr().err
    assert "unnamed.nc" in err and "a trial without a task" in err
    assert not (tmp_path / "z.nc").exists()


def _speed_warped(kind: str, rng, count: int, start: int = 0) -> list:
    """Trials of a shape drawn at speeds that differ from trial to trial (a power of the
    time: slow then fast, or fast then slow), so that their phases fall at other times."""
    from shapes_synthetic import demonstration

    from motionpatterns.io.format import position_trial

    out = []
    for k in range(count):
        xy, t = demonstration(kind, rng)
        u = np.linspace(0.0, 1.0, t.size) ** rng.uniform(0.5, 2.0)
        xy = np.stack([np.interp(u, np.linspace(0, 1, t.size), xy[:, a]) for a in range(2)], -1)
        out.append(position_trial(t, xy, task=kind, trial_id=f"{kind}-{start + k}", units="mm"))
    return out


def test_position_only_tasks_learned_together_choose_their_alignment_on_held_out_trials(
    tmp_path,
):
    rng = np.random.default_rng(5)
    trials = {kind: _speed_warped(kind, rng, 6) for kind in KINDS}
    lib = MotionLibrary(method="fast").fit(trials, random_seed=0)
    choice = lib.alignment_choice_
    assert choice is not None and set(choice["scores"]) == {"phases", "time"}
    assert choice["trials"] == 18 and choice["method"] == "fast"
    # trials whose phases fall at other times are best predicted registered phase by phase
    assert choice["reference"] == "phases"
    assert choice["scores"]["phases"] > choice["scores"]["time"]
    assert lib.task_align_ == dict.fromkeys(KINDS, "phases")
    for reference in ("phases", "time"):
        # each score is that of the library learned with the alignment set
        alone = MotionLibrary(config={"align": {"reference": reference}}, method="fast")
        alone.fit(trials, random_seed=0)
        assert alone.alignment_choice_ is None
        assert alone.task_align_ == dict.fromkeys(KINDS, reference)
        assert alone.feature_weight_choice_["score"] == pytest.approx(choice["scores"][reference])
        if reference == "phases":  # the chosen fit is the one kept
            np.testing.assert_array_equal(
                alone.model_.posterior["traj_task_coef"].values,
                lib.model_.posterior["traj_task_coef"].values,
            )
            assert alone.partial_temper_ == lib.partial_temper_
    back = MotionLibrary.load(lib.save(tmp_path / "lib.nc"))
    assert back.alignment_choice_ == choice and back.task_align_ == lib.task_align_
    assert "chosen on 18 held-out training trials" in back.describe_alignment()
    # a task added later is aligned as the library chose
    back.add_task("arc2", _speed_warped("arc", rng, 4, start=10), random_seed=0)
    assert back.task_align_["arc2"] == "phases"
    # new trials drawn at other speeds are recognised
    new = {kind: _speed_warped(kind, rng, 3, start=20) for kind in KINDS}
    for kind, ts in new.items():
        for trial in ts:
            assert classify(lib, trial).final.idxmax("task").item() == kind
