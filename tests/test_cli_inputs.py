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


def test_tiny_position_csv_in_learn_names_the_file(tmp_path, capsys) -> None:
    good = write_positions(tmp_path / "reach" / "good.csv", 200)
    tiny = write_positions(tmp_path / "reach" / "tiny.csv", 2)
    line = bad_input(["learn", good, tiny, "--task", "reach", "--out", tmp_path / "lib.nc"], capsys)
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
