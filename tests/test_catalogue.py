"""A catalogue of bad inputs and faults, one case a row, through the command line.

Each row: the command line (``{ws}`` is a workspace holding good and bad files
and libraries), the exit code, and words the one-line message must contain.
Every case also checks that stdout is empty or valid JSON, that stderr holds no
traceback, and that nothing in the workspace was written or changed (the
hidden lock files of libraries aside).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from motionpatterns.cli import EXIT_BAD_INPUT, EXIT_OK, main

ROOT = Path(__file__).resolve().parents[1]
EMBEDDED = ROOT / "data" / "embedded"


def _embedded(pattern: str) -> list[Path]:
    return sorted(EMBEDDED.glob(pattern))


def _position_csv(path: Path, trial: Path, axes: int = 3, scale: float = 1.0) -> Path:
    from motionpatterns.io import load_trial, write_position_csv
    from motionpatterns.io.format import hand_position, position_trial

    ds = load_trial(trial)
    pos = hand_position(ds).values[:, :axes] * scale
    return write_position_csv(
        position_trial(ds["time"].values, pos, task="t", trial_id=trial.stem, units="mm"), path
    )


def _write(path: Path, data: str | bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data)
    return path


def _flip_bits(src: Path, dst: Path, n: int, seed: int) -> None:
    data = bytearray(src.read_bytes())
    rng = np.random.default_rng(seed)
    for pos in rng.integers(0, len(data), n):
        data[pos] ^= 1 << int(rng.integers(0, 8))
    dst.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def ws(tmp_path_factory, learn_args) -> Path:
    """The workspace: libraries, good trials and a bad file of every kind."""
    ws = tmp_path_factory.mktemp("catalogue")
    lift = [str(p) for p in _embedded("pick_and_lift-s1-t0[1-4].nc")]
    place = [str(p) for p in _embedded("pick_and_place-s1-t0[1-4].nc")]
    for task, files in (("pick_and_lift", lift), ("pick_and_place", place)):
        assert main(learn_args(files, task, ws / "lib.nc", "-q")) == 0
    # a position-only library (3-D) from CSVs
    pos = [_position_csv(ws / "pos" / f"{p.stem}.csv", p) for p in _embedded("pick_and_lift-s2-*")]
    assert main(learn_args(pos[:5], "reach", ws / "poslib.nc", "-q")) == EXIT_OK
    shutil.copy(EMBEDDED / "pick_and_lift-s1-t07.nc", ws / "trial.nc")
    shutil.copy(EMBEDDED / "pick_and_lift-s1-t06.nc", ws / "trial2.nc")
    _position_csv(ws / "flat.csv", EMBEDDED / "pick_and_lift-s2-t06.nc", axes=2)
    good = (ws / "pos" / "pick_and_lift-s2-t06.csv").read_text().splitlines()
    header, rows = good[0], good[1:]
    csv = {
        "empty.csv": "",
        "header_only.csv": header + "\n",
        "one_row.csv": "\n".join([header, rows[0]]) + "\n",
        "two_rows.csv": "\n".join([header, *rows[:2]]) + "\n",
        "text_value.csv": "\n".join([header, *rows[:5], "0.05,abc,1,2", *rows[6:]]) + "\n",
        "no_time.csv": "\n".join(["x,y,z", *(",".join(r.split(",")[1:]) for r in rows)]) + "\n",
        "inf.csv": "\n".join([header, *rows[:5], "0.05,inf,1,2", *rows[6:]]) + "\n",
        "backwards.csv": "\n".join([header, *reversed(rows)]) + "\n",
        "far_apart.csv": "\n".join([header, "0,1,2,3", "1e9,1,2,3", "2e9,1,2,4"]) + "\n",
        "gap.csv": "\n".join(
            [header, *rows[:50], *(r.split(",")[0] + ",,," for r in rows[50:200]), *rows[200:]]
        )
        + "\n",
        "all_nan.csv": "\n".join([header, *(r.split(",")[0] + ",,," for r in rows)]) + "\n",
    }
    for name, text in csv.items():
        _write(ws / "bad" / name, text)
    _write(ws / "bad" / "huge.csv", "\n".join([header, *map(_huge, rows)]) + "\n")
    _write(
        ws / "bad" / "latin1.csv", ("\n".join([header, *rows]) + "\n# caf\xe9\n").encode("latin-1")
    )
    _write(ws / "bad" / "utf16.csv", ("\n".join([header, *rows]) + "\n").encode("utf-16"))
    _write(ws / "bad" / "binary.csv", bytes(range(256)) * 8)
    _write(ws / "bad" / "binary.nc", bytes(range(256)) * 64)
    _write(ws / "bad" / "empty.nc", b"")
    data = (ws / "trial.nc").read_bytes()
    _write(ws / "bad" / "truncated.nc", data[: len(data) // 2])
    lib = (ws / "lib.nc").read_bytes()
    _write(ws / "bad" / "truncated_model.nc", lib[: len(lib) // 2])
    _flip_bits(ws / "lib.nc", ws / "bad" / "flipped_model.nc", 36, seed=1)
    _write(ws / "bad" / "garbage_model.nc", bytes(range(256)) * 64)
    configs = {
        "config_step.json": json.dumps({"features": {"step": "big"}}),
        "config_section.json": json.dumps({"nonsense": {}}),
        "config_list.json": "[1, 2]",
        "config_syntax.json": "{features: }",
        "config_field.json": json.dumps({"segment": {"no_such_setting": 1}}),
        "config_method.json": json.dumps({"segment": {"method": "guess"}}),
        "config_model.json": json.dumps({"model": {"likelihood": "cauchy"}}),
    }
    for name, text in configs.items():
        _write(ws / name, text)
    (ws / "empty_dir").mkdir()
    _write(ws / "a_file.txt", "not a folder\n")
    return ws


def _huge(row: str) -> str:
    t, *xyz = row.split(",")
    return ",".join([t, *(f"{float(v) * 1e300:.6e}" for v in xyz)])


def _session_cases() -> list[tuple[str, object]]:
    return [
        ("rate_text", "fast"),
        ("rate_zero", 0),
        ("rate_negative", -100),
        ("rate_huge", 1e7),
    ]


LIB = "{ws}/lib.nc"
POS = "{ws}/poslib.nc"
TRIAL = "{ws}/trial.nc"
TWO = ["{ws}/trial.nc", "{ws}/trial2.nc"]
B = "{ws}/bad"

# (id, argv, exit code, words the message holds); a learn row's argv is a function of the
# learn_args fixture that returns the argv
Argv = list[str] | Callable[[Callable[..., list[str]]], list[str]]
CASES: list[tuple[str, Argv, int, list[str]]] = [
    # trial files
    ("missing trial", ["classify", "{ws}/nope.nc", "--models", LIB], 2, ["nope.nc", "no such"]),
    ("empty nc", ["classify", f"{B}/empty.nc", "--models", LIB], 2, ["empty.nc", "empty"]),
    ("binary nc", ["classify", f"{B}/binary.nc", "--models", LIB], 2, ["binary.nc", "NetCDF"]),
    ("truncated nc", ["classify", f"{B}/truncated.nc", "--models", LIB], 2, ["truncated.nc"]),
    ("folder as trial", ["segment", "{ws}/empty_dir"], 2, ["empty_dir"]),
    ("info on garbage", ["info", f"{B}/binary.nc"], 2, ["binary.nc"]),
    ("features on garbage", ["features", f"{B}/binary.nc"], 2, ["binary.nc"]),
    # position CSVs
    ("empty csv", ["classify", f"{B}/empty.csv", "--models", POS], 2, ["empty.csv", "empty"]),
    ("header only", ["classify", f"{B}/header_only.csv", "--models", POS], 2, ["header_only.csv"]),
    ("one row", ["classify", f"{B}/one_row.csv", "--models", POS], 2, ["one_row.csv"]),
    ("two rows", ["classify", f"{B}/two_rows.csv", "--models", POS], 2, ["two_rows.csv"]),
    (
        "text value",
        ["classify", f"{B}/text_value.csv", "--models", POS],
        2,
        ["text_value.csv", "x"],
    ),
    (
        "no time column",
        ["classify", f"{B}/no_time.csv", "--models", POS],
        2,
        ["no_time.csv", "time"],
    ),
    ("inf value", ["classify", f"{B}/inf.csv", "--models", POS], 2, ["inf.csv"]),
    ("1e300 values", ["classify", f"{B}/huge.csv", "--models", POS], 2, ["huge.csv"]),
    (
        "backwards time",
        ["classify", f"{B}/backwards.csv", "--models", POS],
        2,
        ["backwards.csv", "time"],
    ),
    (
        "times 1e9 s apart",
        ["classify", f"{B}/far_apart.csv", "--models", POS],
        2,
        ["far_apart.csv"],
    ),
    ("gap", ["classify", f"{B}/gap.csv", "--models", POS], 2, ["gap.csv"]),
    ("all NaN", ["classify", f"{B}/all_nan.csv", "--models", POS], 2, ["all_nan.csv"]),
    ("latin-1 byte", ["classify", f"{B}/latin1.csv", "--models", POS], 2, ["latin1.csv", "UTF-8"]),
    ("utf-16", ["classify", f"{B}/utf16.csv", "--models", POS], 2, ["utf16.csv", "UTF-8"]),
    ("binary csv", ["classify", f"{B}/binary.csv", "--models", POS], 2, ["binary.csv"]),
    ("2-D against 3-D", ["classify", "{ws}/flat.csv", "--models", POS], 2, ["flat.csv", "3"]),
    ("positions against sensors", ["classify", "{ws}/flat.csv", "--models", LIB], 2, ["flat.csv"]),
    ("sensors against positions", ["classify", TRIAL, "--models", POS], 2, ["trial.nc"]),
    # model files
    ("missing model", ["classify", TRIAL, "--models", "{ws}/none.nc"], 2, ["none.nc"]),
    ("trial as model", ["classify", TRIAL, "--models", TRIAL], 2, ["trial.nc"]),
    (
        "truncated model",
        ["classify", TRIAL, "--models", f"{B}/truncated_model.nc"],
        2,
        ["truncated_model.nc"],
    ),
    (
        "36 flipped bits",
        ["classify", TRIAL, "--models", f"{B}/flipped_model.nc"],
        2,
        ["flipped_model.nc"],
    ),
    (
        "garbage model",
        ["classify", TRIAL, "--models", f"{B}/garbage_model.nc"],
        2,
        ["garbage_model.nc"],
    ),
    ("empty model folder", ["classify", TRIAL, "--models", "{ws}/empty_dir"], 2, ["empty_dir"]),
    (
        "relevance of garbage",
        ["relevance", "--model", f"{B}/garbage_model.nc"],
        2,
        ["garbage_model.nc"],
    ),
    (
        "report of garbage",
        ["report", "--models", f"{B}/garbage_model.nc", "--out", "{ws}/rep"],
        2,
        ["garbage_model.nc"],
    ),
    (
        "report into a file",
        ["report", "--models", LIB, "--out", "{ws}/a_file.txt"],
        2,
        ["a_file.txt"],
    ),
    # learn: task names and targets (the argv is built by the learn_args fixture)
    ("task ../escaped", lambda learn: learn(TRIAL, "../escaped", "{ws}/new/"), 2, ["task"]),
    ("task /abs", lambda learn: learn(TRIAL, "/tmp/abs", "{ws}/new/"), 2, ["task"]),
    ("task a/b", lambda learn: learn(TRIAL, "a/b", "{ws}/new/"), 2, ["task"]),
    ("task empty", lambda learn: learn(TRIAL, "", "{ws}/new/"), 2, ["task"]),
    ("task .hidden", lambda learn: learn(TRIAL, ".hidden", "{ws}/new/"), 2, ["task"]),
    ("out not .nc", lambda learn: learn(TRIAL, "t", "{ws}/lib.txt"), 2, ["lib.txt", ".nc"]),
    ("task already learned", lambda learn: learn(TRIAL, "pick_and_lift", LIB), 2, ["already"]),
    (
        "no trials in folder",
        lambda learn: learn("{ws}/empty_dir", "t", "{ws}/n.nc"),
        2,
        ["empty_dir"],
    ),
    (
        "missing config",
        lambda learn: learn(TWO, "t", "{ws}/n.nc", "--config", "{ws}/none.json"),
        2,
        ["none.json"],
    ),
    (
        "config syntax",
        lambda learn: learn(TWO, "t", "{ws}/n.nc", "--config", "{ws}/config_syntax.json"),
        2,
        ["config_syntax.json", "JSON"],
    ),
    (
        "config not object",
        lambda learn: learn(TWO, "t", "{ws}/n.nc", "--config", "{ws}/config_list.json"),
        2,
        ["config_list.json"],
    ),
    (
        "config section",
        lambda learn: learn(TWO, "t", "{ws}/n.nc", "--config", "{ws}/config_section.json"),
        2,
        ["config_section.json", "nonsense"],
    ),
    (
        "config step text",
        lambda learn: learn(TWO, "t", "{ws}/n.nc", "--config", "{ws}/config_step.json"),
        2,
        ["config_step.json", "step"],
    ),
    (
        "config unknown field",
        lambda learn: learn(TWO, "t", "{ws}/n.nc", "--config", "{ws}/config_field.json"),
        2,
        ["config_field.json", "no_such_setting"],
    ),
    (
        "config bad choice",
        lambda learn: learn(TWO, "t", "{ws}/n.nc", "--config", "{ws}/config_method.json"),
        2,
        ["config_method.json", "method"],
    ),
    (
        "config differs",
        lambda learn: learn(TRIAL, "t", LIB, "--preset", "handwriting"),
        2,
        ["settings"],
    ),
    (
        "config model choice",
        lambda learn: learn(TWO, "t", "{ws}/n.nc", "--config", "{ws}/config_model.json"),
        2,
        ["config_model.json", "model.likelihood", "student_t"],
    ),
    (
        "unknown preset",
        lambda learn: learn(TRIAL, "t", "{ws}/n.nc", "--preset", "nope"),
        2,
        ["nope"],
    ),
    ("seed -1", lambda learn: learn(TWO, "t", "{ws}/n.nc", "--seed", "-1"), 2, ["seed"]),
    (
        "max-gap -1",
        lambda learn: learn(TRIAL, "t", "{ws}/n.nc", "--max-gap", "-1"),
        2,
        ["max-gap"],
    ),
    (
        "sensor trial into a position library",
        lambda learn: learn(TWO, "t", POS),
        2,
        ["poslib.nc", "positions"],
    ),
    # classify options
    (
        "credible mass 1.5",
        ["classify", TRIAL, "--models", LIB, "--credible-mass", "1.5"],
        2,
        ["credible-mass"],
    ),
    (
        "credible mass nan",
        ["classify", TRIAL, "--models", LIB, "--credible-mass", "nan"],
        2,
        ["credible-mass"],
    ),
    (
        "credible mass -1",
        ["classify", TRIAL, "--models", LIB, "--credible-mass", "-1"],
        2,
        ["credible-mass"],
    ),
    (
        "unknown likelihood",
        ["classify", TRIAL, "--models", LIB, "--likelihood", "magic"],
        2,
        ["likelihood"],
    ),
    # generalize, match, relevance
    (
        "points 0",
        ["generalize", "--model", LIB, "--task", "pick_and_lift", "--points", "0"],
        2,
        ["points"],
    ),
    (
        "points 1e8",
        ["generalize", "--model", LIB, "--task", "pick_and_lift", "--points", "1e8"],
        2,
        ["points"],
    ),
    (
        "points 1_000",
        ["generalize", "--model", LIB, "--task", "pick_and_lift", "--points", "1_000"],
        2,
        ["points"],
    ),
    ("generalize unknown task", ["generalize", "--model", LIB, "--task", "nope"], 2, ["nope"]),
    (
        "generalize to .txt",
        ["generalize", "--model", LIB, "--task", "pick_and_lift", "--out", "{ws}/g.txt"],
        2,
        ["g.txt"],
    ),
    ("match unknown task", ["match", TRIAL, "--model", LIB, "--task", "nope"], 2, ["nope"]),
    ("threshold nan", ["relevance", "--model", LIB, "--threshold", "nan"], 2, ["threshold"]),
    ("credibility 1.5", ["relevance", "--model", LIB, "--credibility", "1.5"], 2, ["credibility"]),
    # simulate
    ("simulate rate 1e7", ["simulate", "--out", "{ws}/sim", "--rate", "1e7"], 2, ["rate"]),
    ("simulate rate 0", ["simulate", "--out", "{ws}/sim", "--rate", "0"], 2, ["rate"]),
    ("simulate 0 trials", ["simulate", "--out", "{ws}/sim", "--trials", "0"], 2, ["trials"]),
    (
        "simulate 1001 subjects",
        ["simulate", "--out", "{ws}/sim", "--subjects", "1001"],
        2,
        ["subjects"],
    ),
    (
        "simulate 3 million trials",
        ["simulate", "--out", "{ws}/sim", "--subjects", "1000", "--trials", "1000"],
        2,
        ["100000"],
    ),
    (
        "simulate unknown task",
        ["simulate", "--out", "{ws}/sim", "--tasks", "juggling"],
        2,
        ["juggling"],
    ),
    ("simulate format", ["simulate", "--out", "{ws}/sim", "--format", "xml"], 2, ["format"]),
]


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.name.endswith(".lock")
    }


def test_the_catalogue_is_long_enough() -> None:
    assert len(CASES) >= 60
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize(
    ("argv", "code", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input(ws, capsys, learn_args, argv, code, words) -> None:
    before = _snapshot(ws)
    if callable(argv):
        argv = argv(learn_args)
    args = [a.replace("{ws}", str(ws)) for a in argv]
    usage = False
    try:
        rc = main(args)
    except SystemExit as exc:  # argparse refuses the option itself, after the usage lines
        rc, usage = exc.code, True
    out, err = capsys.readouterr()
    assert rc == code, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    if usage:
        assert lines[0].startswith("usage:"), err
        lines = lines[-1:]
    assert len(lines) == 1, err
    assert lines[0].startswith("motionpatterns"), lines[0]
    for word in words:
        assert word.replace("{ws}", str(ws)).lower() in lines[0].lower(), lines[0]
    after = _snapshot(ws)
    for name in set(after) - set(before):  # keep the workspace for the next cases
        (ws / name).unlink()
    if out.strip():
        json.loads(out)
    assert after == before  # nothing written, nothing changed
    assert not any(ws.rglob("*.tmp"))


@pytest.fixture(scope="module")
def session_folder(tmp_path_factory) -> Path:
    from motionpatterns.io import write_session
    from motionpatterns.simulate import iter_sessions

    session = next(iter(iter_sessions(tasks=["pick_and_lift"], subjects=1, trials=1, seed=1)))
    return write_session(session, tmp_path_factory.mktemp("session") / "s1")


@pytest.mark.parametrize(("name", "rate"), _session_cases())
def test_bad_session_rates(session_folder, tmp_path, capsys, name, rate) -> None:
    folder = tmp_path / name
    shutil.copytree(session_folder, folder)
    doc = json.loads((folder / "session.json").read_text())
    doc["meta"]["rate_hz"] = rate
    (folder / "session.json").write_text(json.dumps(doc))
    before = _snapshot(tmp_path)
    rc = main(["segment", str(folder)])
    out, err = capsys.readouterr()
    assert rc == EXIT_BAD_INPUT, err
    assert "session.json" in err and "rate_hz" in err, err
    assert len(err.strip().splitlines()) == 1 and not out
    assert _snapshot(tmp_path) == before
