"""Scoring a segmentation against ground truth (simulated trials)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.phases.segment import PHASE_CODE, segment


def _names_of(da: xr.DataArray) -> dict[int, str]:
    values = np.atleast_1d(np.asarray(da.attrs["flag_values"])).tolist()
    return dict(zip(values, str(da.attrs["flag_meanings"]).split(), strict=True))


def evaluate_trial(ds: xr.Dataset, segmentation: xr.Dataset | None = None, **kwargs) -> dict:
    """Compare the segmentation of one trial with its truth.

    Parameters
    ----------
    ds : xarray.Dataset
        A trial with ground truth (``phase_true``, ``phase_end_true``).
    segmentation : xarray.Dataset, optional
        The output of :func:`motionpatterns.phases.segment`; computed with
        ``**kwargs`` when not given.

    Returns
    -------
    dict
        ``task``, ``samples`` (per true phase name: (n correct, n)),
        ``boundary_ms`` (per phase name: signed error of its end, ms).
    """
    out = segmentation if segmentation is not None else segment(ds, **kwargs)
    truth = ds[dims.PHASE_TRUE]
    tmap = _names_of(truth)
    pmap = _names_of(out[PHASE_CODE])
    true = np.array([tmap.get(int(c), "") for c in truth.values])
    pred = np.array([pmap[int(c)] for c in out[PHASE_CODE].values])
    samples = {}
    for name in dict.fromkeys(true.tolist()):
        if not name:
            continue
        sel = true == name
        samples[name] = (int((pred[sel] == name).sum()), int(sel.sum()))
    names = [str(x) for x in ds[dims.PHASE].values]
    boundary = {}
    for name in names[:-1]:
        if name in out[dims.PHASE].values:
            e = float(out["phase_end"].sel({dims.PHASE: name})) - float(
                ds[dims.PHASE_END_TRUE].sel({dims.PHASE: name})
            )
            boundary[name] = 1000.0 * e
    return {"task": str(ds.attrs.get("task", "")), "samples": samples, "boundary_ms": boundary}


def summarise(results: Sequence[dict]) -> list[tuple[str, float, float, float, int]]:
    """Rows ``(phase, fraction correct, median |error| ms, p90 |error| ms, n trials)``."""
    order: list[str] = []
    correct: dict[str, int] = {}
    total: dict[str, int] = {}
    errors: dict[str, list[float]] = {}
    for r in results:
        for name, (c, n) in r["samples"].items():
            if name not in order:
                order.append(name)
            correct[name] = correct.get(name, 0) + c
            total[name] = total.get(name, 0) + n
        for name, e in r["boundary_ms"].items():
            errors.setdefault(name, []).append(abs(e))
    rows = []
    for name in order:
        err = np.asarray(errors.get(name, []), dtype=float)
        med = float(np.median(err)) if err.size else float("nan")
        p90 = float(np.percentile(err, 90)) if err.size else float("nan")
        rows.append((name, correct[name] / total[name], med, p90, err.size))
    all_err = np.concatenate([np.asarray(v, dtype=float) for v in errors.values()] or [np.zeros(0)])
    rows.append(
        (
            "**all**",
            sum(correct.values()) / max(sum(total.values()), 1),
            float(np.median(all_err)) if all_err.size else float("nan"),
            float(np.percentile(all_err, 90)) if all_err.size else float("nan"),
            int(all_err.size),
        )
    )
    return rows


def markdown(rows: Iterable[tuple[str, float, float, float, int]]) -> str:
    """The rows of :func:`summarise` as a markdown table."""
    lines = [
        "| phase | samples correct | median boundary error (ms) | p90 boundary error (ms) | n |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, acc, med, p90, n in rows:
        m, q = (f"{med:.1f}", f"{p90:.1f}") if n else ("–", "–")
        lines.append(f"| {name} | {100 * acc:.2f} % | {m} | {q} | {n} |")
    return "\n".join(lines)
