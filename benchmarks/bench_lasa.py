"""LASA handwriting: motionpatterns side by side with 1-NN DTW, mean, DBA, ProMP and GMR.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_lasa.py [--subset 30 26] [--folds 0 1 ...]
        [--out benchmarks/results/lasa.md] [--no-baselines]

Protocol (the same for every method; see ``lasa_baselines.py``): 30 shapes (LASA-30)
or the 26 without the four Multi_Models shapes (LASA-26), 7 demonstrations each;
leave one demonstration out, 7 folds (fold k holds out demonstration k of every
shape and learns each shape from the other 6).

motionpatterns learns every shape as a task (:class:`MotionLibrary`, fast
posterior, 5 equal arc-length phases, time-normalised trajectories with 3
quadratic pieces per phase, up to 3 modes per task) and classifies each held-out
demonstration:

* on the whole trajectory with the feature counts, the shape likelihood, or both;
* early, from the first 20, 40, 60 and 80 % of its samples (``partial=True``: the
  phases are placed by each task's timing), with both;
* its generalized trajectory (posterior mean on 100 points of normalised time; for
  a multi-modal task the mode with the highest posterior given the first 20 % of
  the trajectory) is scored by time-indexed RMSE and DTW distance.

Calibration (log loss, Brier, ECE) is of the full-trajectory beliefs with both
likelihoods. Unknown tasks: the share of held-out demonstrations reported as
unknown (should be small), and on fold 0 the share of shapes detected as unknown
when their task is removed from the library (leave one shape out; should be
large).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))

import lasa_baselines as bl

from motionpatterns.io.lasa import lasa_arrays, lasa_shapes, load_lasa
from motionpatterns.model.methods import DEFAULT_METHOD, FIT_METHODS
from motionpatterns.recognize import MotionLibrary, classify
from motionpatterns.recognize.library import merge_libraries

#: how the libraries of this run are fitted (``--method``; NUTS by default)
FIT = {"method": DEFAULT_METHOD}

#: settings of motionpatterns: none, the defaults a new user gets (position-only data: 5 equal
#: arc-length phases, 3 pieces per phase, the alignment chosen inside ``learn``);
#: ``--invariance`` sets the frame
CONFIG: dict[str, dict] = {}
MODEL_CONFIG: dict | None = None
EARLY = (0.2, 0.4, 0.6, 0.8)
MAX_DRAWS = 200


def _prefix(trial, fraction: float):
    n = trial.sizes["time"]
    return trial.isel(time=slice(0, max(2, round(n * fraction))))


def _fit(train: dict, seed: int = 0) -> tuple[MotionLibrary, float]:
    t = time.perf_counter()
    lib = MotionLibrary(config=CONFIG or None, model_config=MODEL_CONFIG, **FIT).fit(
        train, random_seed=seed
    )
    return lib, time.perf_counter() - t


def run_ours(trials: dict, arrays: dict, shapes: list[str], folds: list[int]) -> dict:
    """Every metric of motionpatterns on the folds (see the module docstring)."""
    index = {s: g for g, s in enumerate(shapes)}
    proba = {k: [] for k in ("features", "shape", "both", *EARLY)}
    truth, unknown, rmse, dtw, learn_s, classify_s = [], [], [], [], [], []
    for k in tqdm(folds, desc="motionpatterns", unit="fold", disable=None):
        train = {s: [d for i, d in enumerate(trials[s]) if i != k] for s in shapes}
        lib, fit_s = _fit(train)
        learn_s.append(fit_s / len(shapes))
        for s in shapes:
            q = trials[s][k]
            truth.append(index[s])
            for lk in ("features", "shape", "both"):
                t = time.perf_counter()
                c = classify(lib, q, likelihood=lk, max_draws=MAX_DRAWS)
                if lk == "both":
                    classify_s.append(time.perf_counter() - t)
                    unknown.append(c.unknown)
                proba[lk].append(c.final.sel(task=shapes).values)
            for f in EARLY:
                c = classify(lib, _prefix(q, f), likelihood="both", partial=True, max_draws=200)
                proba[f].append(c.final.sel(task=shapes).values)
                if f == EARLY[0]:
                    mode = int(np.argmax(c.modes[s])) if s in c.modes else None
            g = lib.generalized(s, n_points=bl.N_POINTS, mode=mode)["mean"].values
            held = bl.resample(arrays[s][k])
            rmse.append(bl.rmse(g, held))
            dtw.append(bl.dtw_distance(g, held))
    y = np.asarray(truth)
    p = {k: np.asarray(v) for k, v in proba.items()}
    acc = {k: float(np.mean(v.argmax(1) == y)) for k, v in p.items()}
    both = p["both"]
    out = {
        "acc_features": acc["features"],
        "acc_shape": acc["shape"],
        "accuracy": acc["both"],
        **{f"acc@{f:g}": acc[f] for f in EARLY},
        "acc@1": acc["both"],
        "log_loss": bl.log_loss(both[np.arange(y.size), y]),
        "brier": bl.brier(both, y),
        "ece": bl.ece(both, y),
        "rmse": float(np.mean(rmse)),
        "dtw": float(np.mean(dtw)),
        "learn_s": float(np.mean(learn_s)),
        "classify_s": float(np.median(classify_s)),
        "false_unknown": float(np.mean(unknown)),
    }
    out.update(_memory(trials, shapes, folds[0]))
    out["detected_unknown"] = _unknown_detection(trials, shapes, folds[0])
    return out


def _memory(trials: dict, shapes: list[str], k: int) -> dict:
    train = {s: [d for i, d in enumerate(trials[s]) if i != k] for s in shapes}
    tracemalloc.start()
    try:
        lib, _ = _fit(train)
        classify(lib, trials[shapes[0]][k], likelihood="both", max_draws=MAX_DRAWS)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return {"peak_mib": peak / 2**20}


def _unknown_detection(trials: dict, shapes: list[str], k: int) -> float:
    """Share of shapes reported unknown when their own task is not in the library."""
    single = {}
    for s in tqdm(shapes, desc="one-task libraries", unit="task", disable=None):
        train = {s: [d for i, d in enumerate(trials[s]) if i != k]}
        single[s], _ = _fit(train)
    hits = []
    for s in tqdm(shapes, desc="leave one shape out", unit="task", disable=None):
        lib = merge_libraries([single[o] for o in shapes if o != s])
        c = classify(lib, trials[s][k], likelihood="both", max_draws=MAX_DRAWS)
        hits.append(c.unknown)
    return float(np.mean(hits))


def markdown_table(table: pd.DataFrame) -> str:
    """A pipe table of the rows, numbers to 4 significant digits, blanks for missing."""
    cols = list(table.columns)
    out = ["| method | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    for name, row in table.iterrows():
        cells = ["" if pd.isna(row[c]) else f"{row[c]:.4g}" for c in cols]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


COLUMNS = [
    "accuracy",
    "acc_features",
    "acc_shape",
    "acc@0.2",
    "acc@0.4",
    "acc@0.6",
    "acc@0.8",
    "log_loss",
    "brier",
    "ece",
    "rmse",
    "dtw",
    "learn_s",
    "classify_s",
    "peak_mib",
    "false_unknown",
    "detected_unknown",
]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subset", nargs="+", choices=("30", "26"), default=["30", "26"])
    ap.add_argument("--folds", nargs="+", type=int, default=list(range(7)))
    ap.add_argument("--out", type=Path, default=None, help="also write the tables (Markdown)")
    ap.add_argument("--no-baselines", action="store_true", help="motionpatterns only")
    ap.add_argument(
        "--invariance",
        default=None,
        help="frame.invariance of motionpatterns (default: that of position-only data, "
        "translation+scale; LASA's demonstrations share one frame, so absolute is fair too)",
    )
    ap.add_argument(
        "--method",
        choices=FIT_METHODS,
        default=DEFAULT_METHOD,
        help="fit method (default nuts; fast: the approximation)",
    )
    args = ap.parse_args(argv)
    FIT["method"] = args.method
    if args.invariance is not None:
        CONFIG["frame"] = {"invariance": args.invariance}
    trials, arrays = load_lasa(), lasa_arrays()
    lines = []
    for subset in args.subset:
        shapes = lasa_shapes(subset)
        started = time.perf_counter()
        ours = run_ours(trials, arrays, shapes, args.folds)
        rows = {"motionpatterns": ours}
        table = pd.DataFrame.from_dict(rows, orient="index")
        if not args.no_baselines:
            base = bl.run_baselines(arrays, shapes, args.folds)
            table = pd.concat([table, base])
        table = table.reindex(columns=[c for c in COLUMNS if c in table.columns])
        wall = time.perf_counter() - started
        head = f"LASA-{subset}: {len(shapes)} shapes, folds {args.folds}, {wall:.0f} s"
        text = markdown_table(table)
        print(f"\n{head}\n{text}")
        lines += [f"### {head}", "", text, ""]
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
