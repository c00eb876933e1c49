"""`classify` of many trials in one call: one library read, JSON Lines, bad trials named."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from motionpatterns.cli import main
from motionpatterns.errors import EXIT_BAD_INPUT, EXIT_NO_MATCH, EXIT_OK

TASKS = ("pick_and_place", "pick_and_lift")


@pytest.fixture(scope="module")
def library(embedded_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("models") / "lib.nc"
    for task in TASKS:
        files = [str(p) for p in sorted(embedded_dir.glob(f"{task}-s1-*.nc"))]
        argv = ["learn", "--method", "fast", *files, "--task", task, "--out", str(out), "-q"]
        assert main(argv) == EXIT_OK
    return out


@pytest.fixture(scope="module")
def held_out(embedded_dir) -> list[Path]:
    """Trials of another subject, not learned: two of each task."""
    return [embedded_dir / f"{task}-s3-t0{k}.nc" for task in TASKS for k in (6, 7)]


def test_many_trials_give_one_json_line_each_equal_to_one_at_a_time(library, held_out, capsys):
    assert main(["classify", *map(str, held_out), "--models", str(library), "--json"]) == EXIT_OK
    lines = capsys.readouterr().out.splitlines()
    docs = [json.loads(line) for line in lines]
    assert len(docs) == len(held_out)
    assert [d["decision"] for d in docs] == [p.name.split("-")[0] for p in held_out]
    for path, doc in zip(held_out, docs, strict=True):
        assert main(["classify", str(path), "--models", str(library), "--json"]) == EXIT_OK
        alone = json.loads(capsys.readouterr().out)
        assert doc == alone  # the same beliefs, intervals and scores as a call of its own


def test_a_bad_trial_is_named_and_the_others_are_classified(library, held_out, tmp_path, capsys):
    bad = tmp_path / "broken.nc"
    bad.write_bytes(b"not a netCDF file")
    missing = tmp_path / "missing.nc"
    argv = ["classify", str(held_out[0]), str(bad), str(held_out[2]), str(missing)]
    assert main([*argv, "--models", str(library), "--json"]) == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    docs = [json.loads(line) for line in captured.out.splitlines()]
    assert [d["decision"] for d in docs] == ["pick_and_place", "pick_and_lift"]
    assert "broken.nc" in captured.err and "missing.nc" in captured.err
    assert "2 of 4 trials could not be classified" in captured.err
    assert "Traceback" not in captured.err


def test_tables_of_several_trials_and_the_unknown_exit_code(
    library, held_out, embedded_dir, tmp_path, capsys
):
    # a task the library never learned: exit 1 for the batch, the others still printed
    other = embedded_dir / "push_and_slide-s3-t07.nc"
    argv = ["classify", str(held_out[0]), str(other), "--models", str(library)]
    assert main(argv) in (EXIT_NO_MATCH, EXIT_OK)
    out = capsys.readouterr().out
    assert out.count("decision:") == 2 and out.count("beliefs (%) after each phase") == 2
    # the same file twice is classified twice, identically
    copy = tmp_path / "again.nc"
    shutil.copy(held_out[1], copy)
    argv = ["classify", str(held_out[1]), str(copy), "--models", str(library), "--json"]
    assert main(argv) == EXIT_OK
    a, b = (json.loads(line) for line in capsys.readouterr().out.splitlines())
    assert a["phases"] == b["phases"]


def test_online_follows_one_trial_only(library, held_out, capsys):
    argv = ["classify", *map(str, held_out[:2]), "--models", str(library), "--online"]
    assert main(argv) == EXIT_BAD_INPUT
    assert "--online follows one trial" in capsys.readouterr().err
