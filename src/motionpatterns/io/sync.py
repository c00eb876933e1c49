"""Merge the streams of a session onto one common timeline.

Each sensor stamps its samples with its own clock. :func:`sync_session` removes
each clock's offset, resamples every channel linearly onto a common timeline at
``rate_hz`` that starts at the trial start (true time 0) and ends at the latest
time all sensors cover, fills short runs of dropped samples, removes magnetic
distortion spikes from the tracker paths, and returns one trial
(:mod:`motionpatterns.io.format`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io._attrs import default_attrs, meta_to_attrs, to_json
from motionpatterns.io._gaps import (
    Gap,
    detect_spikes,
    find_gaps,
    inside,
    native_period,
    runs,
)
from motionpatterns.io.format import (
    FORMAT_VERSION,
    SENSORS,
    Sensor,
    check_rate_hz,
    check_samples,
    validate_trial,
)
from motionpatterns.io.session import Session
from motionpatterns.io.session_io import SESSION_JSON, check_stream, stream_path
from motionpatterns.io.truth import phase_truth_variables

#: variables of the magnetic tracker, checked for distortion spikes
TRACKER_VARIABLES = (dims.FINGER_POSITION, dims.OBJECT_POSITION)
#: offset methods recorded in the ``offset_method`` attribute
OFFSET_METHODS = ("meta", "estimate", "given", "corrected")
#: largest error of a measured clock offset that is corrected (seconds); a larger one is refused
MAX_CLOCK_CORRECTION_S = 0.5


def _offsets(
    frames: dict[str, pd.DataFrame],
    meta: dict[str, Any],
    clock_offsets: str | Mapping[str, float],
    source: str | Path | None,
) -> dict[str, tuple[float, str]]:
    """Offset (seconds) and method of each sensor's clock."""
    first = {name: float(df[dims.TIME].iloc[0]) for name, df in frames.items()}
    json_path = Path(source) / SESSION_JSON if source is not None else None
    out: dict[str, tuple[float, str]] = {}
    if isinstance(clock_offsets, str):
        if clock_offsets == "estimate":
            return {name: (t0, "estimate") for name, t0 in first.items()}
        if clock_offsets != "meta":
            raise InputError(
                f"clock_offsets must be 'meta', 'estimate' or a dict, got {clock_offsets!r}",
                field="clock_offsets",
            )
        given = meta.get("clock_offsets_s") or {}
        if not isinstance(given, Mapping):
            raise InputError("must map sensor to seconds", path=json_path, field="clock_offsets_s")
        for name, t0 in first.items():
            if name in given:
                out[name] = (_finite(given[name], name, json_path, "clock_offsets_s"), "meta")
            else:
                out[name] = (t0, "estimate")
        return out
    if not isinstance(clock_offsets, Mapping):
        raise InputError("must be 'meta', 'estimate' or a dict", field="clock_offsets")
    for name in frames:
        if name not in clock_offsets:
            raise InputError(f"no offset given for sensor '{name}'", field="clock_offsets")
        out[name] = (_finite(clock_offsets[name], name, None, "clock_offsets"), "given")
    return out


def _check_offsets(
    frames: dict[str, pd.DataFrame],
    offsets: dict[str, tuple[float, str]],
    source: str | Path | None,
) -> tuple[dict[str, tuple[float, str]], list[dict]]:
    """Measured offsets checked against the recording protocol, corrected where wrong.

    The server starts and stops every sensor at once, so on the common clock
    every stream starts and ends with the finger tracker's, to within a couple of
    samples. A sensor whose stream starts *and* ends later (or earlier) by the
    same amount has a wrong measured offset: it is corrected by that amount when
    it is at most :data:`MAX_CLOCK_CORRECTION_S`, and refused, naming the sensor
    and the offset, when it is more. (A stream that only starts late has dropped
    samples, a gap.) Offsets that were not measured (``estimate``, ``given``) are
    left as they are.
    """
    ref = frames["fingers"][dims.TIME]
    ref_start = float(ref.iloc[0]) - offsets["fingers"][0]
    ref_end = float(ref.iloc[-1]) - offsets["fingers"][0]
    ref_period = native_period(ref.to_numpy())
    out = dict(offsets)
    corrections: list[dict] = []
    for name, df in frames.items():
        off, method = offsets[name]
        if name == "fingers" or method != "meta":
            continue
        t = df[dims.TIME].to_numpy()
        tol = 2.0 * max(native_period(t), ref_period) + 0.01
        d_start = float(t[0]) - off - ref_start
        d_end = float(t[-1]) - off - ref_end
        if abs(d_start) <= tol or abs(d_end - d_start) > tol:
            continue  # on time, or a gap at one end only
        shift = 0.5 * (d_start + d_end)
        if abs(shift) > MAX_CLOCK_CORRECTION_S:
            raise InputError(
                f"sensor '{name}' runs {shift:+.3f} s from the finger tracker on the common "
                f"clock (start and end alike): its measured clock offset {off:.6g} s is wrong by "
                f"more than {MAX_CLOCK_CORRECTION_S:g} s",
                path=Path(source) / SESSION_JSON if source is not None else None,
                field=f"clock_offsets_s.{name}",
            )
        out[name] = (off + shift, "corrected")
        corrections.append({"sensor": name, "measured_s": off, "correction_s": shift})
    return out, corrections


