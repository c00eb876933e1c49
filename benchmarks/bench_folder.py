"""Cross-validation on any labelled folder of trials, against 1-NN DTW.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_folder.py DATA [--folds 5 | --test DIR]
        [--per-class 40] [--method fast] [--config FILE | --preset NAME] [--out FILE]

``DATA`` holds one folder per class (``DATA/CLASS/...``), each with the trials of
that class in any form ``motionpatterns learn`` reads (position CSVs, trial
files, session folders). It is a user's question before trusting the tool: how
well are new trials of my own recordings recognised?

With ``--test DIR`` (the same class folders) the split is fixed instead: ``DATA`` is learned
once and ``DIR``'s trials are classified, as a data set's own train and test sets are used.

Protocol: the trials of each class, in sorted order, are dealt to ``--folds``
folds (trial ``i`` to fold ``i mod K``); fold ``k`` learns every class from the
trials of the other folds with the settings a new user gets (no ``--config``
unless given: every choice is made inside ``learn``) and classifies the
held-out trials, whole and after 20 % and 50 % of their samples (trials in
progress), all classes learned together as ``learn CORPUS/`` does. With
``--one-by-one`` each class is learned alone and the libraries joined, as
``learn TRIALS --task CLASS`` one class at a time builds a library (the weights of
the evidence are then not chosen on held-out trials). The same held-out series go
to tslearn's 1-NN DTW on the raw positions and on z-normalised ones (per axis),
resampled to 100 points, prefixes against training series cut alike (as in
``bench_robust``).

Columns: accuracy after 20 / 50 / 100 %, log loss and top-label ECE of the
final beliefs (one-hot votes for DTW, clipped at 1e-12), ECE after 20 and 50 %,
the share of held-out trials reported unknown (each is a false unknown), and,
with ``--unknown``, the share of a class's held-out trials reported unknown when
that class is left out of the library (fold 0; should be large). With
``--out``, a reliability diagram of motionpatterns' beliefs beside the table (PNG).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))

import lasa_baselines as bl
from bench_robust import _dtw_one, reliability_figure

from motionpatterns.io.format import position_trial
from motionpatterns.io.load import load_any
from motionpatterns.model.methods import DEFAULT_METHOD, FIT_METHODS
from motionpatterns.recognize import MotionLibrary, classify
from motionpatterns.recognize.library import merge_libraries
from motionpatterns.settings import read_settings

FRACTIONS = (0.2, 0.5, 1.0)
METHODS = ("motionpatterns", "1-NN DTW", "z-normalised 1-NN DTW")


def read_classes(data: Path, per_class: int | None) -> dict[str, list[Any]]:
    """Every class folder's trials, sorted, at most ``per_class`` of each."""
    out = {}
    for folder in sorted(p for p in data.iterdir() if p.is_dir() and not p.name.startswith(".")):
        trials = load_any(folder)
        out[folder.name] = trials[:per_class] if per_class else trials
    if len(out) < 2:
        raise SystemExit(f"{data}: needs at least two class folders, found {len(out)}")
    return out


def _series(ds: Any) -> tuple[np.ndarray, np.ndarray]:
    pos = ds["position"]
    if "sensor" in pos.dims:  # a multi-sensor trial: the first position sensor
        pos = pos.isel(sensor=0)
    return ds["time"].values, np.asarray(pos.transpose("time", "axis").values, dtype=float)


def _cut(ds: Any, f: float, task: str) -> Any:
    if f >= 1.0:
        return ds
    t, p = _series(ds)
    keep = max(2, round(t.size * f))
    units = str(ds["position"].attrs.get("units", "mm"))
    return position_trial(t[:keep], p[:keep], task=task, trial_id=f"{task}_q", units=units)


def _filled(p: np.ndarray) -> np.ndarray:
    """Positions with missing samples filled linearly (DTW reads no NaN)."""
    p = p.copy()
    i = np.arange(p.shape[0])
    for a in range(p.shape[1]):
        bad = ~np.isfinite(p[:, a])
        if bad.any() and (~bad).any():
            p[bad, a] = np.interp(i[bad], i[~bad], p[~bad, a])
    return p


