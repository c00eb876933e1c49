"""Simulation-based calibration of the count part of the hierarchical model, sampled with NUTS.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_sbc.py [--datasets 200] [--seed 0]

:mod:`motionpatterns.model.sbc` on a template of 2 tasks x 2 phases x 6 directions x
6 trials (direction counts only): parameters drawn from the model's prior, data from
them, each data set fitted with NUTS on the Numba kernel (2 chains x 495 draws), the
rank of each true value among 99 thinned posterior draws. Uniform ranks mean that the
sampler recovers the model's posterior; a chi-square test over 10 bins per variable
(every entry pooled) and per entry (the smallest p-value, with the number of entries,
so that a reader can correct it). Prints a markdown table.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time

from motionpatterns._progress import progress_shown
from motionpatterns.model.sbc import rank_uniformity, sbc_ranks
from motionpatterns.model.synthetic import simulate_tasks

SAMPLER = {"draws": 495, "tune": 500, "chains": 2}


def template() -> dict:
    """The tasks whose structure the simulated data sets take."""
    data, _ = simulate_tasks(
        seed=0, n_tasks=2, n_phases=2, n_directions=6, n_orientations=None, n_trials=6, n_time=None
    )
    return data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    with progress_shown():
        ranks = sbc_ranks(template(), args.datasets, args.seed, SAMPLER)
    n_draws = int(ranks.pop("_draws"))
    print(f"\n{args.datasets} data sets, {time.perf_counter() - t0:.0f} s\n")
    print("| variable | entries | chi-square p (pooled) | smallest p of an entry |")
    print("|---|---:|---:|---:|")
    for v, r in ranks.items():
        pooled, worst = rank_uniformity(r, n_draws)
        print(f"| `{v}` | {r.shape[1]} | {pooled:.3f} | {worst:.3f} |")


if __name__ == "__main__":
    main()
