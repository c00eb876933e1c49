"""Hostile input files: each refused with one InputError naming the file and the problem."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from io_synthetic import make_session, one_line

from motionpatterns.errors import InputError
from motionpatterns.io import (
    load_any,
    load_trial,
    read_position_csv,
    read_session,
    sync_session,
    write_session,
)
from motionpatterns.io.format import MAX_RATE_HZ, MAX_SAMPLES
from motionpatterns.simulate.write import write_simulated

VALID = "time,x,y\n0,1,2\n0.01,1.5,2.5\n0.02,2,3\n"


@pytest.mark.parametrize(
    ("content", "line"),
    [
        (b"time,x,y\n\xff\xfe\x00\x01,1,2\n", 2),
        (VALID.encode("utf-16"), None),
        (b"time,x,y\n0,1,2\n0.01,1\xe9,2\n", 3),
        (b"time,x,y\n0,1,2\x00\n", 2),
    ],
    ids=["binary", "utf-16", "latin-1", "nul"],
)
def test_position_csv_not_utf8(tmp_path, content, line) -> None:
    p = tmp_path / "bad.csv"
    p.write_bytes(content)
    with pytest.raises(InputError) as e:
        read_position_csv(p)
    where = f"{p}:{line}: " if line else f"{p}: "
    assert one_line(e).startswith(where)
    assert "not UTF-8 text" in one_line(e) or "not a text file" in one_line(e)


def test_utf8_bom_is_accepted(tmp_path) -> None:
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbf" + VALID.encode())
    assert read_position_csv(p).sizes["time"] == 3


def test_sensor_csv_not_utf8(folder) -> None:
    p = folder / "tactile.csv"
    p.write_bytes(p.read_text().encode("utf-16"))
    with pytest.raises(InputError) as e:
        read_session(folder)
    assert one_line(e).startswith(f"{p}: not UTF-8 text")


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b'{"meta": {"operator": "J\xf6rg"}}', "not UTF-8 text"),
        ('{"meta": {}}'.encode("utf-16"), "not UTF-8 text"),
        (b"[1, 2]", "must hold a JSON object"),
        (b'"text"', "must hold a JSON object"),
        (b"{meta: 1}", "invalid JSON"),
    ],
)
def test_session_json_not_utf8_or_not_object(folder, content, problem) -> None:
    p = folder / "session.json"
    p.write_bytes(content)
    with pytest.raises(InputError) as e:
        read_session(folder)
    assert one_line(e).startswith(str(p))
    assert problem in one_line(e)


def test_session_json_meta_utf8_is_read(folder) -> None:
    p = folder / "session.json"
    doc = json.loads(p.read_text())
    doc["meta"]["operator"] = "Jörg"
    p.write_text(json.dumps(doc, ensure_ascii=False), encoding="utf-8")
    assert read_session(folder).meta["operator"] == "Jörg"


def _rows(n: int, x=lambda i: i * 0.1) -> str:
    return "time,x,y,z\n" + "".join(f"{i * 0.01},{x(i)},{i * 0.2},1\n" for i in range(n))


@pytest.mark.parametrize("value", ["1e300", "-2e13", "1.7976931348623157e308"])
def test_absurd_magnitude_refused(tmp_path, value) -> None:
    p = tmp_path / "huge.csv"
    p.write_text(_rows(20, lambda i: value if i == 5 else i * 0.1))
    with pytest.raises(InputError) as e:
        read_position_csv(p)
    assert one_line(e).startswith(f"{p}:7: field 'x': value ")
    assert "beyond" in one_line(e)


def test_large_but_sane_values_are_read(tmp_path) -> None:
    p = tmp_path / "far.csv"
    p.write_text(_rows(20, lambda i: 1e9 + i))
    assert float(read_position_csv(p)["position"].max()) == pytest.approx(1e9 + 19)


def test_absurd_magnitude_in_sensor_csv(folder) -> None:
    p = folder / "glove.csv"
    lines = p.read_text().splitlines()
    cells = lines[3].split(",")
    cells[2] = "-1e200"
    lines[3] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as e:
        read_session(folder)
    assert one_line(e).startswith(f"{p}:4: field '{lines[0].split(',')[2]}': value '-1e200'")


def test_absurd_magnitude_in_netcdf(tmp_path) -> None:
    p = tmp_path / "huge.csv"
    p.write_text(_rows(20))
    ds = read_position_csv(p)
    ds["position"][3, 0] = 1e300
    nc = tmp_path / "huge.nc"
    ds.to_netcdf(nc)
    with pytest.raises(InputError) as e:
        load_trial(nc)
    assert one_line(e).startswith(f"{nc}: field 'position': infinite value or a magnitude")


def _set_meta(folder: Path, key: str, raw: str) -> Path:
    """Set ``meta[key]`` of the folder's session.json to the JSON text ``raw``."""
    p = folder / "session.json"
    doc = json.loads(p.read_text())
    doc["meta"][key] = "@@"
    p.write_text(json.dumps(doc).replace('"@@"', raw))
    return p


