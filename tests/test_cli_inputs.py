"""The ``motionpatterns`` command on bad input: exit 2 and one line naming file and field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motionpatterns.cli import EXIT_BAD_INPUT, main
from motionpatterns.io import export_csv, load_trial


@pytest.fixture
def session_folder(tmp_path, embedded_dir) -> Path:
    """A session folder of per-sensor CSVs: an embedded trial exported."""
    trial = load_trial(embedded_dir / "pick_and_lift-s1-t01.nc")
    return export_csv(trial, tmp_path / "sess")


def bad_input(argv: list[str], capsys) -> str:
    """Run the command; assert exit 2 with one error line and no traceback; return it."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def refused_by_parser(argv: list[str], capsys) -> str:
    """Run the command; assert argparse refuses it (exit 2); return the error line."""
    with pytest.raises(SystemExit) as e:
        main([str(a) for a in argv])
    assert e.value.code == EXIT_BAD_INPUT
    return capsys.readouterr().err.strip().splitlines()[-1]


def write_positions(path: Path, n: int, ndim: int = 3, seed: int = 0) -> Path:
    """A position CSV of ``n`` samples of a smooth reach in ``ndim`` dimensions."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    s = t / max(t[-1], 0.01)
    cols = [10 * np.sin(np.pi * s) + rng.normal(0, 0.1, n), 20 * s, 5 * np.cos(np.pi * s)]
    header = ["time", "x", "y", "z"][: ndim + 1]
    rows = np.column_stack([t, *cols[:ndim]])
    path.parent.mkdir(parents=True, exist_ok=True)
    body = "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)
    path.write_text(",".join(header) + "\n" + body)
    return path


@pytest.mark.parametrize("n", [1, 2])
@pytest.mark.parametrize("command", ["segment", "features"])
def test_tiny_position_csv_names_the_file(tmp_path, capsys, command, n) -> None:
    p = write_positions(tmp_path / "reach" / f"rows{n}.csv", n)
    line = bad_input([command, p], capsys)
    assert f"error: {p}: " in line


def test_tiny_position_csv_in_learn_names_the_file(tmp_path, capsys, learn_args) -> None:
    good = write_positions(tmp_path / "reach" / "good.csv", 200)
    tiny = write_positions(tmp_path / "reach" / "tiny.csv", 2)
    line = bad_input(learn_args([good, tiny], "reach", tmp_path / "lib.nc"), capsys)
    assert f"error: {tiny}: " in line
    assert not (tmp_path / "lib.nc").exists()


@pytest.mark.parametrize("rate", ["0", "-3", "nan", "inf", "1e7", "fast"])
def test_simulate_rate_refused(tmp_path, capsys, rate) -> None:
    out = tmp_path / "sim"
    line = refused_by_parser(["simulate", "--out", out, "--rate", rate, "-q"], capsys)
    assert "argument --rate" in line
    assert not out.exists()


@pytest.mark.parametrize("raw", ["0", '"fast"', "1e7"])
def test_session_rate_hz_names_session_json(session_folder, capsys, raw) -> None:
    folder = session_folder
    p = folder / "session.json"
    doc = json.loads(p.read_text())
    doc["meta"]["rate_hz"] = "@@"
    p.write_text(json.dumps(doc).replace('"@@"', raw))
    line = bad_input(["info", folder], capsys)
    assert f"error: {p}: field 'rate_hz': must be a number" in line


@pytest.fixture(scope="module")
def reach_trials(tmp_path_factory) -> Path:
    """A folder of three 3-D position CSVs of one task."""
    folder = tmp_path_factory.mktemp("pos3") / "reach"
    for k in range(3):
        write_positions(folder / f"r{k}.csv", 200, ndim=3, seed=k)
    return folder


@pytest.mark.parametrize(
    ("config", "field", "problem"),
    [
        ({"features": {"step": "big"}}, "features.step", "must be a positive number"),
        ({"features": {"step": -1}}, "features.step", "must be a positive number"),
        ({"features": {"stepp": 1}}, "features.stepp", "unknown key"),
        ({"features": {"system": "polar"}}, "features.system", "must be one of cylindrical"),
        ({"features": {"origin": [1, "a"]}}, "features.origin", "or a point"),
        ({"features": {"step": 2, "fraction": 0.1}}, "features.fraction", "not both"),
        ({"align": {"n_samples": "x"}}, "align.n_samples", "must be an integer from 2"),
        ({"align": {"band": "wide"}}, "align.band", "must be one of null, sakoe_chiba"),
        ({"align": {"derivative": "yes"}}, "align.derivative", "must be true or false"),
        ({"segment": {"n_phases": 0}}, "segment.n_phases", "must be an integer from 1"),
        ({"segment": {"grammar": 5}}, "segment.grammar", "must be a grammar name"),
        ({"segment": {"rules": {"min_prominence": "x"}}}, "segment.rules.min_prominence", ""),
        ({"frame": {"invariance": {"reach": "rot"}}}, "frame.invariance", "must be one of"),
        ({"frame": {"trim_rest": 1}}, "frame.trim_rest", "true, false or null"),
        ({"frame": {"turn_sd": 120}}, "frame.turn_sd", "a number of degrees from 0 to 90"),
        ({"frame": {"turn_sd": {"reach": "5"}}}, "frame.turn_sd", "or an object of task"),
        ({"model": {"foo": 1}}, "model.foo", "unknown key"),
        ({"model": {"coef_prior_sd": "x"}}, "model.coef_prior_sd", "must be a positive number"),
        ({"model": {"segments_per_phase": 2.5}}, "model.segments_per_phase", "positive integer"),
        ({"features": []}, "features", "must be a JSON object"),
        ({"colour": {}}, "colour", "unknown section"),
    ],
)
def test_learn_config_errors_name_file_and_field(
    tmp_path, capsys, reach_trials, learn_args, config, field, problem
) -> None:
    cfg = tmp_path / "settings.json"
    cfg.write_text(json.dumps(config))
    out = tmp_path / "lib.nc"
    line = bad_input(learn_args(reach_trials, "reach", out, "--config", cfg), capsys)
    assert f"error: {cfg}: field '{field}': " in line
    assert problem in line
    assert not out.exists()


@pytest.mark.parametrize(
    ("content", "where"),
    [
        (b'{"features": {', ":1: not valid JSON"),
        (b'{"features": {"system": "p\xe9"}}', ":1: not UTF-8"),
    ],
)
def test_learn_config_not_json_names_the_file(
    tmp_path, capsys, reach_trials, learn_args, content, where
):
    cfg = tmp_path / "settings.json"
    cfg.write_bytes(content)
    argv = learn_args(reach_trials, "reach", tmp_path / "lib.nc", "--config", cfg)
    assert f"error: {cfg}{where}" in bad_input(argv, capsys)


@pytest.fixture(scope="module")
def position_library(tmp_path_factory, reach_trials, learn_args) -> Path:
    """A library of one task learned from 3-D position CSVs."""
    out = tmp_path_factory.mktemp("lib") / "reach.nc"
    assert main(learn_args(reach_trials, "reach", out, "-q")) == 0
    return out


@pytest.fixture(scope="module")
def sensor_library(tmp_path_factory, embedded_dir, learn_args) -> Path:
    """A library of one task learned from multi-sensor trials."""
    out = tmp_path_factory.mktemp("lib") / "lift.nc"
    files = [str(p) for p in sorted(embedded_dir.glob("pick_and_lift-s1-t0[1-3].nc"))]
    assert main(learn_args(files, "pick_and_lift", out, "-q")) == 0
    return out


def test_classify_2d_trial_against_3d_library(tmp_path, capsys, position_library) -> None:
    trial = write_positions(tmp_path / "flat.csv", 200, ndim=2)
    line = bad_input(["classify", trial, "--models", position_library], capsys)
    assert f"error: {trial}: field 'axis': a 2-D position-only trial" in line
    assert "learned from 3-D position-only trials" in line


def test_paths_along_one_axis_are_learned_and_classified(tmp_path, capsys, position_library):
    """Folders of ``time,x`` CSVs: a rise and hold, a rise and return."""
    rng = np.random.default_rng(2)
    for kind in ("hold", "back"):
        for k in range(7):
            s = np.linspace(0.0, 1.0, int(rng.integers(80, 101)))
            x = 30 * (np.minimum(2 * s, 1.0) if kind == "hold" else np.sin(np.pi * s))
            rows = np.column_stack([2.0 * s, x + rng.normal(0, 0.2, s.size)])
            body = "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in rows)
            path = tmp_path / ("test" if k == 6 else "train") / kind / f"{kind}{k}.csv"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("time,x\n" + body)
    lib = tmp_path / "lib.nc"
    learn = ["learn", "--method", "fast", str(tmp_path / "train"), "--out", str(lib), "-q"]
    assert main(learn) == 0, capsys.readouterr().err
    capsys.readouterr()
    for kind in ("hold", "back"):
        trial = tmp_path / "test" / kind / f"{kind}6.csv"
        assert main(["classify", str(trial), "--models", str(lib), "--json", "-q"]) == 0
        assert json.loads(capsys.readouterr().out)["decision"] == kind
    curve = tmp_path / "hold.csv"  # the task's curve is given on its one axis
    generalize = ["generalize", "--model", str(lib), "--task", "hold", "--out", str(curve), "-q"]
    assert main(generalize) == 0
    assert curve.read_text().splitlines()[0] == "time,x"
    line = bad_input(["classify", trial, "--models", position_library], capsys)
    assert f"error: {trial}: field 'axis': a 1-D position-only (held in the plane) trial" in line
    assert "learned from 3-D position-only trials" in line


def test_classify_sensor_trial_against_position_library(capsys, position_library, embedded_dir):
    trial = embedded_dir / "pick_and_lift-s2-t01.nc"
    line = bad_input(["classify", trial, "--models", position_library], capsys)
    assert f"error: {trial}: a multi-sensor trial" in line
    assert "learned from 3-D position-only trials" in line


@pytest.mark.parametrize("ndim", [2, 3])
def test_classify_position_trial_against_sensor_library(tmp_path, capsys, sensor_library, ndim):
    trial = write_positions(tmp_path / "reach.csv", 200, ndim=ndim)
    line = bad_input(["classify", trial, "--models", sensor_library], capsys)
    assert f"error: {trial}: a {ndim}-D position-only trial" in line
    assert "(pick_and_lift) were learned from multi-sensor trials" in line


def test_classify_matching_kind_still_works(capsys, position_library, reach_trials) -> None:
    code = main(["classify", str(reach_trials / "r1.csv"), "--models", str(position_library)])
    assert code in (0, 1), capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["relevance", "--model", "m.nc", "--threshold", "nan"], "--threshold"),
        (["relevance", "--model", "m.nc", "--threshold", "inf"], "--threshold"),
        (["relevance", "--model", "m.nc", "--threshold", "1.5"], "--threshold"),
        (["relevance", "--model", "m.nc", "--threshold", "-0.1"], "--threshold"),
        (["relevance", "--model", "m.nc", "--credibility", "1.5"], "--credibility"),
        (["relevance", "--model", "m.nc", "--credibility", "1"], "--credibility"),
        (["relevance", "--model", "m.nc", "--credibility", "0"], "--credibility"),
        (["relevance", "--model", "m.nc", "--credibility", "nan"], "--credibility"),
        (["classify", "t.csv", "--models", "m.nc", "--credible-mass", "1.5"], "--credible-mass"),
        (["match", "t.csv", "--model", "m.nc", "--threshold", "nan"], "--threshold"),
    ],
)
def test_probability_options_refused(capsys, argv, option) -> None:
    assert f"argument {option}: " in refused_by_parser(argv, capsys)
