"""Robustness: held-out LASA demonstrations drawn differently, against 1-NN DTW.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_robust.py [--folds 0 1 2]
        [--rows none shift10 ...] [--out benchmarks/results/robust.md]

Protocol: LASA-30 (30 shapes x 7 demonstrations), fold k learns every shape from
the other 6 demonstrations with the default settings (no ``--config``: a new
user's first run) and classifies demonstration k of every shape after it has
been changed as the row says. Nothing of the benchmark is tuned per row: the
library of a fold is learned once.

Rows: as recorded; shifted 10 mm; scaled 0.6 and 1.5 about the centroid and
about the end point; turned 15 and 30 degrees about the centroid; a changed
speed profile (slow start, fast end: the path is resampled at ``s**2`` of its
time); a quarter of the sampling rate; Gaussian noise of 0.3 mm; 5 % of the
samples dropped and irregular timestamps (both read back through a position CSV,
as a user's file would be); 1 s of rest (noise 0.05 mm) before the movement.

Simulated rows: subject 4 of the simulated experiment (7 trials of each of the
3 tasks; the embedded library holds subjects 1-3) as recorded, without the
tactile sensor, without the object tracker, with the tactile clock 0.3 s late
(its measured offset wrong by 0.3 s), and with doubled sensor noise. A session
the sync refuses counts as refused (not classified).

Columns: accuracy after 20 %, 50 % and 100 % of the samples (prefixes are
classified as trials in progress), log loss of the final beliefs, top-label ECE
after 20, 50 and 100 % (with ``--out``, reliability diagrams of the same beside
the table, as a PNG), and the share of final decisions "unknown"
(motionpatterns only; every test shape is known, so each is a false unknown).
1-NN DTW (tslearn, on the series resampled to 100 points; prefixes against the
training series cut alike, as in ``lasa_baselines``) and z-normalised 1-NN DTW
(each series scaled to zero mean and unit variance per axis first) see the same
changed series; their beliefs are one-hot votes, clipped at 1e-12 for the log
loss.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))

import lasa_baselines as bl

from motionpatterns.io.format import position_trial
from motionpatterns.io.lasa import lasa_shapes, load_lasa
from motionpatterns.io.positions import read_position_csv, write_position_csv
from motionpatterns.model.methods import DEFAULT_METHOD, FIT_METHODS
from motionpatterns.recognize import MotionLibrary, classify

#: how the libraries of this run are fitted (``--method``; NUTS by default)
FIT: dict[str, Any] = {"method": DEFAULT_METHOD}

FRACTIONS = (0.2, 0.5, 1.0)
Series = tuple[np.ndarray, np.ndarray]  # (time (n,), position (n, 2))


def _turn(p: np.ndarray, deg: float, about: np.ndarray) -> np.ndarray:
    a = np.deg2rad(deg)
    r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return (p - about) @ r.T + about


def _scaled(f: float, about: str) -> Callable[[Series, np.random.Generator], Series]:
    def run(s: Series, rng: np.random.Generator) -> Series:
        t, p = s
        c = p.mean(0) if about == "centroid" else p[-1]
        return t, c + f * (p - c)

    return run


def _speed(s: Series, rng: np.random.Generator) -> Series:
    t, p = s
    u = np.linspace(0.0, 1.0, t.size) ** 2 * (t.size - 1)
    return t, np.stack([np.interp(u, np.arange(t.size), p[:, a]) for a in range(2)], axis=-1)


def _drop(s: Series, rng: np.random.Generator) -> Series:
    t, p = s
    keep = np.sort(rng.choice(t.size, size=int(0.95 * t.size), replace=False))
    keep[0], keep[-1] = 0, t.size - 1
    return t[np.unique(keep)], p[np.unique(keep)]


def _irregular(s: Series, rng: np.random.Generator) -> Series:
    t, p = s
    at = np.sort(rng.uniform(t[0], t[-1], size=t.size))
    at[0], at[-1] = t[0], t[-1]
    return at, np.stack([np.interp(at, t, p[:, a]) for a in range(2)], axis=-1)


def _rest(s: Series, rng: np.random.Generator) -> Series:
    t, p = s
    dt = float(np.median(np.diff(t)))
    n = round(1.0 / dt)
    rest = p[0] + rng.normal(0.0, 0.05, size=(n, 2))
    return np.concatenate([t[0] + dt * np.arange(n), t + n * dt]), np.concatenate([rest, p])


#: row name -> (change, read back through a CSV)
ROWS: dict[str, tuple[Callable[[Series, np.random.Generator], Series], bool]] = {
    "as recorded": (lambda s, rng: s, False),
    "shifted 10 mm": (lambda s, rng: (s[0], s[1] + [10.0, 0.0]), False),
    "scaled 0.6 about the centroid": (_scaled(0.6, "centroid"), False),
    "scaled 1.5 about the centroid": (_scaled(1.5, "centroid"), False),
    "scaled 0.6 about the end point": (_scaled(0.6, "end"), False),
    "scaled 1.5 about the end point": (_scaled(1.5, "end"), False),
    "turned 15 deg": (lambda s, rng: (s[0], _turn(s[1], 15.0, s[1].mean(0))), False),
    "turned 30 deg": (lambda s, rng: (s[0], _turn(s[1], 30.0, s[1].mean(0))), False),
    "slow start, fast end": (_speed, False),
    "a quarter of the rate": (lambda s, rng: (s[0][::4], s[1][::4]), False),
    "noise 0.3 mm": (lambda s, rng: (s[0], s[1] + rng.normal(0, 0.3, s[1].shape)), False),
    "5 % of samples dropped": (_drop, True),
    "irregular timestamps": (_irregular, True),
    "1 s of rest before": (_rest, False),
}


def _trial(series: Series, shape: str, csv: bool, folder: Path):
    t, p = series
    ds = position_trial(t, p, task=shape, trial_id=f"{shape}_q", units="mm")
    if not csv:
        return ds
    path = write_position_csv(ds, folder / f"{shape}.csv")
    return read_position_csv(path, task=shape, units="mm")


def _cut(series: Series, f: float) -> Series:
    t, p = series
    keep = max(2, round(t.size * f))
    return t[:keep], p[:keep]


def _znorm(x: np.ndarray) -> np.ndarray:
    return (x - x.mean(-2, keepdims=True)) / np.maximum(x.std(-2, keepdims=True), 1e-12)


def _dtw_votes(train: dict, queries: dict, fraction: float, z: bool) -> np.ndarray:
    """One-hot 1-NN DTW beliefs (query, shape) as in ``lasa_baselines``.

    The training series are cut to the same fraction as the queries and both are
    resampled to ``round(100 fraction)`` points (the protocol of the LASA benchmark).
    """
    from tslearn.neighbors import KNeighborsTimeSeriesClassifier

    labels = list(train)
    n = max(2, round(bl.N_POINTS * fraction))
    x = np.concatenate([bl.prefix(train[s], fraction) for s in labels])
    y = np.concatenate([np.full(len(train[s]), g) for g, s in enumerate(labels)])
    q = np.stack([bl.resample(queries[s], n) for s in labels])
    if z:
        x, q = _znorm(x), _znorm(q)
    clf = KNeighborsTimeSeriesClassifier(n_neighbors=1, metric="dtw").fit(x, y)
    out = np.zeros((len(labels), len(labels)))
    out[np.arange(len(labels)), clf.predict(q)] = 1.0
    return out


def run(folds: list[int], rows: list[str]) -> dict:
    shapes = lasa_shapes("30")
    data = load_lasa(shapes)
    raw = {s: [(d["time"].values, d["position"].values) for d in v] for s, v in data.items()}
    methods = ("motionpatterns", "1-NN DTW", "z-normalised 1-NN DTW")
    # row -> method -> fraction -> list of (shape,) belief rows
    probs = {r: {m: {f: [] for f in FRACTIONS} for m in methods} for r in rows}
    unknown = {r: [] for r in rows}
    times = {"learn_s": [], "classify_s": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in tqdm(folds, desc="folds", unit="fold", disable=None):
            train = {s: [d for j, d in enumerate(v) if j != k] for s, v in data.items()}
            start = time.perf_counter()
            lib = MotionLibrary(**FIT).fit(train, random_seed=0)
            times["learn_s"].append(time.perf_counter() - start)
            arrays = {
                s: np.stack([p for j, (_, p) in enumerate(v) if j != k]) for s, v in raw.items()
            }
            for r in tqdm(rows, desc=f"fold {k}", unit="row", leave=False, disable=None):
                change, csv = ROWS[r]
                # a row draws the same whichever rows are run
                rng = np.random.default_rng([k, list(ROWS).index(r)])
                changed = {s: change(raw[s][k], rng) for s in shapes}
                for f in FRACTIONS:
                    rows_p = []
                    for s in shapes:
                        q = _trial(_cut(changed[s], f), s, csv, Path(tmp))
                        start = time.perf_counter()
                        c = classify(lib, q, partial=f < 1.0)
                        if f == 1.0:
                            times["classify_s"].append(time.perf_counter() - start)
                            unknown[r].append(c.decision == "unknown")
                        rows_p.append(c.final.sel(task=shapes).values)
                    truth = np.arange(len(shapes))
                    probs[r]["motionpatterns"][f].append((np.array(rows_p), truth))
                    cut = {s: _cut(changed[s], f)[1] for s in shapes}
                    for m, z in (("1-NN DTW", False), ("z-normalised 1-NN DTW", True)):
                        probs[r][m][f].append((_dtw_votes(arrays, cut, f, z=z), truth))
    return {"shapes": shapes, "probs": probs, "unknown": unknown, "times": times}


# -- a new subject of the simulated experiment --------------------------------------------

#: simulated subject held out of the library (the embedded data set has subjects 1-3)
NEW_SUBJECT = 4
SIM_TASKS = ("pick_and_place", "pick_and_lift", "push_and_slide")
SIM_TRIALS = 7


def _sim_session(task: str, trial: int, row: str, seed: int):
    from motionpatterns.simulate.core import simulate_session

    session = simulate_session(
        task, NEW_SUBJECT, trial, seed, noise_scale=2.0 if row == "doubled noise" else 1.0
    )
    if row == "tactile sensor missing":
        del session.streams["tactile"]
    if row == "object tracker missing":
        del session.streams["object"]
    if row == "tactile clock 0.3 s late":
        session.meta["clock_offsets_s"]["tactile"] -= 0.3
    return session


SIM_ROWS = (
    "as recorded",
    "tactile sensor missing",
    "object tracker missing",
    "tactile clock 0.3 s late",
    "doubled noise",
)


def run_simulated(rows: list[str], embedded: Path, seed: int = 101) -> dict:
    """A new simulated subject against the library of the embedded data set (default settings)."""
    from motionpatterns.errors import MotionPatternsError
    from motionpatterns.io import load_any
    from motionpatterns.io.format import hand_position
    from motionpatterns.io.sync import sync_session

    train_trials = load_any(embedded)
    by: dict[str, list] = {}
    for ds in train_trials:
        by.setdefault(ds.attrs["task"], []).append(ds)
    lib = MotionLibrary(**FIT).fit(by, random_seed=0)
    tasks = list(by)
    hand = lambda ds: hand_position(ds).transpose("time", "axis").values  # noqa: E731
    arrays = {t: [hand(ds) for ds in v] for t, v in by.items()}
    methods = ("motionpatterns", "1-NN DTW", "z-normalised 1-NN DTW")
    probs = {r: {m: {f: [] for f in FRACTIONS} for m in methods} for r in rows}
    unknown: dict[str, list[bool]] = {r: [] for r in rows}
    refused: dict[str, int] = dict.fromkeys(rows, 0)
    for r in tqdm(rows, desc="simulated rows", unit="row", disable=None):
        queries = []
        for task in tasks:
            for k in range(1, SIM_TRIALS + 1):
                try:
                    queries.append((task, sync_session(_sim_session(task, k, r, seed))))
                except MotionPatternsError:
                    refused[r] += 1
        for f in FRACTIONS if queries else ():
            ours, plain, znorm = [], [], []
            for _, q in queries:
                part = q.isel(time=slice(0, max(2, round(q.sizes["time"] * f))))
                c = classify(lib, part, partial=f < 1.0)
                if f == 1.0:
                    unknown[r].append(c.decision == "unknown")
                ours.append(c.final.sel(task=tasks).values)
                for z, out in ((False, plain), (True, znorm)):
                    out.append(_dtw_one(arrays, tasks, hand(part), f, z))
            truth = [tasks.index(t) for t, _ in queries]
            probs[r]["motionpatterns"][f].append((np.array(ours), truth))
            probs[r]["1-NN DTW"][f].append((np.array(plain), truth))
            probs[r]["z-normalised 1-NN DTW"][f].append((np.array(znorm), truth))
    return {"probs": probs, "unknown": unknown, "refused": refused}


def _dtw_one(arrays: dict, tasks: list[str], query: np.ndarray, fraction: float, z: bool):
    """One-hot 1-NN DTW belief of one query against training series cut alike."""
    from tslearn.neighbors import KNeighborsTimeSeriesClassifier

    n = max(2, round(bl.N_POINTS * fraction))
    cut = lambda x: bl.resample(x[: max(2, round(x.shape[0] * fraction))], n)  # noqa: E731
    x = np.stack([cut(a) for t in tasks for a in arrays[t]])
    y = np.concatenate([np.full(len(arrays[t]), g) for g, t in enumerate(tasks)])
    q = bl.resample(query, n)[None]
    if z:
        x, q = _znorm(x), _znorm(q)
    clf = KNeighborsTimeSeriesClassifier(n_neighbors=1, metric="dtw").fit(x, y)
    out = np.zeros(len(tasks))
    out[int(clf.predict(q)[0])] = 1.0
    return out


def _pooled(parts: list) -> tuple[np.ndarray, np.ndarray]:
    """Beliefs (query, class) and true classes of every fold or batch, stacked."""
    return np.concatenate([a for a, _ in parts]), np.concatenate([t for _, t in parts])


def reliability_figure(results: dict[str, dict], path: Path) -> Path:
    """Reliability diagrams of motionpatterns' beliefs after 20, 50 and 100 % (PNG).

    One panel per data set, one curve per fraction of the trial seen: the share
    of top-ranked tasks that are right against their belief, in 10 bins of the
    belief (rows pooled); a calibrated classifier lies on the diagonal.
    """
    from matplotlib.figure import Figure

    from motionpatterns.plotting import save_figure

    fig = Figure(figsize=(4.2 * len(results), 4.0), layout="constrained")
    for k, (name, result) in enumerate(results.items()):
        ax = fig.add_subplot(1, len(results), k + 1)
        ax.plot([0, 1], [0, 1], color="#888888", ls=":", lw=1, label="calibrated")
        for f in FRACTIONS:
            parts = [x for by_m in result["probs"].values() for x in by_m["motionpatterns"][f]]
            if not parts:
                continue
            p, truth = _pooled(parts)
            top, right = p.max(1), p.argmax(1) == truth
            bins = np.minimum((top * 10).astype(int), 9)
            used = [b for b in range(10) if np.any(bins == b)]
            ax.plot(
                [top[bins == b].mean() for b in used],
                [right[bins == b].mean() for b in used],
                marker="o",
                label=f"after {100 * f:.0f} %",
            )
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("belief in the top-ranked task")
        ax.set_ylabel("share right")
        ax.set_title(name)
        ax.grid(alpha=0.3, lw=0.5)
        ax.legend(fontsize="small", loc="upper left")
    return save_figure(fig, path)


def table(result: dict) -> str:
    """Markdown rows of every (row, method): accuracy per prefix, log loss, ECE, unknown."""
    lines = [
        "| row | method | acc 20 % | acc 50 % | acc 100 % | log loss | ECE 20 / 50 / 100 % "
        "| unknown |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    refused = result.get("refused", {})
    for r, by_method in result["probs"].items():
        for m, by_f in by_method.items():
            if not by_f[1.0]:
                lines.append(f"| {r} | {m} | | | | | | all {refused.get(r, 0)} refused |")
                continue
            cells, eces = [], []
            for f in FRACTIONS:
                p, truth = _pooled(by_f[f])
                cells.append(f"{np.mean(p.argmax(1) == truth):.3f}")
                eces.append(f"{bl.ece(p, truth):.3f}")
            p, truth = _pooled(by_f[1.0])
            ll = abs(bl.log_loss(p[np.arange(p.shape[0]), truth]))  # no "-0.000"
            ece = " / ".join(eces)
            unk = ""
            if m == "motionpatterns":
                unk = f"{np.mean(result['unknown'][r]):.3f}"
                if refused.get(r):
                    unk += f" ({refused[r]} refused)"
            lines.append(f"| {r} | {m} | {' | '.join(cells)} | {ll:.3f} | {ece} | {unk} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--folds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--rows", nargs="*", default=list(ROWS), choices=list(ROWS), metavar="ROW")
    ap.add_argument(
        "--sim-rows", nargs="*", default=list(SIM_ROWS), choices=SIM_ROWS, metavar="ROW"
    )
    ap.add_argument("--embedded", type=Path, default=Path("data/embedded"))
    ap.add_argument("--out", type=Path, default=None, help="also write the tables (Markdown)")
    ap.add_argument(
        "--method",
        choices=FIT_METHODS,
        default=DEFAULT_METHOD,
        help="fit method (default nuts; fast: the approximation)",
    )
    ap.add_argument(
        "--turn-sd",
        type=float,
        default=None,
        metavar="DEG",
        help="frame.turn_sd of every library (default: the library's default)",
    )
    args = ap.parse_args(argv)
    if args.sim_rows and not args.embedded.exists():  # before the LASA rows' minutes
        ap.error(f"--embedded {args.embedded}: no such folder (run from the repository root)")
    FIT["method"] = args.method
    if args.turn_sd is not None:
        FIT["config"] = {"frame": {"turn_sd": args.turn_sd}}
    text = ""
    results: dict[str, dict] = {}
    if args.rows:
        result = run(args.folds, args.rows)
        results["LASA-30, every row"] = result
        t = result["times"]
        text += "LASA-30, held-out demonstrations\n\n" + table(result)
        text += (
            f"\n\nfolds {args.folds}; learn 30 shapes {np.mean(t['learn_s']):.1f} s per fold; "
            f"classify one whole trajectory {1000 * np.median(t['classify_s']):.0f} ms (median)\n"
        )
    print(text, flush=True)  # the LASA rows, before the simulated subject's minutes
    printed = len(text)
    if args.sim_rows:
        sim = run_simulated(args.sim_rows, args.embedded)
        results[f"simulated subject {NEW_SUBJECT}, every row"] = sim
        text += (
            f"\nSimulated subject {NEW_SUBJECT} ({SIM_TRIALS} trials of each of "
            f"{len(SIM_TASKS)} tasks) against the embedded library\n\n" + table(sim) + "\n"
        )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        png = reliability_figure(results, args.out.with_suffix(".png"))
        text += f"\nreliability diagrams: {png}\n"
        args.out.write_text(text)
    print(text[printed:])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
