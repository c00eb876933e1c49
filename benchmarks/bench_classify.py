"""Leave-one-trial-out classification on the embedded data: accuracy per phase and calibration.

    python benchmarks/bench_classify.py [--data data/embedded] [--tasks ...]
    python benchmarks/bench_classify.py --speed [--n-tasks 3 30 300] [--folder]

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

Speed (``--speed``): LASA shapes (fold 0: each shape learned from demonstrations
1-6 with the fast posterior and the settings of ``bench_lasa.py``) in libraries
of 3, 30 and 300 tasks (beyond 30, copies of the shapes turned by 12, 24, ...
degrees, which the default invariance tells apart; learned 30 at a time and
joined, as a folder of libraries is; at most 30 queries spread over the
tasks). Classifying each held-out whole demonstration with the default
settings (both likelihoods, 200 draws) is timed, best of 3 passes over the
queries, next to tslearn's 1-NN DTW on the same queries and training
demonstrations in the same run (resampled to 100 points, as in
``lasa_baselines.py``; each query timed once, the mean). Also timed: reading
the library file, reading a folder of one file per task (``--folder``, up to 30
tasks; it is learned task by task first, which takes a minute for 30 tasks): its
first read, which merges the files and keeps the merged copy in the folder, and
the reads after it (best of 3),
the first half of each query classified as a trial in progress (``partial``),
and the command line ``motionpatterns classify TRIAL.csv --models LIBRARY
--json`` in a new process (wall time, interpreter start included, best of 3), with
Python's bytecode cache on, as an installed package has it (this machine sets
PYTHONDONTWRITEBYTECODE; the time without bytecode is reported beside it).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import copy
import functools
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


def _best_per_query(func, queries: list, repeats: int = 3) -> float:
    """Seconds per query of ``func`` over ``queries``, the best of ``repeats`` passes."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for q in queries:
            func(q)
        best = min(best, (time.perf_counter() - t0) / len(queries))
    return float(best)


def _best_wall(cmd: list[str], repeats: int = 3, env: dict | None = None) -> float:
    import subprocess

    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=False, capture_output=True, env=env)
        best = min(best, time.perf_counter() - t0)
    return float(best)


