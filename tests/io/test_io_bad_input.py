"""Bad input: one-line InputErrors naming the file and the line or column; nothing written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from io_synthetic import make_session, one_line

from motionpatterns.errors import InputError
from motionpatterns.io import (
    export_csv,
    load_any,
    load_trial,
    read_position_csv,
    read_session,
    save_trial,
    save_trials,
    sync_session,
    write_position_csv,
    write_session,
)


def edit_line(path: Path, lineno: int, edit) -> None:
    lines = path.read_text().splitlines()
    lines[lineno - 1] = edit(lines[lineno - 1])
    path.write_text("\n".join(lines) + "\n")


def test_missing_files(tmp_path) -> None:
    for call in (read_position_csv, read_session, load_trial, load_any):
        with pytest.raises(InputError) as e:
            call(tmp_path / "nope.csv")
        assert str(tmp_path / "nope.csv") in one_line(e)
        assert "no such" in one_line(e)


def test_empty_files(tmp_path, folder) -> None:
    p = tmp_path / "empty.csv"
    p.write_text("")
    with pytest.raises(InputError, match=r"empty\.csv:1: empty file"):
        read_position_csv(p)
    (folder / "glove.csv").write_text("")
    with pytest.raises(InputError, match=r"glove\.csv:1: empty file"):
        read_session(folder)
    nc = tmp_path / "empty.nc"
    nc.write_bytes(b"")
    with pytest.raises(InputError, match=r"empty\.nc: empty file"):
        load_trial(nc)


def test_unknown_and_missing_columns(folder) -> None:
    p = folder / "object.csv"
    text = p.read_text()
    edit_line(p, 1, lambda h: h.replace(",roll", ",rol"))
    with pytest.raises(InputError) as e:
        read_session(folder)
    assert f"{p}:1: field 'rol': unknown column" in one_line(e)
    p.write_text(text)
    lines = [",".join(line.split(",")[:-1]) for line in text.splitlines()]
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as e:
        read_session(folder)
    assert f"{p}:1: field 'roll': missing column" in one_line(e)


def test_duplicated_column(folder) -> None:
    p = folder / "tactile.csv"
    edit_line(p, 1, lambda h: h.replace(",palm", ",thumb"))
    with pytest.raises(InputError, match=r"tactile\.csv:1: field 'thumb': duplicated"):
        read_session(folder)


def test_non_numeric_cell(folder) -> None:
    p = folder / "fingers.csv"
    edit_line(p, 7, lambda line: line.split(",", 3)[0] + ",1,2,abc," + line.split(",", 4)[4])
    with pytest.raises(InputError) as e:
        read_session(folder)
    assert one_line(e) == f"{p}:7: field 'thumb_z': non-numeric value 'abc'"


def test_infinite_cell(folder) -> None:
    p = folder / "glove.csv"
    edit_line(p, 4, lambda line: line.rsplit(",", 1)[0] + ",inf")
    with pytest.raises(InputError, match=r"glove\.csv:4: field 'wrist_yaw': infinite"):
        read_session(folder)


def test_too_many_fields(folder) -> None:
    p = folder / "glove.csv"
    edit_line(p, 5, lambda line: line + ",3")
    with pytest.raises(InputError, match=r"glove\.csv:5: row has more fields"):
        read_session(folder)


@pytest.mark.parametrize(
    ("shift", "what"), [(0.0, "duplicated timestamp"), (-1.0, "timestamp goes backwards")]
)
def test_bad_timestamps(folder, shift, what) -> None:
    p = folder / "tactile.csv"
    prev = float(p.read_text().splitlines()[9].split(",")[0])
    edit_line(p, 11, lambda line: f"{prev + shift!r}," + line.split(",", 1)[1])
    with pytest.raises(InputError) as e:
        read_session(folder)
    assert one_line(e).startswith(f"{p}:11: field 'time': {what}")


def test_missing_timestamp(folder) -> None:
    p = folder / "object.csv"
    edit_line(p, 3, lambda line: "," + line.split(",", 1)[1])
    with pytest.raises(InputError, match=r"object\.csv:3: field 'time': missing timestamp"):
        read_session(folder)


def test_sensor_without_samples(folder) -> None:
    p = folder / "glove.csv"
    p.write_text(p.read_text().splitlines()[0] + "\n")
    with pytest.raises(InputError, match=r"glove\.csv:2: no samples"):
        read_session(folder)


def test_unknown_sensor_file_and_no_sensor(tmp_path, folder) -> None:
    (folder / "eyes.csv").write_text("time,x\n0,1\n")
    with pytest.raises(InputError, match=r"eyes\.csv: unknown sensor file"):
        read_session(folder)
    (tmp_path / "nothing").mkdir()
    with pytest.raises(InputError, match="no sensor CSV"):
        read_session(tmp_path / "nothing")


def test_bad_session_json(folder) -> None:
    (folder / "session.json").write_text('{"meta": {"task": "x",}\n}')
    with pytest.raises(InputError, match=r"session\.json:1: invalid JSON"):
        read_session(folder)
    (folder / "session.json").write_text('{"meta": {"clock_offsets_s": {"fingers": "a"}}}')
    with pytest.raises(InputError, match=r"session\.json: field 'clock_offsets_s'"):
        read_session(folder)


def test_long_nan_run(folder) -> None:
    p = folder / "object.csv"
    lines = p.read_text().splitlines()
    for k in range(20, 60):
        parts = lines[k].split(",")
        parts[2] = ""
        lines[k] = ",".join(parts)
    p.write_text("\n".join(lines) + "\n")
    t0 = float(lines[19].split(",")[0])
    with pytest.raises(InputError) as e:
        sync_session(read_session(folder))
    msg = one_line(e)
    assert msg.startswith(f"{p}:21: field 'y': NaN run of ")
    assert f"from t={t0:.6g} s" in msg


@pytest.mark.parametrize(
    ("header", "match"),
    [
        ("time", "wrong number of columns: 1"),
        ("time,y", "field 'y': unknown column"),
        ("time,x,y,z,w", "wrong number of columns: 5"),
        ("time,x,q", "field 'q': unknown column"),
        ("time,y,x", "field 'y': columns out of order"),
    ],
)
def test_position_header(tmp_path, header, match) -> None:
    p = tmp_path / "pos.csv"
    p.write_text(header + "\n0,1,2\n")
    with pytest.raises(InputError, match=match) as e:
        read_position_csv(p)
    assert one_line(e).startswith(f"{p}:1: ")


def test_position_non_numeric(tmp_path) -> None:
    p = tmp_path / "pos.csv"
    p.write_text("time,x,y\n0,1,2\n0.1,1,2\n0.2,x1,2\n")
    with pytest.raises(InputError) as e:
        read_position_csv(p)
    assert one_line(e) == f"{p}:4: field 'x': non-numeric value 'x1'"


def test_netcdf_not_a_trial(tmp_path) -> None:
    p = tmp_path / "other.nc"
    xr.Dataset({"a": ("n", np.arange(3.0))}).to_netcdf(p, engine="netcdf4")
    with pytest.raises(InputError, match=r"other\.nc: field 'task': missing trial attribute"):
        load_trial(p)
    q = tmp_path / "notrial.nc"
    xr.Dataset(
        {"a": ("time", np.arange(3.0))},
        coords={"time": [0.0, 1, 2]},
        attrs={"task": "t", "subject": "s", "trial_id": "1", "format_version": "1"},
    ).to_netcdf(q, engine="netcdf4")
    with pytest.raises(InputError, match=r"notrial\.nc: field 'position'"):
        load_trial(q)


def test_netcdf_truncated_and_garbage(tmp_path) -> None:
    ds = sync_session(make_session(duration=0.5))
    good = save_trial(ds, tmp_path / "good.nc")
    bad = tmp_path / "cut.nc"
    bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    for p in (bad, tmp_path / "text.nc"):
        if p.name == "text.nc":
            p.write_text("time,x,y\n0,1,2\n")
        with pytest.raises(InputError) as e:
            load_trial(p)
        assert one_line(e).startswith(f"{p}: not a NetCDF-4 file")


def no_files_like(path: Path) -> bool:
    if path.exists():
        return False
    return not path.parent.exists() or not [q for q in path.parent.iterdir() if path.name in q.name]


def test_nothing_written_on_error(tmp_path) -> None:
    ds = sync_session(make_session(duration=0.5))
    bad = ds.copy()
    del bad.attrs["task"]
    target = tmp_path / "out" / "t.nc"
    with pytest.raises(InputError, match="'task'"):
        save_trial(bad, target)
    assert no_files_like(target)
    with pytest.raises(InputError, match="'task'"):
        save_trials([ds, bad], target)
    assert no_files_like(target)
    unstorable = ds.copy()
    unstorable.attrs["flag"] = True
    with pytest.raises(InputError, match="'flag'"):
        save_trial(unstorable, target)
    assert no_files_like(target)

    s = make_session(duration=0.5)
    s.streams["glove"] = s.streams["glove"].drop(columns="palm_arch")
    with pytest.raises(InputError, match=r"glove\.csv: field 'palm_arch'"):
        write_session(s, tmp_path / "sess")
    assert no_files_like(tmp_path / "sess")

    with pytest.raises(InputError):
        export_csv(bad, tmp_path / "exp")
    assert no_files_like(tmp_path / "exp")
    with pytest.raises(InputError):
        write_position_csv(bad, tmp_path / "p.csv")
    assert no_files_like(tmp_path / "p.csv")


def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch) -> None:
    ds = sync_session(make_session(duration=0.5))
    target = tmp_path / "t.nc"

    def broken(self, path, *args, **kwargs):
        Path(path).write_bytes(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken)
    with pytest.raises(OSError, match="disk full"):
        save_trial(ds, target)
    assert no_files_like(target)
    monkeypatch.undo()
    old = save_trial(ds, target).read_bytes()
    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken)
    with pytest.raises(OSError):
        save_trial(ds.isel(time=slice(0, 10)), target)
    assert target.read_bytes() == old
