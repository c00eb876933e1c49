"""Accuracy of the phase segmentation against the true phases.

Per phase and overall: fraction of samples labelled correctly, median and 90th
percentile of the absolute boundary error (end of each phase but the last), in
milliseconds; printed as a markdown table.

Usage::

    python benchmarks/bench_phases.py                 # simulate_dataset(seed=0)
    python benchmarks/bench_phases.py --seed 3
    python benchmarks/bench_phases.py --data data/embedded   # .nc files (file or folder)
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.phases import segment
from motionpatterns.phases.segment import PHASE_CODE


def _names_of(da: xr.DataArray) -> dict[int, str]:
    values = np.atleast_1d(np.asarray(da.attrs["flag_values"])).tolist()
    return dict(zip(values, str(da.attrs["flag_meanings"]).split(), strict=True))


def evaluate_trial(ds: xr.Dataset, **kwargs) -> dict:
    """Segment one trial and compare with its truth.

    Returns
    -------
    dict
        ``task``, ``samples`` (per true phase name: (n correct, n)),
        ``boundary_ms`` (per phase name: signed error of its end, ms).
    """
    out = segment(ds, **kwargs)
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
    all_err = np.concatenate([np.asarray(v, dtype=float) for v in errors.values()] or [[]])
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


def load_trials(path: str | Path) -> list[xr.Dataset]:
    """Trials from one ``.nc`` file or every ``.nc`` file in a folder (sorted)."""
    p = Path(path)
    files = sorted(p.glob("*.nc")) if p.is_dir() else [p]
    out = []
    for f in files:
        ds = xr.load_dataset(f)
        ds.attrs.setdefault("source", str(f))
        out.append(ds)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", help=".nc file or folder of trials (default: simulate)")
    ap.add_argument("--seed", type=int, default=0, help="simulator seed")
    ap.add_argument("--subjects", type=int, default=3)
    ap.add_argument("--trials", type=int, default=7)
    ap.add_argument("--per-task", action="store_true", help="one table per task as well")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.data:
        trials = load_trials(args.data)
        source = args.data
    else:
        from motionpatterns.simulate import simulate_dataset

        trials = simulate_dataset(subjects=args.subjects, trials=args.trials, seed=args.seed)
        source = (
            f"simulate_dataset(seed={args.seed}, subjects={args.subjects}, trials={args.trials})"
        )
    trials = [ds for ds in trials if dims.PHASE_TRUE in ds.data_vars]
    t1 = time.perf_counter()
    results = [evaluate_trial(ds) for ds in trials]
    t2 = time.perf_counter()
    print(f"## Phase segmentation: {source}, {len(trials)} trials\n")
    print(markdown(summarise(results)))
    if args.per_task:
        for task in dict.fromkeys(r["task"] for r in results):
            print(f"\n### {task}\n")
            print(markdown(summarise([r for r in results if r["task"] == task])))
    print(
        f"\nload {t1 - t0:.2f} s, segmentation {t2 - t1:.2f} s "
        f"({1000 * (t2 - t1) / max(len(trials), 1):.1f} ms per trial)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
