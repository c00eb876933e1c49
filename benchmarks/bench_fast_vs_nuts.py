"""How far the fast approximation is from NUTS on the hierarchical model.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_fast_vs_nuts.py [--data data/embedded]
        [--train t01,t02,t03,t04,t05,t06] [--seeds 1 2] [--json out.json] [--nuts-cache DIR]

The tasks of the data folder (names ``TASK-SUBJECT-TRIAL.nc``) are learned from the
training trials three times: with ``method="fast"`` and with NUTS under two seeds.
The second NUTS fit is the noise floor: what differs between two NUTS runs is
Monte-Carlo error, not approximation. Compared against the first NUTS fit:

- relevance flags that flip (``lib.relevance()``, every task in its own phases);
- the largest difference in P(relevant);
- the largest difference in a posterior mean of ``theta_dir`` and ``theta_ori``
  (each task's own phases);
- per-phase beliefs of the held-out trials (``classify``): mean and largest
  absolute difference of the belief in each task after each phase.

Prints a markdown table (the one in ARCHITECTURE.md).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from motionpatterns.io import load_any
from motionpatterns.recognize import MotionLibrary, classify


def _split(folder: Path, train: set[str]) -> tuple[dict, dict]:
    learn: dict[str, list] = defaultdict(list)
    held: dict[str, list] = defaultdict(list)
    for path in sorted(folder.glob("*.nc")):
        task, _subject, trial = path.stem.split("-")
        (learn if trial in train else held)[task].append(load_any(path)[0])
    return dict(learn), dict(held)


def _theta_means(lib: MotionLibrary) -> dict[str, np.ndarray]:
    post = lib.model_.posterior
    out = {}
    for kind in ("dir", "ori"):
        name = f"theta_{kind}"
        if name not in post:
            continue
        mean = post[name].mean(("chain", "draw"))
        parts = [mean.sel(task=t, phase=lib.task_phases_[t]).values.ravel() for t in lib.tasks]
        out[kind] = np.concatenate(parts)
    return out


def _beliefs(lib: MotionLibrary, held: dict[str, list], seed: int) -> np.ndarray:
    rows = []
    for trials in held.values():
        for ds in trials:
            b = classify(lib, ds, random_seed=seed).beliefs
            rows.append(np.asarray(b.values, dtype=float))
    return np.stack(rows)  # (trial, step, task)


def _compare(a: dict, b: dict) -> dict[str, float]:
    ra, rb = a["relevance"], b["relevance"]
    keys = ["task", "phase", "kind", "feature"]
    m = ra.merge(rb, on=keys, suffixes=("_a", "_b"))
    d_theta = max(float(np.max(np.abs(a["theta"][k] - b["theta"][k]))) for k in a["theta"])
    d_belief = np.abs(a["beliefs"] - b["beliefs"])
    return {
        "rows": len(m),
        "flags_flipped": int((m["relevant_a"] != m["relevant_b"]).sum()),
        "max_dp_relevant": float(np.max(np.abs(m["prob_relevant_a"] - m["prob_relevant_b"]))),
        "max_d_theta_mean": d_theta,
        "belief_mean_diff": float(d_belief.mean()),
        "belief_max_diff": float(d_belief.max()),
        "belief_mean_diff_per_step": d_belief.mean(axis=(0, 2)).round(4).tolist(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("data/embedded"))
    ap.add_argument("--train", default="t01,t02,t03,t04,t05,t06")
    ap.add_argument("--seeds", type=int, nargs=2, default=(1, 2))
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument(
        "--nuts-cache",
        type=Path,
        default=None,
        help="folder keeping the two NUTS libraries: reused when present, written when not",
    )
    args = ap.parse_args()
    learn, held = _split(args.data, set(args.train.split(",")))
    print(
        f"{sum(map(len, learn.values()))} training and {sum(map(len, held.values()))} "
        f"held-out trials of {len(learn)} tasks"
    )
    fits = {}
    for label, method, seed in (
        ("nuts", "nuts", args.seeds[0]),
        ("nuts2", "nuts", args.seeds[1]),
        ("fast", "fast", args.seeds[0]),
    ):
        cached = None if args.nuts_cache is None else args.nuts_cache / f"{label}.nc"
        t0 = time.perf_counter()
        if method == "nuts" and cached is not None and cached.exists():
            lib = MotionLibrary.load(cached)
        else:
            lib = MotionLibrary(method=method).fit(learn, random_seed=seed)
            if method == "nuts" and cached is not None:
                lib.save(cached)
        fit_s = time.perf_counter() - t0
        fits[label] = {
            "relevance": lib.relevance(),
            "theta": _theta_means(lib),
            "beliefs": _beliefs(lib, held, seed),
            "fit_s": fit_s,
            "diagnostics": lib.sampler_diagnostics(),
        }
        print(f"{label}: fitted in {fit_s:.1f} s")
    fast = _compare(fits["fast"], fits["nuts"])
    floor = _compare(fits["nuts2"], fits["nuts"])
    rows = [
        ("relevance flags that flip", "flags_flipped", "{:d}"),
        ("largest difference in P(relevant)", "max_dp_relevant", "{:.3f}"),
        ("largest difference in a theta mean, own phases", "max_d_theta_mean", "{:.3f}"),
        ("per-phase belief, mean difference", "belief_mean_diff", "{:.3f}"),
        ("per-phase belief, largest difference", "belief_max_diff", "{:.3f}"),
    ]
    print(f"\n| of {fast['rows']} relevance rows | fast vs NUTS | NUTS vs NUTS |")
    print("|---|---:|---:|")
    for name, key, fmt in rows:
        print(f"| {name} | {fmt.format(fast[key])} | {fmt.format(floor[key])} |")
    print(f"| fit time (s) | {fits['fast']['fit_s']:.1f} | {fits['nuts']['fit_s']:.1f} |")
    print(
        f"\nmean belief difference after each step: fast {fast['belief_mean_diff_per_step']}, "
        f"NUTS {floor['belief_mean_diff_per_step']}"
    )
    if args.json:
        args.json.write_text(json.dumps({"fast_vs_nuts": fast, "nuts_vs_nuts": floor}, indent=1))


if __name__ == "__main__":
    main()