def _learn(train: dict[str, list[Any]], fit: dict[str, Any], one_by_one: bool) -> Any:
    """The classes learned together (``learn CORPUS/``), or each alone and joined (as
    ``learn TRIALS --task CLASS --out FOLDER/`` one class at a time)."""
    if not one_by_one:
        return MotionLibrary(**fit).fit(train, random_seed=0)
    alone = [MotionLibrary(**fit).fit({c: v}, random_seed=0) for c, v in train.items()]
    return merge_libraries(alone)


def _splits(
    data: dict[str, list[Any]], k_folds: int, test: dict[str, list[Any]] | None
) -> list[tuple[dict[str, list[Any]], list[tuple[int, Any]]]]:
    """(training trials per class, held-out (class index, trial)) of every fold, or the one
    split of ``data`` learned and ``test`` classified."""
    classes = list(data)
    if test is not None:
        return [(data, [(g, d) for g, c in enumerate(classes) for d in test.get(c, [])])]
    return [
        (
            {c: [d for i, d in enumerate(v) if i % k_folds != k] for c, v in data.items()},
            [
                (g, d)
                for g, c in enumerate(classes)
                for i, d in enumerate(data[c])
                if i % k_folds == k
            ],
        )
        for k in range(k_folds)
    ]


def run(
    data: dict[str, list[Any]],
    k_folds: int,
    fit: dict[str, Any],
    unknown: bool,
    one_by_one: bool = False,
    test: dict[str, list[Any]] | None = None,
) -> dict[str, Any]:
    classes = list(data)
    probs: dict[str, dict[float, list[np.ndarray]]] = {
        m: {f: [] for f in FRACTIONS} for m in METHODS
    }
    truth: list[int] = []
    flags: list[bool] = []
    times: dict[str, list[float]] = {"learn_s": [], "classify_s": []}
    detected: list[bool] = []
    aligned: list[str] = []  # each fold's alignment: chosen by learn, or "set"
    splits = _splits(data, k_folds, test)
    for k, (train, held) in enumerate(tqdm(splits, desc="folds", unit="fold", disable=None)):
        start = time.perf_counter()
        lib = _learn(train, fit, one_by_one)
        times["learn_s"].append(time.perf_counter() - start)
        choice = getattr(lib, "alignment_choice_", None)
        aligned.append("set" if choice is None else str(choice["reference"]))
        arrays = {c: [_filled(_series(d)[1]) for d in v] for c, v in train.items()}
        for g, d in tqdm(held, desc=f"fold {k}", unit="trial", leave=False, disable=None):
            truth.append(g)
            for f in FRACTIONS:
                q = _cut(d, f, classes[g])
                start = time.perf_counter()
                c = classify(lib, q, partial=f < 1.0)
                if f == 1.0:
                    times["classify_s"].append(time.perf_counter() - start)
                    flags.append(c.decision == "unknown")
                probs["motionpatterns"][f].append(c.final.sel(task=classes).values)
                series = _filled(_series(q)[1])
                for m, z in (("1-NN DTW", False), ("z-normalised 1-NN DTW", True)):
                    probs[m][f].append(_dtw_one(arrays, classes, series, f, z=z))
        if unknown and k == 0:
            detected = _left_out(train, held, classes, fit)
    return {
        "classes": classes,
        "probs": {m: {f: np.array(v) for f, v in pf.items()} for m, pf in probs.items()},
        "truth": np.array(truth),
        "unknown": np.array(flags),
        "detected": np.array(detected),
        "times": times,
        "aligned": aligned,
    }


def _left_out(
    train: dict[str, list[Any]], held: list[tuple[int, Any]], classes: list[str], fit: dict
) -> list[bool]:
    """The first split's held-out trials of each class, against the library of the other
    classes."""
    single = {}
    for c in tqdm(classes, desc="one-class libraries", unit="class", leave=False, disable=None):
        single[c] = MotionLibrary(**fit).fit({c: train[c]}, random_seed=0)
    out = []
    for g, c in enumerate(
        tqdm(classes, desc="leave one class out", unit="class", leave=False, disable=None)
    ):
        lib = merge_libraries([single[o] for o in classes if o != c])
        out.extend(classify(lib, d).decision == "unknown" for h, d in held if h == g)
    return out


