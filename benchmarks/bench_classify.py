"""Leave-one-trial-out classification on the embedded data: accuracy per phase and calibration.

    python benchmarks/bench_classify.py [--data data/embedded] [--tasks ...]

For every trial: learn all tasks without it (fast posterior, features only), classify
it phase by phase, and score the beliefs: accuracy after each phase, final accuracy,
log loss, Brier score and expected calibration error (10 bins on the top belief).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import copy
import itertools
import time

import numpy as np

from motionpatterns import dims
from motionpatterns.io import load_any
from motionpatterns.model.fast import fit_fast
from motionpatterns.recognize.classify import (
    beliefs_from_evidence,
    evidence,
    trial_counts,
)
from motionpatterns.recognize.library import MotionLibrary, _to_union


def expected_calibration_error(proba: np.ndarray, truth: np.ndarray, bins: int = 10) -> float:
    """ECE over equal-width bins of the top belief."""
    conf = proba.max(axis=1)
    correct = proba.argmax(axis=1) == truth
    edges = np.linspace(0, 1, bins + 1)
    ece = 0.0
    for lo, hi in itertools.pairwise(edges):
        sel = (conf > lo) & (conf <= hi) if lo > 0 else (conf >= lo) & (conf <= hi)
        if sel.any():
            ece += sel.mean() * abs(correct[sel].mean() - conf[sel].mean())
    return float(ece)


def scores(proba: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Accuracy, log loss, Brier score and ECE of final beliefs."""
    onehot = np.eye(proba.shape[1])[truth]
    p_true = np.clip(proba[np.arange(truth.size), truth], 1e-12, 1.0)
    return {
        "accuracy": float(np.mean(proba.argmax(axis=1) == truth)),
        "log_loss": float(-np.mean(np.log(p_true))),
        "brier": float(np.mean(np.sum((proba - onehot) ** 2, axis=1))),
        "ece": expected_calibration_error(proba, truth),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="data/embedded")
    ap.add_argument("--tasks", nargs="+", default=None)
    args = ap.parse_args(argv)

    trials = load_any(args.data)
    if args.tasks:
        trials = [t for t in trials if t.attrs["task"] in args.tasks]
    by: dict[str, list] = {}
    for t in trials:
        by.setdefault(str(t.attrs["task"]), []).append(t)
    start = time.perf_counter()
    full = MotionLibrary(trajectory=False).fit(by, random_seed=0)
    learn_s = time.perf_counter() - start
    tasks = full.tasks
    counts = [trial_counts(full, t) for t in trials]

    per_phase: list[np.ndarray] = []
    final: list[np.ndarray] = []
    truth = np.array([tasks.index(str(t.attrs["task"])) for t in trials])
    classify_s = []
    for k, trial in enumerate(trials):
        task, tid = str(trial.attrs["task"]), str(trial.attrs["trial_id"])
        data = {
            g: _to_union(d.drop_sel({dims.TRIAL: [tid]}) if g == task else d, full.phases_)
            for g, d in full.data_.items()
        }
        fold = copy.copy(full)
        fold.model_ = copy.copy(full.model_)
        idata, packed = fit_fast(data, random_seed=k)
        fold.model_._idata, fold.model_._packed = idata, packed
        t0 = time.perf_counter()
        c = beliefs_from_evidence(evidence(fold, trial, counts=counts[k]))
        classify_s.append(time.perf_counter() - t0)
        per_phase.append(c.beliefs.values)
        final.append(c.final.values)
    final_p = np.asarray(final)
    n_steps = min(b.shape[0] for b in per_phase)
    steps = list(c.beliefs[dims.PHASE].values[:n_steps])
    s = scores(final_p, truth)
    print(
        f"## Leave-one-trial-out classification: {args.data}, {len(trials)} trials, "
        f"{len(tasks)} tasks\n"
    )
    print("| after phase | " + " | ".join(steps) + " |")
    print("|---|" + "---:|" * n_steps)
    accs = [
        np.mean([b[j].argmax() == y for b, y in zip(per_phase, truth, strict=True)])
        for j in range(n_steps)
    ]
    print("| accuracy | " + " | ".join(f"{a:.3f}" for a in accs) + " |")
    mean_true = [
        np.mean([b[j, y] for b, y in zip(per_phase, truth, strict=True)]) for j in range(n_steps)
    ]
    print("| mean belief in the true task | " + " | ".join(f"{m:.3f}" for m in mean_true) + " |")
    print()
    print("| final accuracy | log loss | Brier | ECE | learn all tasks (s) | classify (ms) |")
    print("|---:|---:|---:|---:|---:|---:|")
    print(
        f"| {s['accuracy']:.3f} | {s['log_loss']:.3f} | {s['brier']:.3f} | {s['ece']:.3f} "
        f"| {learn_s:.1f} | {1000 * np.median(classify_s):.1f} |"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
