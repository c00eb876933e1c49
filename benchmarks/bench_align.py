"""Benchmark of the DTW alignment of trials against tslearn's raw DTW functions.

Run ``python benchmarks/bench_align.py [--quick]``. For 7, 50 and 500 position-only
3-D trials of 1,000 samples (``--quick``: 7 and 50) it times

* ``align_trials`` on the trial Datasets (medoid reference, no band), and
* the same DTW work done with tslearn directly on the same normalised arrays:
  ``cdist_dtw`` on the same medoid candidates, then one ``dtw_path`` per trial to
  the same reference.

The medoid is searched among at most ``DEFAULT_MAX_CANDIDATES`` evenly spaced
trials (all trials up to that number), so both sides compute the same number of
DTW matrices. A last row aligns 50 multi-sensor trials (all sensors warped).
Each case runs both sides alternately (7 trials: 7 times, 50: twice, else once)
and keeps the fastest. Wall-clock times are printed; the ns per DTW cell and the
overhead (project / raw tslearn - 1) use process CPU time, which other processes
on the machine disturb less (everything runs on one thread).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time

import numpy as np
import xarray as xr
from tslearn.metrics import cdist_dtw, dtw_path

from motionpatterns import dims
from motionpatterns.align import align_trials
from motionpatterns.align.core import DEFAULT_MAX_CANDIDATES, candidate_indices
from motionpatterns.io.format import FORMAT_VERSION, position_trial

N_SAMPLES = 1000
RATE = 240.0


def _curve(s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(1.0, 0.05, 3)
    return np.stack(
        [
            10 * a[0] * np.sin(2.0 * s),
            8 * a[1] * (1 - np.cos(3.0 * s)),
            5 * a[2] * s**2 + 0.3 * np.sin(9 * s),
        ],
        axis=-1,
    ) + rng.normal(0, 0.02, (s.size, 3))


def _params(n_trials: int, rng: np.random.Generator) -> list[np.ndarray]:
    u = np.linspace(0.0, 1.0, N_SAMPLES)
    return [u ** rng.uniform(0.7, 1.4) for _ in range(n_trials)]


def position_trials(n_trials: int, seed: int = 0) -> list[xr.Dataset]:
    """Position-only 3-D trials with random monotone time warps."""
    rng = np.random.default_rng(seed)
    t = np.arange(N_SAMPLES) / RATE
    return [
        position_trial(t, _curve(s, rng), task="bench", subject="s0", trial_id=f"b{k}")
        for k, s in enumerate(_params(n_trials, rng))
    ]


def multisensor_trials(n_trials: int, seed: int = 0) -> list[xr.Dataset]:
    """Multi-sensor trials (four fingertips, object, tactile, glove, phase codes)."""
    rng = np.random.default_rng(seed)
    t = np.arange(N_SAMPLES) / RATE
    out = []
    for k, s in enumerate(_params(n_trials, rng)):
        hand = _curve(s, rng)
        fpos = hand[:, None, :] + rng.normal(0, 0.5, (1, 4, 3))
        out.append(
            xr.Dataset(
                {
                    dims.FINGER_POSITION: ((dims.TIME, dims.FINGER, dims.AXIS), fpos),
                    dims.FINGER_ORIENTATION: (
                        (dims.TIME, dims.FINGER, dims.ANGLE),
                        fpos * 3.0,
                    ),
                    dims.OBJECT_POSITION: ((dims.TIME, dims.AXIS), hand * 0.5),
                    dims.OBJECT_ORIENTATION: ((dims.TIME, dims.ANGLE), hand * 2.0),
                    dims.TACTILE_FORCE: (
                        (dims.TIME, dims.REGION),
                        np.outer(np.sin(np.pi * s), np.arange(1, 7)),
                    ),
                    dims.GLOVE_FLEXURE: (
                        (dims.TIME, dims.JOINT),
                        np.cos(np.outer(s, np.linspace(1, 3, len(dims.JOINTS)))),
                    ),
                    dims.PHASE_TRUE: ((dims.TIME,), np.minimum((s * 5).astype(np.int64), 4)),
                    dims.FINGER_POSITION + dims.FILLED_SUFFIX: (
                        (dims.TIME,),
                        rng.random(N_SAMPLES) < 0.01,
                    ),
                },
                coords={
                    dims.TIME: t,
                    dims.FINGER: list(dims.FINGERS),
                    dims.AXIS: list(dims.AXES_3D),
                    dims.ANGLE: list(dims.ANGLES),
                    dims.REGION: list(dims.REGIONS),
                    dims.JOINT: list(dims.JOINTS),
                },
                attrs={
                    "task": "bench",
                    "subject": "s0",
                    "trial_id": f"m{k}",
                    "format_version": FORMAT_VERSION,
                },
            )
        )
    return out


def raw_tslearn(series: list[np.ndarray]) -> tuple[float, float, int]:
    """The same DTW work with tslearn directly; returns (wall s, CPU s, DTW cells)."""
    t0, c0 = time.perf_counter(), time.process_time()
    cand = candidate_indices(len(series), DEFAULT_MAX_CANDIDATES)
    dist = cdist_dtw(np.stack([series[i] for i in cand]), be="numpy")
    ref = series[int(cand[int(np.argmin(dist.sum(axis=1)))])]
    for x in series:
        dtw_path(x, ref, be="numpy")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    k = len(cand)
    cells = k * (k - 1) // 2 * N_SAMPLES**2 + len(series) * N_SAMPLES * ref.shape[0]
    return wall, cpu, cells


def _features(trials: list[xr.Dataset]) -> list[np.ndarray]:
    if dims.POSITION in trials[0]:
        raw = [ds[dims.POSITION].values for ds in trials]
    else:
        raw = [
            ds[dims.FINGER_POSITION].sel(finger=["thumb", "index", "middle"]).mean("finger").values
            for ds in trials
        ]
    pooled = np.concatenate(raw)
    mean, std = pooled.mean(axis=0), pooled.std(axis=0)
    return [(x - mean) / std for x in raw]


def bench(label: str, trials: list[xr.Dataset], repeats: int) -> dict[str, object]:
    feats = _features(trials)
    raw_w, raw_c, proj_w, proj_c = [], [], [], []
    cells = 0
    for _ in range(repeats):
        w, c, cells = raw_tslearn(feats)
        raw_w.append(w)
        raw_c.append(c)
        t0, c0 = time.perf_counter(), time.process_time()
        align_trials(trials)
        proj_w.append(time.perf_counter() - t0)
        proj_c.append(time.process_time() - c0)
    return {
        "label": label,
        "n": len(trials),
        "candidates": len(candidate_indices(len(trials), DEFAULT_MAX_CANDIDATES)),
        "raw": min(raw_w),
        "proj": min(proj_w),
        "ns_raw": min(raw_c) / cells * 1e9,
        "ns_proj": min(proj_c) / cells * 1e9,
        "overhead": min(proj_c) / min(raw_c) - 1.0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only 7 and 50 trials")
    args = parser.parse_args()

    warm = position_trials(3)
    align_trials([ds.isel(time=slice(0, 50)) for ds in warm])  # compile tslearn's kernels
    cases = [("position 3-D", 7, 7), ("position 3-D", 50, 2)]
    if not args.quick:
        cases.append(("position 3-D", 500, 1))
    rows = [bench(label, position_trials(n), r) for label, n, r in cases]
    if not args.quick:
        rows.append(bench("multi-sensor", multisensor_trials(50), 1))

    print(f"DTW alignment, {N_SAMPLES} samples per trial, medoid reference, no band")
    print(f"(medoid among at most {DEFAULT_MAX_CANDIDATES} evenly spaced trials)\n")
    print(
        "| trials | kind | medoid candidates | align_trials wall (s) | raw tslearn wall (s) "
        "| ns/cell project (CPU) | ns/cell tslearn (CPU) | overhead (CPU) |"
    )
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['n']} | {r['label']} | {r['candidates']} | {r['proj']:.3f} | {r['raw']:.3f} "
            f"| {r['ns_proj']:.2f} | {r['ns_raw']:.2f} | {100 * r['overhead']:+.1f} % |"
        )


if __name__ == "__main__":
    main()
