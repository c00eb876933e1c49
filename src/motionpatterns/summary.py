"""Plain-data summaries of trials, shared by ``motionpatterns info`` and the demo."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.io.format import SENSORS, is_position_only, sensors_in


def _phases_true(ds: xr.Dataset) -> list[dict[str, Any]] | None:
    if dims.PHASE_START_TRUE not in ds.data_vars:
        return None
    names = [str(p) for p in ds[dims.PHASE].values]
    return [
        {"name": n, "start": float(s), "end": float(e)}
        for n, s, e in zip(
            names,
            ds[dims.PHASE_START_TRUE].values,
            ds[dims.PHASE_END_TRUE].values,
            strict=True,
        )
    ]


def _native_rates(ds: xr.Dataset) -> dict[str, float]:
    rates: dict[str, float] = {}
    for name in sensors_in(ds):
        var = SENSORS[name].variables[0].name
        rate = ds[var].attrs.get("native_rate_hz")
        if rate is not None:
            rates[name] = round(float(rate), 3)
    return rates


def trial_summary(ds: xr.Dataset) -> dict[str, Any]:
    """One trial as plain data: ids, duration, sensors, rates, true phases."""
    t = np.asarray(ds[dims.TIME].values, dtype=float)
    out: dict[str, Any] = {
        "trial_id": str(ds.attrs.get("trial_id", "")),
        "task": str(ds.attrs.get("task", "")),
        "subject": str(ds.attrs.get("subject", "")),
        "source": str(ds.attrs.get("source") or ds.encoding.get("source", "")),
        "n_samples": int(t.size),
        "duration_s": round(float(t[-1] - t[0]), 4) if t.size else 0.0,
        "rate_hz": round(float(1.0 / np.median(np.diff(t))), 3) if t.size > 1 else None,
        "sensors": ["position"] if is_position_only(ds) else sensors_in(ds),
        "native_rates_hz": _native_rates(ds),
    }
    flags = {
        str(v): int(ds[v].values.sum())
        for v in ds.data_vars
        if str(v).endswith((dims.FILLED_SUFFIX, dims.SPIKE_SUFFIX))
    }
    if flags:
        out["flagged_samples"] = flags
    phases = _phases_true(ds)
    if phases is not None:
        out["phases_true"] = phases
    return out


def summarize(trials: list[xr.Dataset]) -> dict[str, Any]:
    """A set of trials as plain data (what ``motionpatterns info --json`` prints)."""
    rows = [trial_summary(ds) for ds in trials]
    durations = [r["duration_s"] for r in rows]
    sensors = sorted({s for r in rows for s in r["sensors"]}, key=_sensor_order)
    rates: dict[str, list[float]] = {}
    for r in rows:
        for s, v in r["native_rates_hz"].items():
            rates.setdefault(s, []).append(v)
    return {
        "n_trials": len(rows),
        "tasks": dict(sorted(Counter(r["task"] for r in rows).items())),
        "subjects": sorted({r["subject"] for r in rows}),
        "sensors": sensors,
        "native_rates_hz": {s: round(float(np.median(v)), 3) for s, v in rates.items()},
        "duration_s": {
            "min": min(durations) if durations else None,
            "median": float(np.median(durations)) if durations else None,
            "max": max(durations) if durations else None,
        },
        "trials": rows,
    }


def _sensor_order(name: str) -> int:
    order = [*SENSORS, "position"]
    return order.index(name) if name in order else len(order)


def format_summary(info: dict[str, Any]) -> str:
    """Human-readable text of :func:`summarize`'s result."""
    lines = [f"{info['n_trials']} trials"]
    lines.append("tasks:    " + ", ".join(f"{k} ({v})" for k, v in info["tasks"].items()))
    lines.append("subjects: " + ", ".join(info["subjects"]))
    rates = info["native_rates_hz"]
    lines.append(
        "sensors:  "
        + ", ".join(f"{s} ({rates[s]:g} Hz)" if s in rates else s for s in info["sensors"])
    )
    d = info["duration_s"]
    if d["min"] is not None:
        lines.append(f"duration: {d['min']:.2f} to {d['max']:.2f} s (median {d['median']:.2f} s)")
    phased = [r for r in info["trials"] if "phases_true" in r]
    if phased:
        r = phased[0]
        seq = " > ".join(f"{p['name']} {p['end'] - p['start']:.2f}s" for p in r["phases_true"])
        lines.append(f"phases of {r['trial_id']}: {seq}")
    return "\n".join(lines)
