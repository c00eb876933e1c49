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
from collections.abc import Sequence
from pathlib import Path

import xarray as xr

from motionpatterns import dims
from motionpatterns.phases.evaluate import evaluate_trial, markdown, summarise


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