def table(result: dict[str, Any]) -> str:
    truth = result["truth"]
    lines = [
        "| method | acc 20 % | acc 50 % | acc 100 % | log loss | ECE 20 / 50 / 100 % | unknown |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for m in METHODS:
        p = result["probs"][m]
        acc = [float(np.mean(p[f].argmax(1) == truth)) for f in FRACTIONS]
        ll = max(bl.log_loss(np.clip(p[1.0][np.arange(truth.size), truth], 1e-12, 1.0)), 0.0)
        ece = [bl.ece(p[f], truth) for f in FRACTIONS]
        unk = f"{np.mean(result['unknown']):.3f}" if m == "motionpatterns" else ""
        lines.append(
            f"| {m} | {acc[0]:.3f} | {acc[1]:.3f} | {acc[2]:.3f} | {ll:.3f} | "
            + " / ".join(f"{e:.3f}" for e in ece)
            + f" | {unk} |"
        )
    return "\n".join(lines)


def confusion(result: dict[str, Any]) -> str:
    """The whole trials' confusions of motionpatterns: true -> predicted (count)."""
    truth, pred = result["truth"], result["probs"]["motionpatterns"][1.0].argmax(1)
    names = result["classes"]
    pairs: dict[tuple[str, str], int] = {}
    for t, p in zip(truth, pred, strict=True):
        if t != p:
            pairs[(names[t], names[p])] = pairs.get((names[t], names[p]), 0) + 1
    return ", ".join(f"{a} -> {b} ({n})" for (a, b), n in sorted(pairs.items())) or "none"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("data", type=Path, help="a folder with one folder of trials per class")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument(
        "--test",
        type=Path,
        default=None,
        help="a folder of held-out trials, one folder per class: DATA is learned once and "
        "these are classified (a fixed split instead of --folds)",
    )
    ap.add_argument("--per-class", type=int, default=None, help="at most this many trials each")
    ap.add_argument("--method", choices=FIT_METHODS, default=DEFAULT_METHOD)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--preset", default=None)
    ap.add_argument("--unknown", action="store_true", help="also leave each class out (fold 0)")
    ap.add_argument(
        "--one-by-one",
        action="store_true",
        help="learn each class alone and join them (learn --task, one class at a time)",
    )
    ap.add_argument("--out", type=Path, default=None, help="also write the table (Markdown)")
    args = ap.parse_args(argv)
    config, model_config = read_settings(args.config, args.preset)
    fit: dict[str, Any] = {"method": args.method}
    if config:
        fit["config"] = config
    if model_config:
        fit["model_config"] = model_config
    data = read_classes(args.data, args.per_class)
    n = {c: len(v) for c, v in data.items()}
    test = read_classes(args.test, args.per_class) if args.test else None
    result = run(data, args.folds, fit, args.unknown, args.one_by_one, test)
    t = result["times"]
    split = f"--test {args.test.name}" if args.test else f"--folds {args.folds}"
    text = (
        f"`bench_folder.py {args.data.name} {split} --method {args.method}"
        + (" --one-by-one" if args.one_by_one else "")
        + "`: "
        f"{len(n)} classes, {sum(n.values())} trials ({json.dumps(n)})\n\n"
        + table(result)
        + f"\n\nwhole-trial confusions: {confusion(result)}\n"
        + f"learn {np.mean(t['learn_s']):.1f} s per fold; classify one whole trial "
        + f"{1000 * np.median(t['classify_s']):.0f} ms (median); alignment per fold: "
        + ", ".join(result["aligned"])
        + "\n"
    )
    if result["detected"].size:
        text += f"left out of the library, reported unknown: {np.mean(result['detected']):.3f}\n"
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        p, truth = result["probs"]["motionpatterns"], result["truth"]
        mp = {"motionpatterns": {f: [(p[f], truth)] for f in FRACTIONS}}
        png = reliability_figure(
            {args.data.name: {"probs": {"all": mp}}}, args.out.with_suffix(".png")
        )
        text += f"reliability diagram: {png}\n"
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