def _finite(value: Any, sensor: str, path: Path | None, field: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if isinstance(value, bool) or not math.isfinite(x):
        raise InputError(f"offset of '{sensor}' is not a finite number", path=path, field=field)
    return x


def _tracker_groups(sensor: Sensor) -> list[tuple[str, str, list[str]]]:
    """(variable, channel label, its 3 columns) for each tracker sensor path."""
    out = []
    for v in sensor.variables:
        if v.name not in TRACKER_VARIABLES:
            continue
        if v.dims == (dims.FINGER, dims.AXIS):
            for f in v.coords[0]:
                out.append((v.name, f, [f"{f}_{a}" for a in v.coords[1]]))
        else:
            out.append((v.name, sensor.name, list(v.coords[0])))
    return out


def _report_gaps(name: str, cols: list[str], per_col: dict[str, list[Gap]]) -> list[dict]:
    spans: dict[tuple[float, float], list[str]] = {}
    for c in cols:
        for g in per_col[c]:
            spans.setdefault((g.start, g.end), []).append(c)
    out = []
    for (start, end), cs in sorted(spans.items()):
        labels = ["*"] if len(cs) == len(cols) else cs
        out += [{"sensor": name, "column": c, "start": start, "end": end} for c in labels]
    return out


def _resample(tc: np.ndarray, t: np.ndarray, v: np.ndarray, gap: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``(t, v)`` at ``tc``.

    Outside ``[t[0], t[-1]]`` the end segments are extended linearly, except in
    flagged gaps (``gap``), where the nearest value is held.
    """
    y = np.interp(tc, t, v)
    if t.size > 1:
        lead = (tc < t[0]) & ~gap
        y[lead] = v[0] + (tc[lead] - t[0]) * (v[1] - v[0]) / (t[1] - t[0])
        tail = (tc > t[-1]) & ~gap
        y[tail] = v[-1] + (tc[tail] - t[-1]) * (v[-1] - v[-2]) / (t[-1] - t[-2])
    return y


def _checked_streams(session: Session, source: str | Path | None) -> dict[str, pd.DataFrame]:
    """The session's streams checked, in :data:`SENSORS` order (a ``fingers`` one is needed)."""
    if not session.streams:
        raise InputError("session has no streams", path=source)
    for name in session.streams:
        if name not in SENSORS:
            raise InputError(
                f"unknown sensor (expected one of {', '.join(SENSORS)})", path=source, field=name
            )
    if "fingers" not in session.streams:
        raise InputError("session has no 'fingers' stream", path=source, field="fingers")
    frames: dict[str, pd.DataFrame] = {}
    for name in SENSORS:
        if name not in session.streams:
            continue
        path = stream_path(source, name)
        frames[name] = check_stream(session.streams[name], name, path)
        if len(frames[name]) < 2:
            raise InputError(f"sensor '{name}' needs at least 2 samples", path=path, line=2)
    return frames


def _spikes(
    name: str,
    values: np.ndarray,
    valid: np.ndarray,
    t: np.ndarray,
    tc: np.ndarray,
    despike: bool,
    spikes_report: list[dict],
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Distortion spikes of one sensor's trackers: (sample, column) mask, per-variable flags.

    The flags are on the common timeline ``tc``; each spike is added to ``spikes_report``.
    Without ``despike`` the mask is empty and the flags are all False.
    """
    sensor = SENSORS[name]
    cols = sensor.columns()
    n = tc.size
    spike = np.zeros_like(valid)
    spike_flags: dict[str, np.ndarray] = {}
    for var, label, group in _tracker_groups(sensor):
        flag = spike_flags.setdefault(var, np.zeros(n, dtype=bool))
        if not despike:
            continue
        idx = np.asarray([cols.index(c) for c in group], dtype=np.intp)
        rows = np.flatnonzero(valid[:, idx].all(axis=1))
        hit = detect_spikes(values[np.ix_(rows, idx)])
        spike[np.ix_(rows[hit], idx)] = True
        for a, b in runs(hit):
            before = t[rows[a - 1]] if a > 0 else -np.inf
            after = t[rows[b]] if b < rows.size else np.inf
            flag |= inside(tc, before, after)
            spikes_report.append(
                {
                    "sensor": name,
                    "column": label,
                    "start": float(t[rows[a]]),
                    "end": float(t[rows[b - 1]]),
                }
            )
    return spike, spike_flags


def _sensor_variables(
    name: str,
    n: int,
    col_values: dict[str, np.ndarray],
    col_filled: dict[str, np.ndarray],
    spike_flags: dict[str, np.ndarray],
    sensor_attrs: dict[str, Any],
) -> dict[str, xr.DataArray]:
    """One sensor's variables on the common timeline, with their filled and spike flags."""
    out: dict[str, xr.DataArray] = {}
    for v in SENSORS[name].variables:
        vcols = v.columns()
        shape = (n, *(len(cs) for cs in v.coords))
        arr = np.stack([col_values[c] for c in vcols], axis=1).reshape(shape)
        out[v.name] = xr.DataArray(
            arr,
            dims=(dims.TIME, *v.dims),
            attrs={"units": v.units, "sensor": name, **sensor_attrs},
        )
        out[v.name + dims.FILLED_SUFFIX] = xr.DataArray(
            np.any([col_filled[c] for c in vcols], axis=0),
            dims=(dims.TIME,),
            attrs={
                "long_name": f"{v.name} interpolated across dropped samples",
                "sensor": name,
            },
        )
        if v.name in spike_flags:
            out[v.name + dims.SPIKE_SUFFIX] = xr.DataArray(
                spike_flags[v.name],
                dims=(dims.TIME,),
                attrs={
                    "long_name": f"{v.name} replaced after a distortion spike",
                    "sensor": name,
                },
            )
    return out


def sync_session(
    session: Session,
    rate_hz: float = 120.0,
    *,
    max_gap_s: float = 0.1,
    clock_offsets: str | Mapping[str, float] = "meta",
    despike: bool = True,
    source: str | Path | None = None,
) -> xr.Dataset:
    """Merge a session's streams into one trial on a common timeline.

    Parameters
    ----------
    session : Session
        One stream per sensor, each ``time`` in seconds on that sensor's clock.
        The ``fingers`` stream is required.
    rate_hz : float
        Sampling rate of the common timeline, at most
        :data:`motionpatterns.io.format.MAX_RATE_HZ`.
    max_gap_s : float
        Longest run of dropped samples (missing rows or NaN cells) that is
        filled by interpolation; a longer one is an error.
    clock_offsets : {"meta", "estimate"} or dict
        ``"meta"``: the NTP-measured offsets in ``session.meta["clock_offsets_s"]``,
        estimated for sensors missing there; ``"estimate"``: each stream's first
        timestamp (all sensors start together at true time 0, so this is right to
        within one native sample); a dict: sensor -> offset in seconds.
    despike : bool
        Replace short magnetic-distortion spikes of ``finger_position`` and
        ``object_position`` by interpolation.
    source : str or Path, optional
        The session folder or file named in messages; defaults to
        ``session.meta["source"]``.

    Returns
    -------
    xarray.Dataset
        A trial: the sensors' variables on ``time = arange(n) / rate_hz`` from 0
        to the end of the shortest stream, each with attributes ``units``,
        ``sensor``, ``native_rate_hz``, ``clock_offset_s`` and ``offset_method``;
        ``<variable>_filled`` (time,) bool for every variable and
        ``<variable>_spike`` (time,) bool for the tracker variables; the truth
        variables when ``meta["phases_true"]`` is given (see
        :func:`motionpatterns.io.truth.phase_truth_variables`). Attributes: the
        meta data (non-scalar values as JSON text, see ``json_attrs``),
        ``format_version``, ``rate_hz`` and ``gaps``/``spikes``, JSON lists of
        ``{sensor, column, start, end}`` (seconds on the common timeline;
        ``column`` ``"*"`` when all columns of the sensor share the gap).

    Raises
    ------
    InputError
        A rate that is not in ``(0, MAX_RATE_HZ]``, a timeline of more than
        :data:`motionpatterns.io.format.MAX_SAMPLES` samples, unknown sensor,
        missing ``fingers`` stream, missing/unknown columns, fewer than two
        samples, bad timestamps, streams that do not overlap, bad offsets or a gap
        longer than ``max_gap_s``; the message names the file, the column and the
        line/time.
    """
    source = source if source is not None else session.meta.get("source")
    rate_hz = check_rate_hz(rate_hz)
    if not (math.isfinite(max_gap_s) and max_gap_s >= 0):
        raise InputError(f"must be >= 0, got {max_gap_s!r}", field="max_gap_s")
    frames = _checked_streams(session, source)

    offsets = _offsets(frames, session.meta, clock_offsets, source)
    offsets, corrections = _check_offsets(frames, offsets, source)
    t_end = min(float(df[dims.TIME].iloc[-1]) - offsets[n][0] for n, df in frames.items())
    if t_end <= 0:
        raise InputError(
            "the streams have no common time span after removing the clock offsets",
            path=source,
            field="clock_offsets_s",
        )
    n = check_samples(
        math.floor(t_end * rate_hz + 1e-9) + 1,
        f"the common timeline ({t_end:.6g} s at {rate_hz:g} Hz)",
        path=source,
    )
    tc = np.arange(n) / rate_hz

    data_vars: dict[str, xr.DataArray] = {}
    gaps_report: list[dict] = []
    spikes_report: list[dict] = []
    for name, df in frames.items():
        sensor = SENSORS[name]
        path = stream_path(source, name)
        off, method = offsets[name]
        t_raw = df[dims.TIME].to_numpy()
        t = t_raw - off
        period = native_period(t_raw)
        cols = sensor.columns()
        values = df[cols].to_numpy(dtype=float)
        valid = np.isfinite(values)
        spike, spike_flags = _spikes(name, values, valid, t, tc, despike, spikes_report)
        col_values: dict[str, np.ndarray] = {}
        col_filled: dict[str, np.ndarray] = {}
        col_gaps: dict[str, list[Gap]] = {}
        for j, c in enumerate(cols):
            gaps = find_gaps(
                t,
                valid[:, j],
                period=period,
                max_gap_s=max_gap_s,
                t_start=0.0,
                t_end=t_end,
                path=path,
                column=c,
                offset=off,
            )
            good = valid[:, j] & ~spike[:, j]
            filled = np.zeros(n, dtype=bool)
            for g in gaps:
                lo = -np.inf if g.before is None else g.start
                hi = np.inf if g.after is None else g.end
                filled |= inside(tc, lo, hi)
            col_values[c] = _resample(tc, t[good], values[good, j], filled)
            col_filled[c] = filled
            col_gaps[c] = gaps
        gaps_report += _report_gaps(name, cols, col_gaps)
        sensor_attrs = {
            "native_rate_hz": 1.0 / period,
            "clock_offset_s": off,
            "offset_method": method,
        }
        data_vars.update(
            _sensor_variables(name, n, col_values, col_filled, spike_flags, sensor_attrs)
        )

    coords: dict[str, Any] = {dims.TIME: (dims.TIME, tc, {"units": "s"})}
    for name in frames:
        for v in SENSORS[name].variables:
            for d, labels in zip(v.dims, v.coords, strict=True):
                coords[d] = (d, np.array(labels, dtype=str))

    phases = session.meta.get("phases_true")
    if phases is not None:
        try:
            truth = phase_truth_variables(tc, phases)
        except InputError as e:
            where = Path(source) / SESSION_JSON if source is not None else None
            raise InputError(e.problem, path=where, field="phases_true") from None
        data_vars.update(truth)

    attrs = default_attrs()
    if source is not None:
        p = Path(source)
        attrs["trial_id"] = p.name or attrs["trial_id"]
        attrs["task"] = p.parent.name or attrs["task"]
    attrs.update(meta_to_attrs(session.meta))
    attrs["format_version"] = FORMAT_VERSION
    attrs["rate_hz"] = float(rate_hz)
    attrs["gaps"] = to_json(gaps_report)
    if corrections:
        attrs["clock_corrections"] = to_json(corrections)
    attrs["spikes"] = to_json(spikes_report)
    ds = xr.Dataset(data_vars, coords=coords, attrs=attrs)
    return validate_trial(ds, path=source)
