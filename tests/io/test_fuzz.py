"""Fuzzing the readers: whatever the bytes, the only error is a one-line MotionPatternsError.

Generated inputs: random bytes, and valid position CSVs, sensor CSVs and
``session.json`` files mutated (lines deleted, duplicated, swapped or cut, cells
replaced by random text or by huge, NaN or empty values, columns added or
dropped, other encodings, stray bytes). Every call must end in a result or a
:class:`~motionpatterns.errors.MotionPatternsError` naming the file, without a
warning, within :data:`MAX_CALL_S`.

The slow tests draw 3,800 inputs in all (3,000 position CSVs, 800 session
folders; about 20 s on one core); with the 700 model files of
``tests/model/test_io_fuzz.py`` the readers get 4,500. The quick one draws 300.
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from io_synthetic import make_session

from motionpatterns.errors import MotionPatternsError
from motionpatterns.io import load_any, read_position_csv, read_session, write_session

#: longest a reader may take on one small generated input (seconds; generous for busy CI)
MAX_CALL_S = 5.0

FUZZ = settings(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[
        HealthCheck.function_scoped_fixture,
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
    ],
)

#: cell values that readers get wrong: huge, tiny, non-finite, empty, odd spellings
ODD_CELLS = [
    "",
    " ",
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-Infinity",
    "1e300",
    "-1e308",
    "1.8e308",
    "1e12",
    "1e13",
    "1e-320",
    "0",
    "-0",
    "0x10",
    "1_000",
    "1,5",
    '"1"',
    '"',
    "None",
    "null",
    "true",
    "1e",
    "--1",
    "\t3",
    "é",
    "\u2028",
    "\x00",
]

cells = st.one_of(
    st.sampled_from(ODD_CELLS),
    st.text(max_size=12),
    st.floats().map(repr),
    st.integers(-(10**20), 10**20).map(str),
)


def _position_text(n: int, ndim: int, irregular: bool) -> str:
    header = ["time", "x", "y", "z"][: ndim + 1]
    rows = []
    t = 0.0
    for i in range(n):
        rows.append([f"{t:.4f}", *(f"{(i + 1) * (j + 1) * 0.37:.3f}" for j in range(ndim))])
        t += 0.01 * (1 + 7 * (i % 3 == 0)) if irregular else 0.01
    return "\n".join([",".join(header), *(",".join(r) for r in rows)]) + "\n"


#: valid position CSVs to start from: 2-D and 3-D, 1 to 40 rows, regular or irregular
POSITION_TEXTS = [
    _position_text(n, ndim, irregular)
    for n in (1, 2, 3, 12, 40)
    for ndim in (2, 3)
    for irregular in (False, True)
]


@st.composite
def mutated(draw: st.DrawFn, text: str) -> bytes:
    """``text`` with a few random edits, encoded in a random encoding."""
    lines = text.splitlines()
    for _ in range(draw(st.integers(0, 4))):
        op = draw(
            st.sampled_from(
                ["delete", "duplicate", "swap", "cell", "cell", "insert", "cut", "columns", "blank"]
            )
        )
        if not lines:
            lines = [draw(st.text(max_size=30))]
        i = draw(st.integers(0, len(lines) - 1))
        if op == "delete":
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "cell":
            parts = lines[i].split(",")
            parts[draw(st.integers(0, len(parts) - 1))] = draw(cells)
            lines[i] = ",".join(parts)
        elif op == "insert":
            lines.insert(i, ",".join(draw(st.lists(cells, max_size=6))))
        elif op == "cut":
            lines[i] = lines[i][: draw(st.integers(0, len(lines[i])))]
        elif op == "columns":
            parts = lines[i].split(",")
            if draw(st.booleans()) and len(parts) > 1:
                del parts[draw(st.integers(0, len(parts) - 1))]
            else:
                parts.append(draw(cells))
            lines[i] = ",".join(parts)
        else:
            lines.insert(i, "")
    end = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    out = end.join(lines) + draw(st.sampled_from([end, "", end * 3]))
    encoding = draw(st.sampled_from(["utf-8"] * 6 + ["utf-8-sig", "utf-16", "latin-1", "cp1252"]))
    data = out.encode(encoding, errors="replace")
    if draw(st.integers(0, 9)) == 0:  # stray bytes somewhere
        k = draw(st.integers(0, len(data)))
        data = data[:k] + draw(st.binary(min_size=1, max_size=8)) + data[k:]
    return data


def check_call(call: Callable[[Path], object], path: Path, named: Path) -> None:
    """``call(path)`` returns, or raises a one-line MotionPatternsError naming ``named``."""
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            call(path)
        except MotionPatternsError as e:
            msg = str(e)
            assert "\n" not in msg, msg
            assert str(named) in msg, msg
    took = time.perf_counter() - start
    assert took < MAX_CALL_S, f"{took:.2f} s"


def fuzz_position_csv(tmp_path: Path, n: int):
    """A test of ``read_position_csv`` on ``n`` mutated CSVs or random bytes."""
    p = tmp_path / "trial.csv"
    inputs = st.one_of(
        st.sampled_from(POSITION_TEXTS).flatmap(mutated),
        st.sampled_from(POSITION_TEXTS).flatmap(mutated),
        st.sampled_from(POSITION_TEXTS).flatmap(mutated),
        st.binary(max_size=200),
        st.tuples(st.sampled_from([b"time,x,y\n", b"time,x,y,z\n"]), st.binary(max_size=120)).map(
            b"".join
        ),
    )

    @settings(FUZZ, max_examples=n)
    @given(data=inputs)
    def run(data: bytes) -> None:
        p.write_bytes(data)
        check_call(read_position_csv, p, p)

    return run


@pytest.fixture(scope="module")
def session_template(tmp_path_factory) -> dict[str, str]:
    """The files of a small valid session folder (fingers and tactile, 0.1 s), by name."""
    session = make_session(duration=0.1, sensors=("fingers", "tactile"))
    session.meta["rate_hz"] = 100.0
    folder = write_session(session, tmp_path_factory.mktemp("template") / "sess")
    return {p.name: p.read_text() for p in folder.iterdir()}


JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(),
    st.sampled_from([1e7, 0, -1, 1e300, "fast", "120", [], {}, [1, 2], {"fingers": "x"}]),
    st.text(max_size=10),
)


@st.composite
def session_json(draw: st.DrawFn, text: str) -> bytes:
    """A ``session.json`` with meta values replaced, keys added or dropped, or text mutated."""
    if draw(st.integers(0, 3)) == 0:
        return draw(mutated(text))
    doc = json.loads(text)
    meta = doc["meta"]
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from([*meta, "rate_hz", "clock_offsets_s", "phases_true", "x"]))
        if draw(st.integers(0, 4)) == 0:
            meta.pop(key, None)
        elif key == "clock_offsets_s" and isinstance(meta.get(key), dict) and draw(st.booleans()):
            sensor = draw(st.sampled_from(["fingers", "tactile", "glove", "moon"]))
            meta[key][sensor] = draw(JSON_VALUES)
        elif key == "phases_true" and isinstance(meta.get(key), list) and meta[key]:
            phase = dict(meta[key][0])
            phase[draw(st.sampled_from(["name", "start", "end", "x"]))] = draw(JSON_VALUES)
            meta[key][draw(st.integers(0, len(meta[key]) - 1))] = phase
        else:
            meta[key] = draw(JSON_VALUES)
    if draw(st.integers(0, 9)) == 0:
        doc[draw(st.sampled_from(["format_version", "meta", "extra"]))] = draw(JSON_VALUES)
    return json.dumps(doc, allow_nan=True).encode()


def fuzz_session(tmp_path: Path, template: dict[str, str], n: int):
    """A test of ``read_session`` and ``load_any`` on ``n`` folders with one file mutated."""
    folder = tmp_path / "sess"
    folder.mkdir()
    names = sorted(template)

    @st.composite
    def folders(draw: st.DrawFn) -> tuple[str, bytes | None]:
        name = draw(st.sampled_from([*names, "session.json", "session.json"]))
        if draw(st.integers(0, 19)) == 0:
            return name, None  # the file is missing
        if name == "session.json":
            return name, draw(session_json(template[name]))
        if draw(st.integers(0, 9)) == 0:
            return name, draw(st.binary(max_size=200))
        return name, draw(mutated(template[name]))

    @settings(FUZZ, max_examples=n)
    @given(change=folders(), synchronise=st.integers(0, 3))
    def run(change: tuple[str, bytes | None], synchronise: int) -> None:
        for name, text in template.items():
            (folder / name).write_text(text)
        name, data = change
        if data is None:
            (folder / name).unlink()
        else:
            (folder / name).write_bytes(data)
        # synchronising costs a few times more than reading: one input in four
        check_call(load_any if synchronise == 0 else read_session, folder, folder)

    return run


def test_fuzz_quick(tmp_path, session_template) -> None:
    (tmp_path / "csv").mkdir()
    fuzz_position_csv(tmp_path / "csv", 200)()
    fuzz_session(tmp_path, session_template, 100)()


@pytest.mark.slow
def test_fuzz_position_csv(tmp_path) -> None:
    fuzz_position_csv(tmp_path, 3000)()


@pytest.mark.slow
def test_fuzz_session_folder(tmp_path, session_template) -> None:
    fuzz_session(tmp_path, session_template, 800)()
