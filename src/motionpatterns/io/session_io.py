"""Session folders on disk: one CSV per sensor and a ``session.json``.

Layout::

    SESSION/
        session.json     {"format_version": "1", "meta": {...}}
        fingers.csv      time, thumb_x, thumb_y, ..., ring_roll
        object.csv       time, x, y, z, azimuth, elevation, roll
        tactile.csv      time, thumb, index, middle, ring, little, palm
        glove.csv        time, thumb_rotation, ..., wrist_yaw

Each CSV's ``time`` is seconds on that sensor's own clock; empty cells are
dropped samples. Only the sensors recorded need to be present.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io._csv import check_time, read_numeric_csv, write_numeric_csv
from motionpatterns.io.atomic import atomic_folder
from motionpatterns.io.format import FORMAT_VERSION, SENSORS, check_rate_hz
from motionpatterns.io.session import Session
from motionpatterns.io.text import read_text
from motionpatterns.jsontypes import json_default

SESSION_JSON = "session.json"


def stream_columns(sensor: str) -> list[str]:
    """CSV columns of a sensor stream, ``time`` first."""
    return [dims.TIME, *SENSORS[sensor].columns()]


def stream_path(source: str | Path | None, sensor: str) -> Path:
    """The file to name in messages about ``sensor``'s stream of a session from ``source``."""
    name = SENSORS[sensor].csv_name if sensor in SENSORS else f"{sensor}.csv"
    if source is None:
        return Path(name)
    p = Path(source)
    if p.is_dir() or p.suffix == "":
        return p / name
    return p


def is_session_folder(path: str | Path) -> bool:
    """True for a folder holding a ``session.json`` or at least one sensor CSV."""
    p = Path(path)
    if not p.is_dir():
        return False
    if (p / SESSION_JSON).is_file():
        return True
    return any((p / s.csv_name).is_file() for s in SENSORS.values())


def check_stream(df: pd.DataFrame, sensor: str, path: str | Path | None) -> pd.DataFrame:
    """Check one in-memory stream; return it as float64 columns in canonical order.

    Raises
    ------
    InputError
        Unknown sensor, missing or unknown column, non-numeric column, no samples,
        or timestamps that are missing or not strictly increasing.
    """
    if sensor not in SENSORS:
        raise InputError(
            f"unknown sensor (expected one of {', '.join(SENSORS)})", path=path, field=sensor
        )
    expected = stream_columns(sensor)
    have = [str(c) for c in df.columns]
    for c in have:
        if c not in expected:
            raise InputError(f"unknown column of sensor '{sensor}'", path=path, field=c)
    for c in expected:
        if c not in have:
            raise InputError(f"missing column of sensor '{sensor}'", path=path, field=c)
    if len(df) == 0:
        raise InputError(f"sensor '{sensor}' has no samples", path=path, line=2)
    out: dict[str, np.ndarray] = {}
    for c in expected:
        try:
            out[c] = np.asarray(df[c].to_numpy(), dtype=float)
        except (TypeError, ValueError):
            raise InputError("column is not numeric", path=path, field=c) from None
    frame = pd.DataFrame(out, columns=expected)
    check_time(frame[dims.TIME].to_numpy(), path)
    return frame


def write_session(session: Session, folder: str | Path, *, overwrite: bool = False) -> Path:
    """Write a session as a folder of per-sensor CSVs and ``session.json``.

    The folder is written under a temporary name next to ``folder`` and renamed
    when complete. ``meta["source"]`` (where a session was read from) is not
    written.

    Parameters
    ----------
    session : Session
        The streams and meta data.
    folder : str or Path
        The session folder to create.
    overwrite : bool
        Replace an existing non-empty folder.

    Returns
    -------
    Path
        ``folder``.

    Raises
    ------
    InputError
        A stream of an unknown sensor, with missing/unknown columns or bad
        timestamps, or meta data that cannot be written as JSON.
    FileExistsError
        ``folder`` exists, is not empty and ``overwrite`` is False.
    """
    folder = Path(folder)
    if not session.streams:
        raise InputError("session has no streams", path=folder)
    frames = {
        name: check_stream(df, name, stream_path(folder, name))
        for name, df in session.streams.items()
    }
    meta = {k: v for k, v in session.meta.items() if k != "source"}
    try:
        text = json.dumps(
            {"format_version": FORMAT_VERSION, "meta": meta},
            indent=2,
            default=json_default,
            allow_nan=True,
        )
    except (TypeError, ValueError) as e:
        raise InputError(
            f"meta cannot be written as JSON ({e})", path=folder / SESSION_JSON
        ) from None
    with atomic_folder(folder, overwrite=overwrite) as tmp:
        (tmp / SESSION_JSON).write_text(text + "\n", encoding="utf-8")
        for name in SENSORS:
            if name in frames:
                write_numeric_csv(frames[name], tmp / SENSORS[name].csv_name)
    return folder