def _bytecode_env(folder: str) -> dict:
    """The environment with Python's bytecode cache on (in ``folder``), as an installed
    package has it; this machine sets PYTHONDONTWRITEBYTECODE, so that every process
    would otherwise compile every module it imports from source."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = folder
    return env


def _cli_walls(cmd: list[str], tmp: str) -> tuple[float, float | None]:
    """Best wall time of ``cmd`` with bytecode cached (after one run that writes it), and
    without bytecode where this machine runs without it (else None)."""
    env = _bytecode_env(f"{tmp}/pycache")
    _best_wall(cmd, repeats=1, env=env)  # writes the bytecode
    cached = _best_wall(cmd, env=env)
    bare = _best_wall(cmd) if os.environ.get("PYTHONDONTWRITEBYTECODE") else None
    return cached, bare


def _turned(trial, degrees: float):
    """A position-only trial turned about the origin in the plane of its first two axes."""
    a = np.deg2rad(degrees)
    rot = np.eye(trial.sizes["axis"])
    rot[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    pos = trial["position"].transpose("time", "axis")
    return trial.assign(position=pos.copy(data=pos.values @ rot.T))


def speed_rows(n_tasks: list[int], folder: bool) -> list[dict]:
    """The speed measurements of ``--speed`` (see the module), one row per library size."""
    import sys
    import tempfile
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_lasa
    import lasa_baselines as bl

    from motionpatterns.io.lasa import lasa_arrays, lasa_shapes, load_lasa
    from motionpatterns.io.positions import write_position_csv
    from motionpatterns.recognize.library import load_libraries, merge_libraries
    from motionpatterns.recognize.store import learn_task

    base = lasa_shapes("30")
    trials = load_lasa(base)
    arrays = lasa_arrays(base)
    if max(n_tasks) > len(base):  # more tasks: each shape turned by 12, 24, ... degrees
        copies = -(-max(n_tasks) // len(base))
        for k in range(1, copies):
            for s in base:
                trials[f"{s}_r{12 * k}"] = [_turned(d, 12.0 * k) for d in trials[s]]
                arrays[f"{s}_r{12 * k}"] = np.stack(
                    [d["position"].transpose("time", ...).values for d in trials[f"{s}_r{12 * k}"]]
                )
    shapes_all = list(trials)
    rows = []
    for n in n_tasks:
        shapes = shapes_all[:n]
        train = {s: trials[s][1:] for s in shapes}
        # at most 30 queries, spread over the tasks
        picked = [shapes[i] for i in np.linspace(0, n - 1, min(n, 30)).round().astype(int)]
        queries = [trials[s][0] for s in picked]
        t0 = time.perf_counter()
        parts = [  # learned 30 tasks at a time and joined (what a folder of libraries does)
            MotionLibrary(
                config=bench_lasa.CONFIG, model_config=bench_lasa.MODEL_CONFIG, method="fast"
            ).fit({s: train[s] for s in shapes[i : i + 30]}, random_seed=0)
            for i in range(0, n, 30)
        ]
        lib = parts[0] if len(parts) == 1 else merge_libraries(parts)
        learn_s = time.perf_counter() - t0
        row = {"tasks": n, "demonstrations": 6 * n, "learn_s": learn_s}
        classify(lib, queries[0])  # compiles the kernels of a new process, fills the caches
        row["classify_ms"] = 1e3 * _best_per_query(functools.partial(classify, lib), queries)
        # a trial in progress: the first half of each query
        halves = [q.isel(time=slice(0, q.sizes["time"] // 2)) for q in queries]
        in_progress = functools.partial(classify, lib, partial=True)
        in_progress(halves[0])
        row["partial_ms"] = 1e3 * _best_per_query(in_progress, halves)
        dtw = bl.knn_dtw_fold(
            {s: arrays[s][1:] for s in shapes}, {s: arrays[s][0] for s in picked}, [1.0]
        )
        row["dtw_ms"] = 1e3 * float(np.mean(dtw["classify_s"]))
        with tempfile.TemporaryDirectory() as tmp:
            path = lib.save(Path(tmp) / "library.nc")
            row["file_mb"] = path.stat().st_size / 1e6
            row["load_s"] = _best_per_query(lambda p: MotionLibrary.load(p), [path])
            csv = write_position_csv(queries[0], Path(tmp) / "trial.csv")
            cli = [sys.executable, "-m", "motionpatterns", "classify", str(csv), "--json"]
            row["cli_s"], row["cli_bare_s"] = _cli_walls([*cli, "--models", str(path)], tmp)
            if folder and n <= len(base):
                for s in shapes:
                    learn_task(
                        s,
                        train[s],
                        f"{tmp}/tasks/",
                        config=bench_lasa.CONFIG,
                        model_config=bench_lasa.MODEL_CONFIG,
                        method="fast",
                        random_seed=0,
                        quiet=True,
                    )
                # the first read merges the files and keeps the merged copy in the folder
                start = time.perf_counter()
                load_libraries(f"{tmp}/tasks")
                row["merge_folder_s"] = time.perf_counter() - start
                row["load_folder_s"] = _best_per_query(load_libraries, [f"{tmp}/tasks"])
                row["cli_folder_s"], _ = _cli_walls([*cli, "--models", f"{tmp}/tasks"], tmp)
        rows.append(row)
    return rows


def print_speed(rows: list[dict]) -> None:
    """The ``--speed`` table in Markdown."""
    print(
        "| tasks (demonstrations) | classify one trial (ms) | 1-NN DTW (ms) | DTW / ours "
        "| trials per second | first half, in progress (ms) | read the library (s) "
        "| CLI classify, wall (s), bytecode cached | ... without bytecode |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        load = f"{r['load_s']:.3f} ({r['file_mb']:.1f} MB)"
        cli = f"{r['cli_s']:.2f}"
        if "load_folder_s" in r:
            load += (
                f"; folder of {r['tasks']} files {r['load_folder_s']:.3f} "
                f"(first read, merging: {r['merge_folder_s']:.2f})"
            )
            cli += f"; folder {r['cli_folder_s']:.2f}"
        bare = "" if r.get("cli_bare_s") is None else f"{r['cli_bare_s']:.2f}"
        print(
            f"| {r['tasks']} ({r['demonstrations']}) | {r['classify_ms']:.1f} "
            f"| {r['dtw_ms']:.1f} | {r['dtw_ms'] / r['classify_ms']:.2f} "
            f"| {1e3 / r['classify_ms']:.0f} | {r['partial_ms']:.1f} | {load} | {cli} | {bare} |"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", action="store_true", help="the speed table (see the module)")
    ap.add_argument("--n-tasks", nargs="+", type=int, default=[3, 30, 300])
    ap.add_argument("--folder", action="store_true", help="--speed: also a folder of task files")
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
    if args.speed:
        print_speed(speed_rows(args.n_tasks, args.folder))
        return 0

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
