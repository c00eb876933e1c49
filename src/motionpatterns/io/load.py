"""Read trials from whatever is on disk, and export them as CSV."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io._attrs import attrs_to_meta
from motionpatterns.io.format import SENSORS, is_position_only, sensors_in, validate_trial
from motionpatterns.io.netcdf import load_trials
from motionpatterns.io.positions import read_position_csv, write_position_csv
from motionpatterns.io.session import Session
from motionpatterns.io.session_io import (
    is_session_folder,
    read_session,
    stream_columns,
    write_session,
)
from motionpatterns.io.sync import sync_session
from motionpatterns.io.truth import phases_from_truth

DEFAULT_RATE_HZ = 120.0


def load_session(
    folder: str | Path,
    *,
    rate_hz: float | None = None,
    max_gap_s: float = 0.1,
    clock_offsets: str | Mapping[str, float] = "meta",
    despike: bool = True,
) -> xr.Dataset:
    """Read and synchronise a session folder.

    ``rate_hz`` defaults to ``meta["rate_hz"]`` of the session, else 120 Hz.
    """
    session = read_session(folder)
    rate = rate_hz if rate_hz is not None else float(session.meta.get("rate_hz", DEFAULT_RATE_HZ))
    return sync_session(
        session, rate, max_gap_s=max_gap_s, clock_offsets=clock_offsets, despike=despike
    )


def load_any(
    path: str | Path,
    *,
    rate_hz: float | None = None,
    max_gap_s: float = 0.1,
    clock_offsets: str | Mapping[str, float] = "meta",
    despike: bool = True,
) -> list[xr.Dataset]:
    """Read every trial at ``path``.

    Parameters
    ----------
    path : str or Path
        A ``.nc`` file (one trial or a set), a session folder (``session.json``
        or sensor CSVs; read and synchronised), a position CSV, or a folder of
        these and of folders of these (one level down), read in sorted order.
        Hidden files and other file types in folders are skipped.
    rate_hz, max_gap_s, clock_offsets, despike
        Passed to :func:`motionpatterns.io.sync.sync_session` for sessions
        (``rate_hz`` defaults to the session's ``meta["rate_hz"]``, else 120);
        ``max_gap_s`` also applies to position CSVs.

    Returns
    -------
    list of xarray.Dataset
        The trials.

    Raises
    ------
    InputError
        A missing path, an unsupported file, a folder without trials, or any bad
        content of the files read.
    """
    opts: dict[str, Any] = {
        "rate_hz": rate_hz,
        "max_gap_s": max_gap_s,
        "clock_offsets": clock_offsets,
        "despike": despike,
    }
    p = Path(path)
    if not p.exists():
        raise InputError("no such file or folder", path=p)
    if p.is_dir():
        if is_session_folder(p):
            return [load_session(p, **opts)]
        out = _load_folder(p, opts)
        if not out:
            raise InputError("no trials found (.nc, .csv or session folders)", path=p)
        return out
    trials = _load_file(p, opts)
    if trials is None:
        raise InputError("unsupported file type (expected .nc or .csv)", path=p)
    return trials


def load_one(path: str | Path) -> xr.Dataset:
    """The one trial at ``path`` (:func:`load_any`); an :class:`InputError` when it holds
    none or several. Its ``source`` attribute names the file, so errors about it do."""
    trials = load_any(path)
    if len(trials) != 1:
        raise InputError(f"expected one trial, found {len(trials)}", path=path)
    trial = trials[0]
    if not trial.attrs.get("source"):  # NetCDF trials: errors about the trial name its file
        trial.attrs["source"] = str(path)
    return trial


def _load_file(p: Path, opts: dict) -> list[xr.Dataset] | None:
    suffix = p.suffix.lower()
    if suffix == ".nc":
        return load_trials(p)
    if suffix == ".csv":
        return [read_position_csv(p, max_gap_s=opts["max_gap_s"])]
    return None


def trial_sources(path: str | Path) -> list[Path]:
    """The files and session folders :func:`load_any` reads at ``path``, in its order.

    ``path`` itself for a file or a session folder; for a folder, its ``.nc`` and
    ``.csv`` files and session folders, and those of its folders (one level
    down), sorted, hidden entries skipped. A ``.nc`` file may hold several
    trials.
    """
    p = Path(path)
    if not p.is_dir() or is_session_folder(p):
        return [p]
    return _folder_sources(p, 0)


def _folder_sources(folder: Path, depth: int) -> list[Path]:
    out: list[Path] = []
    for child in sorted(folder.iterdir()):
        if child.name.startswith("."):
            continue
        if child.is_dir():
            if is_session_folder(child):
                out.append(child)
            elif depth == 0:
                out += _folder_sources(child, depth + 1)
        elif child.suffix.lower() in (".nc", ".csv"):
            out.append(child)
    return out


def _load_folder(folder: Path, opts: dict) -> list[xr.Dataset]:
    out: list[xr.Dataset] = []
    for source in _folder_sources(folder, 0):
        if source.is_dir():
            out.append(load_session(source, **opts))
        else:
            out += _load_file(source, opts) or []
    return out


def session_from_trial(ds: xr.Dataset) -> Session:
    """The session of a multi-sensor trial, every stream on the common timeline.

    The streams' ``time`` is the trial's time, ``meta["clock_offsets_s"]`` is 0
    for every sensor, ``meta["phases_true"]`` is rebuilt from the truth variables
    and the other attributes (``rate_hz`` included) become meta data.
    Variables that belong to no sensor and the flags are not part of a session.
    """
    validate_trial(ds)
    if is_position_only(ds):
        raise InputError("position-only trial has no sensor streams", path=ds.attrs.get("source"))
    t = ds[dims.TIME].values.astype(float)
    streams: dict[str, pd.DataFrame] = {}
    for name in sensors_in(ds):
        sensor = SENSORS[name]
        cols: dict[str, object] = {dims.TIME: t}
        for v in sensor.variables:
            arr = ds[v.name].transpose(dims.TIME, *v.dims).values.reshape(t.size, -1)
            for j, c in enumerate(v.columns()):
                cols[c] = arr[:, j]
        streams[name] = pd.DataFrame(cols)[stream_columns(name)]
    meta = attrs_to_meta(dict(ds.attrs))
    meta["clock_offsets_s"] = {name: 0.0 for name in streams}
    phases = phases_from_truth(ds)
    if phases:
        meta["phases_true"] = phases
    return Session(streams=streams, meta=meta)


def export_csv(ds: xr.Dataset, folder_or_path: str | Path, *, overwrite: bool = False) -> Path:
    """Export a trial as CSV.

    Parameters
    ----------
    ds : xarray.Dataset
        A trial.
    folder_or_path : str or Path
        For a multi-sensor trial, the session folder to create (see
        :func:`session_from_trial`; :func:`load_any` reads it back to the same
        values). For a position-only trial, a ``.csv`` path, or a folder in which
        ``<trial_id>.csv`` is written.
    overwrite : bool
        Replace an existing non-empty session folder.

    Returns
    -------
    Path
        The session folder or CSV file written.
    """
    p = Path(folder_or_path)
    validate_trial(ds)
    if is_position_only(ds):
        target = p if p.suffix.lower() == ".csv" else p / f"{ds.attrs['trial_id']}.csv"
        return write_position_csv(ds, target)
    return write_session(session_from_trial(ds), p, overwrite=overwrite)