def read_session_meta(folder: str | Path) -> dict[str, Any]:
    """The ``meta`` of a session folder's ``session.json`` (empty without one).

    Raises
    ------
    InputError
        A file that is not UTF-8 JSON holding an object, an unknown key, another
        format version, or bad ``rate_hz`` (see
        :func:`motionpatterns.io.format.check_rate_hz`) or ``clock_offsets_s``.
    """
    p = Path(folder) / SESSION_JSON
    if not p.exists():
        return {}
    text = read_text(p)
    if not text.strip():
        raise InputError("empty file", path=p, line=1)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"invalid JSON ({e.msg})", path=p, line=e.lineno) from None
    if not isinstance(doc, dict):
        raise InputError("must hold a JSON object", path=p, line=1)
    for k in doc:
        if k not in ("format_version", "meta"):
            raise InputError("unknown key (expected format_version, meta)", path=p, field=k)
    version = doc.get("format_version")
    if version is not None and str(version) != FORMAT_VERSION:
        raise InputError(
            f"format version {version!r} is not {FORMAT_VERSION!r}",
            path=p,
            field="format_version",
        )
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise InputError("must be a JSON object", path=p, field="meta")
    if "rate_hz" in meta:
        check_rate_hz(meta["rate_hz"], path=p, field="rate_hz")
    offsets = meta.get("clock_offsets_s")
    if offsets is not None:
        if not isinstance(offsets, dict):
            raise InputError("must be an object sensor -> seconds", path=p, field="clock_offsets_s")
        for s, v in offsets.items():
            if s not in SENSORS:
                raise InputError(f"unknown sensor '{s}'", path=p, field="clock_offsets_s")
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(
                    f"offset of '{s}' must be a finite number of seconds",
                    path=p,
                    field="clock_offsets_s",
                )
    return meta


def read_session(folder: str | Path) -> Session:
    """Read a session folder written by :func:`write_session` (or a recorder).

    Parameters
    ----------
    folder : str or Path
        A folder with ``session.json`` (optional) and one CSV per recorded sensor.

    Returns
    -------
    Session
        Streams as float64 frames (``time`` then the sensor's columns, canonical
        order); ``meta`` from ``session.json`` plus ``meta["source"]``, the folder.

    Raises
    ------
    InputError
        A missing folder, no sensor CSV, a CSV of an unknown sensor, bad JSON, or
        any bad CSV content (see :func:`motionpatterns.io._csv.read_numeric_csv`);
        the message names the file, the line and/or column.
    """
    folder = Path(folder)
    if not folder.exists():
        raise InputError("no such session folder", path=folder)
    if not folder.is_dir():
        raise InputError("not a session folder", path=folder)
    for p in sorted(folder.glob("*.csv")):
        if p.stem not in SENSORS:
            raise InputError(
                f"unknown sensor file (expected {', '.join(s.csv_name for s in SENSORS.values())})",
                path=p,
            )
    meta = read_session_meta(folder)
    streams: dict[str, pd.DataFrame] = {}
    for name, s in SENSORS.items():
        p = folder / s.csv_name
        if p.exists():
            streams[name] = read_numeric_csv(p, stream_columns(name))
    if not streams:
        raise InputError("no sensor CSV in session folder", path=folder)
    meta = dict(meta)
    meta["source"] = str(folder)
    return Session(streams=streams, meta=meta)
