"""The ``motionpatterns`` command: every command runs, exit codes, one-line errors."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from motionpatterns import dims
from motionpatterns.cli import EXIT_BAD_INPUT, EXIT_NO_MATCH, EXIT_OK, build_parser, main
from motionpatterns.io import load_any, write_position_csv

COMMANDS = [
    "simulate",
    "info",
    "segment",
    "features",
    "learn",
    "relevance",
    "classify",
    "match",
    "generalize",
    "report",
    "demo",
]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as e:
        main([command, "--help"])
    assert e.value.code == 0
    assert "usage: motionpatterns" in capsys.readouterr().out


def test_parser_knows_every_command():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(COMMANDS) <= set(sub.choices)


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    argv = ["simulate", "--out", str(out), "--tasks", "pick_and_lift", "push_and_slide"]
    assert main([*argv, "--subjects", "1", "--trials", "2", "--seed", "3", "-q"]) == EXIT_OK
    return out


def test_simulate_writes_one_netcdf_per_trial(simulated):
    files = sorted(simulated.glob("*.nc"))
    assert [f.name for f in files] == [
        "pick_and_lift-s1-t01.nc",
        "pick_and_lift-s1-t02.nc",
        "push_and_slide-s1-t01.nc",
        "push_and_slide-s1-t02.nc",
    ]


def test_simulate_csv_writes_session_folders_that_load(tmp_path):
    argv = ["simulate", "--out", str(tmp_path), "--tasks", "pick_and_place", "--format", "csv"]
    assert main([*argv, "--subjects", "1", "--trials", "1", "-q"]) == EXIT_OK
    folder = tmp_path / "pick_and_place-s1-t01"
    assert sorted(p.name for p in folder.iterdir()) == [
        "fingers.csv",
        "glove.csv",
        "object.csv",
        "session.json",
        "tactile.csv",
    ]
    (ds,) = load_any(folder)
    assert ds.attrs["task"] == "pick_and_place"


def test_simulate_is_deterministic(simulated, tmp_path):
    argv = ["simulate", "--out", str(tmp_path), "--tasks", "pick_and_lift", "push_and_slide"]
    assert main([*argv, "--subjects", "1", "--trials", "2", "--seed", "3", "-q"]) == EXIT_OK
    for f in simulated.glob("*.nc"):
        assert (tmp_path / f.name).read_bytes() == f.read_bytes()


def test_info_json_lists_trials_and_true_phases(simulated, capsys):
    assert main(["info", str(simulated), "--json"]) == EXIT_OK
    info = json.loads(capsys.readouterr().out)
    assert info["n_trials"] == 4
    assert info["tasks"] == {"pick_and_lift": 2, "push_and_slide": 2}
    assert info["sensors"] == ["fingers", "object", "tactile", "glove"]
    assert info["native_rates_hz"]["fingers"] == pytest.approx(240, rel=0.01)
    assert info["native_rates_hz"]["glove"] == pytest.approx(90, rel=0.01)
    trial = info["trials"][0]
    names = [p["name"] for p in trial["phases_true"]]
    assert names == ["reach", "load", "lift", "hold", "release", "return"]
    assert trial["phases_true"][-1]["end"] == pytest.approx(trial["duration_s"], abs=0.05)


def test_info_text(simulated, capsys):
    assert main(["info", str(simulated)]) == EXIT_OK
    out = capsys.readouterr().out
    assert "4 trials" in out and "pick_and_lift (2)" in out


def test_segment_json_matches_the_truth(simulated, capsys):
    path = simulated / "pick_and_lift-s1-t01.nc"
    assert main(["segment", str(path), "--json"]) == EXIT_OK
    phases = json.loads(capsys.readouterr().out)
    (ds,) = load_any(path)
    true_start = dict(zip(ds[dims.PHASE].values, ds[dims.PHASE_START_TRUE].values, strict=True))
    assert [p["name"] for p in phases] == list(true_start)
    for p in phases:
        assert p["start"] == pytest.approx(true_start[p["name"]], abs=0.08)


def test_features_json_counts_per_phase(simulated, capsys):
    path = simulated / "pick_and_lift-s1-t01.nc"
    assert main(["features", str(path), "--json"]) == EXIT_OK
    out = json.loads(capsys.readouterr().out)
    assert list(out["phases"]) == ["reach", "load", "lift", "hold", "release", "return"]
    lift = out["phases"]["lift"]["direction"]
    assert max(lift, key=lift.get) == "up"  # a lift is mostly vertical
    assert set(out["phases"]["hold"]["orientation"]) <= {"top", "intermediate", "side"}


def test_position_only_csv_goes_through_segment_and_features(simulated, tmp_path, capsys):
    (ds,) = load_any(simulated / "push_and_slide-s1-t01.nc")
    csv = write_position_csv(ds, tmp_path / "demo.csv")
    assert csv.read_text().splitlines()[0] == "time,x,y,z"
    assert main(["segment", str(csv), "--json", "--phases", "4"]) == EXIT_OK
    phases = json.loads(capsys.readouterr().out)
    assert len(phases) == 4
    assert main(["features", str(csv), "--json", "--phases", "4"]) == EXIT_OK
    out = json.loads(capsys.readouterr().out)
    assert len(out["phases"]) == 4
    assert all("orientation" not in v for v in out["phases"].values())


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["info", "{tmp}/missing.nc"], "missing.nc"),
        (["segment", "{tmp}/bad.csv"], "bad.csv"),
        (["segment", "{sim}/pick_and_lift-s1-t01.nc", "--grammar", "nonsense"], "grammar"),
        (["simulate", "--out", "{tmp}/o", "--tasks", "juggling"], "juggling"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, needle, simulated, tmp_path, capsys):
    (tmp_path / "bad.csv").write_text("time,x,y\n0.0,1.0,2.0\n0.1,oops,2.0\n")
    argv = [a.format(tmp=tmp_path, sim=simulated) for a in argv]
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not (tmp_path / "o").exists()


def test_no_traceback_from_the_installed_command(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,x,y\n0.0,1.0,2.0\n0.1,oops,2.0\n")
    exe = Path(sys.executable).with_name("motionpatterns")
    proc = subprocess.run([str(exe), "segment", str(bad)], capture_output=True, text=True)
    assert proc.returncode == EXIT_BAD_INPUT
    assert "Traceback" not in proc.stderr
    assert "bad.csv:3" in proc.stderr and "'x'" in proc.stderr


@pytest.fixture(scope="module")
def library(embedded_dir, tmp_path_factory, learn_args) -> Path:
    out = tmp_path_factory.mktemp("models") / "lib.nc"
    for task in ("pick_and_place", "pick_and_lift"):
        files = [str(p) for p in sorted(embedded_dir.glob(f"{task}-s1-*.nc"))]
        assert main(learn_args(files, task, out, "-q")) == EXIT_OK
    return out


def test_learn_adds_tasks_to_one_library(library, embedded_dir, capsys, learn_args):
    files = [str(p) for p in sorted(embedded_dir.glob("push_and_slide-s1-*.nc"))[:4]]
    out = library.parent / "three.nc"
    out.write_bytes(library.read_bytes())
    assert main(learn_args(files, "push_and_slide", out, "--json")) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["tasks"] == ["pick_and_place", "pick_and_lift", "push_and_slide"]
    assert info["phases"] == ["reach", "load", "slide", "release", "return"]


def test_relevance_json(library, capsys):
    assert main(["relevance", "--model", str(library), "--json"]) == EXIT_OK
    rows = json.loads(capsys.readouterr().out)
    lift_up = [r for r in rows if r["phase"] == "lift" and r["feature"] == "up"]
    assert lift_up and all(r["relevant"] for r in lift_up)
    assert all(0.0 <= r["prob_relevant"] <= 1.0 for r in rows)


def test_classify_json_beliefs_per_phase(library, embedded_dir, capsys):
    trial = embedded_dir / "pick_and_place-s3-t07.nc"
    assert main(["classify", str(trial), "--model", str(library), "--json"]) == EXIT_OK
    out = json.loads(capsys.readouterr().out)
    assert out["decision"] == "pick_and_place"
    for row in out["phases"]:
        assert sum(row["beliefs"].values()) == pytest.approx(1.0)
        for task, (lo, hi) in row["interval"].items():
            assert lo <= row["beliefs"][task] <= hi


def test_generalize_writes_a_position_csv(library, tmp_path, capsys):
    out = tmp_path / "g.csv"
    argv = ["generalize", "--model", str(library), "--task", "pick_and_lift", "--out", str(out)]
    assert main(argv) == EXIT_OK
    (curve,) = load_any(out)
    assert curve[dims.POSITION].sizes == {"time": 101, "axis": 3}
    capsys.readouterr()
    assert main([*argv[:-2], "--json"]) == EXIT_OK
    doc = json.loads(capsys.readouterr().out)
    assert doc["mode"] == 0 and doc["n_modes"] == 1
    assert main([*argv, "--mode", "1"]) == EXIT_BAD_INPUT  # a single-mode task


def test_match_exit_codes(embedded_dir, capsys):
    proto = [str(p) for p in sorted(embedded_dir.glob("pick_and_lift-*-t0[1-2].nc"))]
    same = str(embedded_dir / "pick_and_lift-s2-t05.nc")
    other = str(embedded_dir / "push_and_slide-s2-t05.nc")
    assert main(["match", same, "--prototype", *proto, "--json"]) == EXIT_OK
    assert json.loads(capsys.readouterr().out)["matched"] is True
    assert main(["match", other, "--prototype", *proto]) == 1


def test_bad_model_file_is_exit_2(tmp_path, embedded_dir, capsys):
    bad = tmp_path / "bad.nc"
    bad.write_bytes(b"not a model")
    trial = str(embedded_dir / "pick_and_place-s1-t01.nc")
    assert main(["classify", trial, "--model", str(bad)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.nc" in err


def test_report_writes_markdown_html_and_figures(library, tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", "--models", str(library.parent), "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    text = (out / "report.md").read_text()
    assert info["report"] == str(out / "report.md")
    assert "pick_and_lift" in text and "| lift | dir | up |" in text
    figures = sorted((out / "figures").iterdir())
    for name in figures:
        assert f"figures/{name.name}" in text
        assert name.read_bytes()[:4] == b"\x89PNG"
    # the HTML page stands alone: figures embedded, tables as tables, nothing fetched
    page = (out / "report.html").read_text()
    assert info["html"] == str(out / "report.html")
    assert page.count('src="data:image/png;base64,') == len(figures)
    # (outside the embedded images, whose base64 text may spell anything)
    bare = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page)
    assert "figures/" not in bare and "http" not in bare
    assert "<table>" in page and "<td>up</td>" in page and "<h3>pick_and_lift</h3>" in page


# -- library files and folders ----------------------------------------------------


def _files(embedded_dir: Path, pattern: str) -> list[str]:
    return [str(p) for p in sorted(embedded_dir.glob(pattern))]


@pytest.fixture(scope="module")
def library_dir(embedded_dir, tmp_path_factory, learn_args) -> Path:
    """A library folder: one features-only file per task, learned through `--out DIR/`."""
    out = tmp_path_factory.mktemp("libdir") / "models"
    for task in ("pick_and_place", "pick_and_lift"):
        files = _files(embedded_dir, f"{task}-s1-t0[1-5].nc")
        assert main(learn_args(files, task, f"{out}/", "--no-trajectory", "-q")) == EXIT_OK
    return out


def test_learn_into_a_folder_writes_one_file_per_task(library_dir):
    assert sorted(p.name for p in library_dir.glob("*.nc")) == [
        "pick_and_lift.nc",
        "pick_and_place.nc",
    ]


def test_learn_refuses_a_task_already_in_the_target(
    library_dir, library, embedded_dir, capsys, learn_args
):
    files = _files(embedded_dir, "pick_and_lift-s2-t0[1-3].nc")
    for out in (str(library_dir), str(library)):  # a folder (no trailing /) and a file
        before = {p: p.stat().st_mtime_ns for p in Path(out).parent.rglob("*.nc")}
        assert main(learn_args(files, "pick_and_lift", out)) == EXIT_BAD_INPUT
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "pick_and_lift" in err and "already" in err
        assert {p: p.stat().st_mtime_ns for p in Path(out).parent.rglob("*.nc")} == before


def test_learn_refuses_a_file_that_cannot_join_the_folder(
    library_dir, embedded_dir, capsys, learn_args
):
    files = _files(embedded_dir, "push_and_slide-s1-t0[1-3].nc")
    argv = learn_args(files, "push_and_slide", library_dir)
    assert main(argv) == EXIT_BAD_INPUT  # with a trajectory, unlike the folder's files
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "trajectory" in err
    assert not (library_dir / "push_and_slide.nc").exists()


def test_learn_needs_a_nc_file_or_a_folder(embedded_dir, tmp_path, capsys, learn_args):
    files = _files(embedded_dir, "pick_and_lift-s1-t0[1-2].nc")
    assert main(learn_args(files, "x", tmp_path / "lib.txt")) == EXIT_BAD_INPUT
    assert ".nc" in capsys.readouterr().err
    assert not (tmp_path / "lib.txt").exists()


def test_classify_a_folder_json_format(library_dir, embedded_dir, capsys):
    trial = str(embedded_dir / "pick_and_place-s3-t07.nc")
    assert main(["classify", trial, "--models", str(library_dir), "--json"]) == EXIT_OK
    out = json.loads(capsys.readouterr().out)
    assert {"tasks", "phases", "decision"} <= set(out)
    assert sorted(out["tasks"]) == ["pick_and_lift", "pick_and_place"]
    assert out["decision"] == "pick_and_place"
    assert out["trial_id"] == "pick_and_place-s3-t07"
    assert len(out["phases"]) == 6
    for row in out["phases"]:
        assert set(row) >= {"name", "beliefs", "interval"}
        assert set(row["beliefs"]) == set(out["tasks"]) == set(row["interval"])
        assert sum(row["beliefs"].values()) == pytest.approx(1.0)
        for task, (lo, hi) in row["interval"].items():
            assert 0.0 <= lo <= row["beliefs"][task] <= hi <= 1.0


def test_classify_table_has_intervals_and_a_decision(library_dir, embedded_dir, capsys):
    trial = str(embedded_dir / "pick_and_lift-s3-t07.nc")
    assert main(["classify", trial, "--model", str(library_dir)]) == EXIT_OK  # old spelling
    out = capsys.readouterr().out
    assert "credible interval" in out and "[" in out and "phase" in out
    assert out.strip().splitlines()[-1] == "decision: pick_and_lift"


def test_classify_online_ends_at_the_batch_result(library_dir, embedded_dir, capsys):
    trial = str(embedded_dir / "pick_and_place-s2-t07.nc")
    argv = ["classify", trial, "--models", str(library_dir), "--json"]
    code = main(argv)  # a trial of a new subject: the decision may be "unknown" (exit 1)
    batch = json.loads(capsys.readouterr().out)
    assert code == (EXIT_NO_MATCH if batch["decision"] == "unknown" else EXIT_OK)
    assert main([*argv, "--online"]) == code
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    updates, final = lines[:-1], lines[-1]
    assert [u["update"] for u in updates] == list(range(1, len(batch["phases"]) + 1))
    assert [u["name"] for u in updates] == [p["name"] for p in batch["phases"]]
    for u, p in zip(updates, batch["phases"], strict=True):
        for task, b in p["beliefs"].items():
            assert u["beliefs"][task] == pytest.approx(b, abs=1e-9)
    assert final["phases"] == batch["phases"] and final["decision"] == batch["decision"]
    assert main(["classify", trial, "--models", str(library_dir), "--online"]) == code
    text = capsys.readouterr().out
    updates = [x for x in text.splitlines() if x.startswith("after ")]
    assert len(updates) == len(batch["phases"])


@pytest.fixture(scope="module")
def shape_library(embedded_dir, tmp_path_factory, learn_args) -> Path:
    """One library file of two tasks with their trajectories."""
    out = tmp_path_factory.mktemp("shape") / "lib.nc"
    for task in ("pick_and_place", "pick_and_lift"):
        files = _files(embedded_dir, f"{task}-s1-t0[1-5].nc")
        assert main(learn_args(files, task, out, "-q")) == EXIT_OK
    return out


def test_classify_online_with_shape_ends_at_the_batch_result(shape_library, embedded_dir, capsys):
    trial = str(embedded_dir / "pick_and_lift-s1-t07.nc")
    argv = ["classify", trial, "--models", str(shape_library), "--json", "--likelihood", "both"]
    code = main(argv)
    batch = json.loads(capsys.readouterr().out)
    assert code == (EXIT_NO_MATCH if batch["decision"] == "unknown" else EXIT_OK)
    assert main([*argv, "--online"]) == code
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    for u, p in zip(lines[:-1], batch["phases"], strict=True):
        for task, b in p["beliefs"].items():
            assert u["beliefs"][task] == pytest.approx(b, abs=1e-9)
    partial = main([*argv[:-2], "--likelihood", "both", "--partial"])
    assert partial == EXIT_OK  # a trial in progress is never unknown
    assert json.loads(capsys.readouterr().out)["unknown"] is False


def test_classify_unknown_trial_is_exit_1(library_dir, embedded_dir, capsys):
    trial = str(embedded_dir / "push_and_slide-s3-t07.nc")
    assert main(["classify", trial, "--models", str(library_dir), "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["decision"] == "unknown"


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda d: d, "no library files"),  # an empty folder
        (lambda d: d / "missing", "missing"),
    ],
)
def test_classify_bad_models_is_exit_2(make, needle, embedded_dir, tmp_path, capsys):
    trial = str(embedded_dir / "pick_and_place-s1-t01.nc")
    assert main(["classify", trial, "--models", str(make(tmp_path))]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err


def test_classify_refuses_libraries_learned_differently(
    library_dir, library, embedded_dir, tmp_path, capsys
):
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    (mixed / "a.nc").write_bytes((library_dir / "pick_and_place.nc").read_bytes())
    (mixed / "b.nc").write_bytes(library.read_bytes())  # with a trajectory; same tasks too
    trial = str(embedded_dir / "pick_and_place-s1-t01.nc")
    assert main(["classify", trial, "--models", str(mixed)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "b.nc" in err


@pytest.fixture(scope="module")
def lift_model(embedded_dir, tmp_path_factory, learn_args) -> Path:
    out = tmp_path_factory.mktemp("lift") / "pick_and_lift.nc"
    files = _files(embedded_dir, "pick_and_lift-*-t0[1-2].nc")
    assert main(learn_args(files, "pick_and_lift", out, "--no-trajectory", "-q")) == EXIT_OK
    return out


def test_match_against_a_learned_model(lift_model, embedded_dir, capsys):
    same = str(embedded_dir / "pick_and_lift-s2-t05.nc")
    other = str(embedded_dir / "push_and_slide-s2-t05.nc")
    assert main(["match", same, "--model", str(lift_model), "--json"]) == EXIT_OK
    out = json.loads(capsys.readouterr().out)
    assert out["matched"] is True and 0.0 <= out["probability"] <= 1.0
    assert out["task"] == "pick_and_lift" and out["trial_id"] == "pick_and_lift-s2-t05"
    # the stored prototype is the one learned from the same trials
    proto = _files(embedded_dir, "pick_and_lift-*-t0[1-2].nc")
    assert main(["match", same, "--prototype", *proto, "--json"]) == EXIT_OK
    assert json.loads(capsys.readouterr().out)["probability"] == pytest.approx(out["probability"])
    assert main(["match", other, "--model", str(lift_model)]) == 1
    assert "not matched" in capsys.readouterr().out


def test_match_needs_a_task_in_a_library_of_several(library_dir, embedded_dir, capsys):
    trial = str(embedded_dir / "pick_and_lift-s1-t06.nc")
    assert main(["match", trial, "--model", str(library_dir)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pick_and_lift" in err and "pick_and_place" in err
    argv = ["match", trial, "--model", str(library_dir), "--task", "pick_and_lift", "--json"]
    assert main(argv) in (0, 1)
    assert json.loads(capsys.readouterr().out)["task"] == "pick_and_lift"
    assert main([*argv[:-3], "--task", "juggling"]) == EXIT_BAD_INPUT
    assert "juggling" in capsys.readouterr().err


def test_generalize_defaults_to_the_only_task_and_writes_seconds(
    embedded_dir, tmp_path, capsys, learn_args
):
    model = tmp_path / "lift.nc"
    files = _files(embedded_dir, "pick_and_lift-s1-t0[1-3].nc")
    assert main(learn_args(files, "pick_and_lift", model, "-q")) == 0
    out = tmp_path / "g.csv"
    assert main(["generalize", "--model", str(model), "--out", str(out), "--json"]) == EXIT_OK
    info = json.loads(capsys.readouterr().out)
    assert info["task"] == "pick_and_lift" and info["duration_s"] > 0
    (curve,) = load_any(out)
    assert float(curve["time"][-1]) == pytest.approx(info["duration_s"])
    assert main(["generalize", "--model", str(model), "--out", str(tmp_path / "g.txt")]) == 2
    assert not (tmp_path / "g.txt").exists()


def test_classify_path_imports_neither_pymc_nor_arviz(shape_library, embedded_dir):
    # importing them costs seconds in every new process: classification must not need them
    trial = embedded_dir / "pick_and_place-s2-t01.nc"
    code = (
        "import sys, time\n"
        "t = time.perf_counter()\n"
        "from motionpatterns.cli import main\n"
        f"rc = main(['classify', {str(trial)!r}, '--models', {str(shape_library)!r}, '-q'])\n"
        "heavy = [m for m in ('pymc', 'arviz', 'pytensor', 'tslearn') if m in sys.modules]\n"
        "print(heavy, rc, time.perf_counter() - t)\n"
    )
    out = (
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        .stdout.strip()
        .splitlines()[-1]
    )
    assert out.startswith("[] ")


def test_a_command_of_the_process_that_runs_no_cluster_keeps_dask_out(
    shape_library, embedded_dir, tmp_path
):
    pytest.importorskip("dask")  # the cluster extra
    trial = embedded_dir / "pick_and_place-s2-t01.nc"
    args = ["classify", str(trial), "--models", str(shape_library), "-q"]

    def run(call: str) -> list[str]:
        code = (
            "import sys\n"
            "from motionpatterns.cli import main\n"
            f"sys.argv = ['motionpatterns', *{args!r}]\n"
            f"rc = {call}\n"
            "print(rc, type(sys.modules.get('dask', 'absent')).__name__)\n"
        )
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.strip().splitlines()[-1].split()

    # the process's own command line: the library is decoded without Dask
    assert run("main()") == ["0", "NoneType"]
    # and a library is written without it
    files = [str(f) for f in sorted(embedded_dir.glob("pick_and_place-s1-t0[1-3].nc"))]
    out = tmp_path / "kept_out.nc"
    learn = ["learn", *files, "--task", "t", "--method", "fast", "--out", str(out), "-q"]
    code = (
        "import sys\n"
        "from motionpatterns.cli import main\n"
        f"sys.argv = ['motionpatterns', *{learn!r}]\n"
        "print(main(), type(sys.modules.get('dask', 'absent')).__name__)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.split() == ["0", "NoneType"], proc.stderr
    # a caller of main with arguments keeps its Dask (xarray imports it to decode)
    assert run(f"main({args!r})") == ["0", "module"]


def test_learn_with_a_config_file(embedded_dir, tmp_path, capsys, learn_args):
    from motionpatterns.recognize import MotionLibrary

    files = _files(embedded_dir, "pick_and_lift-s1-t0[1-4].nc")
    cfg = tmp_path / "cfg.json"
    cfg.write_text('{"features": {"system": "spherical"}, "model": {"segments_per_phase": 2}}')
    out = tmp_path / "lib.nc"
    assert main(learn_args(files, "pick_and_lift", out, "-q", "--config", cfg)) == EXIT_OK
    lib = MotionLibrary.load(out)
    assert lib.task_config("pick_and_lift")["features"]["system"] == "spherical"
    assert lib.model_.model_config["segments_per_phase"] == 2
    # adding a task with other settings to that file is refused
    other = tmp_path / "other.json"
    other.write_text('{"features": {"system": "cylindrical"}}')
    more = _files(embedded_dir, "pick_and_place-s1-t0[1-4].nc")
    assert main(learn_args(more, "pick_and_place", out, "--config", other)) == EXIT_BAD_INPUT
    assert "settings differ" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ('{"segment": {"n_phases": 5,}}', "cfg.json:1: not valid JSON"),
        ('{"plot": {}}', "unknown section"),
        ('{"align": {"speed": 1}}', "align.speed"),
        ("[1, 2]", "JSON object"),
    ],
)
def test_bad_config_file_is_exit_2(embedded_dir, tmp_path, capsys, learn_args, text, expect):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(text)
    files = _files(embedded_dir, "pick_and_lift-s1-t0[1-2].nc")
    assert main(learn_args(files, "t", tmp_path / "x.nc", "--config", cfg)) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert expect in err and "cfg.json" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.nc").exists()


def test_learn_with_a_shipped_preset(tmp_path, capsys, learn_args):
    """--preset reads settings that ship inside the package; a position CSV needs no config."""
    import numpy as np

    from motionpatterns.io.format import position_trial
    from motionpatterns.recognize import MotionLibrary

    rng = np.random.default_rng(2)
    folder = tmp_path / "arc"
    folder.mkdir()
    for k in range(4):
        s = np.linspace(0, 1, 200)
        xy = np.c_[np.cos(np.pi * s), np.sin(np.pi * s)] * 30 + rng.normal(0, 0.2, (200, 2))
        write_position_csv(position_trial(2 * s, xy, task="arc", units="mm"), folder / f"{k}.csv")
    out = tmp_path / "hw.nc"
    assert main(learn_args(folder, "arc", out, "--preset", "handwriting", "-q")) == EXIT_OK
    lib = MotionLibrary.load(out)
    assert lib.task_config("arc")["segment"]["method"] == "arclength"
    assert lib.model_.model_config["segments_per_phase"] == 3
    assert lib.task_frame_["arc"]["invariance"] == "translation+scale"
    with pytest.raises(SystemExit):
        main(learn_args(folder, "arc", tmp_path / "x.nc", "--preset", "no-such-preset"))
    assert "invalid choice" in capsys.readouterr().err


def test_learn_json_and_report_say_how_the_posterior_was_found(
    embedded_dir, tmp_path, capsys, learn_args
):
    files = _files(embedded_dir, "pick_and_lift-s1-t0[1-4].nc")
    out = tmp_path / "fast.nc"
    assert main(learn_args(files, "pick_and_lift", out, "--json")) == 0
    assert json.loads(capsys.readouterr().out)["diagnostics"] is None  # closed form
    assert main(["report", "--models", str(out), "--out", str(tmp_path / "r"), "-q"]) == 0
    assert "chain diagnostics do not apply" in (tmp_path / "r" / "report.md").read_text()


@pytest.mark.slow
def test_learn_with_nuts_reports_its_convergence(embedded_dir, tmp_path, capsys, learn_args):
    files = _files(embedded_dir, "pick_and_lift-s1-t0[1-4].nc")
    out = tmp_path / "nuts.nc"
    argv = learn_args(files, "pick_and_lift", out, "--json")
    assert main([*argv, "--method", "nuts", "--no-trajectory"]) == 0  # the later --method wins
    captured = capsys.readouterr()
    diag = json.loads(captured.out)["diagnostics"]
    assert diag["chains"] == 2 and 1.0 <= diag["rhat_max"] < 1.1
    assert diag["ess_bulk_min"] > 0 and isinstance(diag["divergences"], int)
    # the kept draws per chain and how many were sampled
    assert diag["draws"] * diag["thin"] == diag["draws_sampled"] == 2500
    # a convergence warning is one line naming the variable, not a source line
    for line in captured.err.splitlines():
        assert line.startswith("motionpatterns learn: warning: sampler did not pass")
    assert main(["report", "--models", str(out), "--out", str(tmp_path / "r"), "-q"]) == 0
    text = (tmp_path / "r" / "report.md").read_text()
    assert f"max r-hat {diag['rhat_max']:.3f} ({diag['rhat_var']})" in text
    assert "2 chains x 1250 draws (thinned by 2 from 2500)" in text


@pytest.mark.parametrize("task", ["../escaped", "/abs/path", "a/b", "", ".hidden", "a..b"])
def test_learn_refuses_a_task_name_that_is_a_path(embedded_dir, tmp_path, capsys, learn_args, task):
    files = _files(embedded_dir, "pick_and_lift-s1-t0[1-3].nc")
    lib = tmp_path / "lib"
    assert main(learn_args(files, task, f"{lib}/")) == EXIT_BAD_INPUT
    assert "field 'task'" in capsys.readouterr().err
    assert not any(tmp_path.rglob("*.nc"))  # nothing written, inside the folder or beside it


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["classify", "x.nc", "--models", "m", "--credible-mass", "1.5"], "not in (0, 1)"),
        (["classify", "x.nc", "--models", "m", "--credible-mass", "nan"], "not in (0, 1)"),
        (["classify", "x.nc", "--models", "m", "--credible-mass", "-1"], "not in (0, 1)"),
        (["classify", "x.nc", "--models", "m", "--seed", "-1"], "not in [0,"),
        (
            ["learn", "--method", "fast", "x.nc", "--task", "t", "--out", "m/", "--seed", "1_000"],
            "not an integer",
        ),
        (["generalize", "--model", "m.nc", "--out", "c.csv", "--points", "0"], "not in [2,"),
        (["generalize", "--model", "m.nc", "--out", "c.csv", "--points", "1e8"], "not an integer"),
        (["relevance", "--model", "m.nc", "--threshold", "nan"], "not in [0, 1]"),
        (["relevance", "--model", "m.nc", "--credibility", "1.5"], "not in (0, 1)"),
        (["demo", "--method", "slow"], "invalid choice: 'slow'"),
    ],
)
def test_out_of_range_options_are_refused_by_name(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
