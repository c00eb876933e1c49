"""Leave-one-trial-out classification on the embedded data: accuracy per phase and calibration.

    python benchmarks/bench_classify.py [--data data/embedded] [--tasks ...]

For every trial: learn all tasks without it (fast posterior), classify it phase by
phase with the feature counts, the trajectory shape, or both, and score the beliefs:
accuracy after each phase, final accuracy, log loss, Brier score and expected
calibration error (10 bins on the top belief). The trials are described once
(segmentation, features, DTW alignment on all trials); each fold refits the
posterior without the held-out trial's counts and trajectory.

Unknown tasks: each task in turn is left out of the library (a real fit of the
other tasks) and all its trials are classified: the share reported unknown is the
detection rate. New performers: each subject in turn is left out (a real fit on
the others): the share of their trials reported unknown is the false-alarm rate
for a known task done by someone new.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import copy
import itertools
import time

import numpy as np
from tqdm.auto import tqdm

from motionpatterns import dims
from motionpatterns.io import load_any
from motionpatterns.model.fast import fit_fast
from motionpatterns.model.methods import DEFAULT_METHOD, FIT_METHODS
from motionpatterns.recognize.classify import beliefs_from_evidence, classify, evidence
from motionpatterns.recognize.library import MotionLibrary, _to_union

#: how the libraries of this run are fitted (``--method``; NUTS by default)
FIT = {"method": DEFAULT_METHOD}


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
        "log_loss": float(-np.mean(np.log(p_true))) + 0.0,
        "brier": float(np.mean(np.sum((proba - onehot) ** 2, axis=1))),
        "ece": expected_calibration_error(proba, truth),
    }


LIKELIHOODS = ("features", "shape", "both")


def _fold_library(full: MotionLibrary, task: str, tid: str, seed: int) -> MotionLibrary:
    """The library refitted without one trial (descriptions shared with ``full``)."""
    data = {
        g: _to_union(d.drop_sel({dims.TRIAL: [tid]}) if g == task else d, full.phases_)
        for g, d in full.data_.items()
    }
    cfg = full.model_.model_config
    fast = {k: cfg[k] for k in ("continuity", "segments_per_phase")}
    fold = copy.copy(full)
    fold.model_ = copy.copy(full.model_)
    idata, packed = fit_fast(data, random_seed=seed, config=fast)
    fold.model_._idata, fold.model_._packed = idata, packed
    return fold


def _unknown_rates(by: dict[str, list], key: str) -> dict[str, float]:
    """Share of trials reported unknown when their ``key`` (task or subject) is left out."""
    values = sorted({str(t.attrs[key]) for ts in by.values() for t in ts})
    flagged, total = 0, 0
    for v in values:
        train = {g: [t for t in ts if str(t.attrs[key]) != v] for g, ts in by.items()}
        train = {g: ts for g, ts in train.items() if len(ts) >= 2}
        test = [t for ts in by.values() for t in ts if str(t.attrs[key]) == v]
        lib = MotionLibrary(**FIT).fit(train, random_seed=0)
        for t in test:
            flagged += classify(lib, t, likelihood="both").unknown
            total += 1
    return {"rate": flagged / max(total, 1), "trials": total}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="data/embedded")
    ap.add_argument("--tasks", nargs="+", default=None)
    ap.add_argument(
        "--method",
        choices=FIT_METHODS,
        default=DEFAULT_METHOD,
        help="fit method (default nuts; fast: the approximation)",
    )
    args = ap.parse_args(argv)
    FIT["method"] = args.method

    trials = load_any(args.data)
    if args.tasks:
        trials = [t for t in trials if t.attrs["task"] in args.tasks]
    by: dict[str, list] = {}
    for t in trials:
        by.setdefault(str(t.attrs["task"]), []).append(t)
    start = time.perf_counter()
    full = MotionLibrary(**FIT).fit(by, random_seed=0)
    learn_s = time.perf_counter() - start
    tasks = full.tasks
    truth = np.array([tasks.index(str(t.attrs["task"])) for t in trials])

    per_phase = {lk: [] for lk in LIKELIHOODS}
    final = {lk: [] for lk in LIKELIHOODS}
    classify_s = {lk: [] for lk in LIKELIHOODS}
    for k, trial in enumerate(tqdm(trials, desc="leave one trial out", unit="trial", disable=None)):
        fold = _fold_library(full, str(trial.attrs["task"]), str(trial.attrs["trial_id"]), k)
        for lk in LIKELIHOODS:
            t0 = time.perf_counter()
            c = beliefs_from_evidence(evidence(fold, trial, likelihood=lk))
            classify_s[lk].append(time.perf_counter() - t0)
            per_phase[lk].append(c.beliefs.values)
            final[lk].append(c.final.values)
    n_steps = min(b.shape[0] for b in per_phase["both"])
    steps = list(c.beliefs[dims.PHASE].values[:n_steps])
    print(
        f"## Leave-one-trial-out classification: {args.data}, {len(trials)} trials, "
        f"{len(tasks)} tasks\n"
    )
    print("| likelihood | after phase | " + " | ".join(steps) + " |")
    print("|---|---|" + "---:|" * n_steps)
    for lk in LIKELIHOODS:
        rows = per_phase[lk]
        accs = [
            np.mean([b[j].argmax() == y for b, y in zip(rows, truth, strict=True)])
            for j in range(n_steps)
        ]
        mean_true = [
            np.mean([b[j, y] for b, y in zip(rows, truth, strict=True)]) for j in range(n_steps)
        ]
        print(f"| {lk} | accuracy | " + " | ".join(f"{a:.3f}" for a in accs) + " |")
        print(
            f"| {lk} | mean belief in the true task | "
            + " | ".join(f"{m:.3f}" for m in mean_true)
            + " |"
        )
    print()
    print("| likelihood | final accuracy | log loss | Brier | ECE | classify (ms) |")
    print("|---|---:|---:|---:|---:|---:|")
    for lk in LIKELIHOODS:
        s = scores(np.asarray(final[lk]), truth)
        print(
            f"| {lk} | {s['accuracy']:.3f} | {s['log_loss']:.3f} | {s['brier']:.3f} "
            f"| {s['ece']:.3f} | {1000 * np.median(classify_s[lk]):.1f} |"
        )
    print(f"\nlearning all {len(tasks)} tasks from {len(trials)} trials: {learn_s:.1f} s\n")
    unknown_task = _unknown_rates(by, "task")
    new_subject = _unknown_rates(by, "subject")
    print("| unknown tasks | rate | trials |")
    print("|---|---:|---:|")
    print(
        f"| task left out of the library: reported unknown | {unknown_task['rate']:.3f} "
        f"| {unknown_task['trials']} |"
    )
    print(
        f"| known task, new subject: reported unknown | {new_subject['rate']:.3f} "
        f"| {new_subject['trials']} |"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