@pytest.mark.parametrize("raw", ['"fast"', '"120"', "0", "-120", "NaN", "Infinity", "1e7", "true"])
def test_session_rate_hz_validated(folder, raw) -> None:
    p = _set_meta(folder, "rate_hz", raw)
    for call in (read_session, load_any):
        with pytest.raises(InputError) as e:
            call(folder)
        assert one_line(e).startswith(f"{p}: field 'rate_hz': must be a number")
        assert f"(0, {MAX_RATE_HZ:g}]" in one_line(e)


@pytest.mark.parametrize("rate", [120, 1000.5, MAX_RATE_HZ])
def test_session_rate_hz_in_range_is_used(tmp_path, rate) -> None:
    folder = write_session(make_session(duration=0.2), tmp_path / "sess")
    _set_meta(folder, "rate_hz", json.dumps(rate))
    assert load_any(folder)[0].attrs["rate_hz"] == rate


@pytest.mark.parametrize("rate", [0.0, -1.0, math.nan, math.inf, 1e7, "120"])
def test_sync_rate_validated(rate) -> None:
    with pytest.raises(InputError, match=r"field 'rate_hz': must be a number .* \(0, 10000\]"):
        sync_session(make_session(duration=0.2), rate_hz=rate)


def test_sync_refuses_a_huge_timeline(tmp_path) -> None:
    session = make_session(duration=0.2, sensors=("fingers",), meta_offsets=False, phases=False)
    df = session.streams["fingers"]
    df.loc[len(df)] = df.iloc[-1]
    df.loc[len(df) - 1, "time"] = 2e6
    folder = write_session(session, tmp_path / "long")
    with pytest.raises(InputError) as e:
        load_any(folder)
    assert one_line(e).startswith(f"{folder}: field 'time': the common timeline (2e+06 s")
    assert f"more than {MAX_SAMPLES:,}" in one_line(e)


def test_position_csv_refuses_a_huge_resampled_clock(tmp_path) -> None:
    p = tmp_path / "sparse.csv"
    p.write_text("time,x,y\n0,1,2\n0.1,1,3\n0.2,2,3\n1e9,4,4\n")
    with pytest.raises(InputError) as e:
        read_position_csv(p)
    assert one_line(e).startswith(f"{p}: field 'time': the uniform clock of irregular timestamps")
    assert f"more than {MAX_SAMPLES:,}" in one_line(e)


def test_irregular_csv_with_one_complete_row_is_read(tmp_path) -> None:
    """Irregular timestamps and a single row with every axis: the other points are filled."""
    p = tmp_path / "one_complete.csv"
    p.write_bytes(b"time,x,y\n0.0000,,0.740\n0.08\n0.0900,1.110,2.220\n")
    ds = read_position_csv(p)
    assert ds["position_filled"].values.tolist() == [True, True, False]
    np.testing.assert_allclose(ds["position"].values[-1], [1.11, 2.22])


def test_simulate_refuses_a_rate_before_writing(tmp_path) -> None:
    out = tmp_path / "sim"
    with pytest.raises(InputError, match="field 'rate_hz'"):
        write_simulated(out, tasks=["pick_and_lift"], subjects=1, trials=1, rate_hz=1e7)
    assert not out.exists()
