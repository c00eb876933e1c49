"""Latency of one online update with 30 learned tasks (LASA handwriting shapes).

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_online.py

Learns the 30 LASA shapes (demonstrations 1-6), then times
:meth:`OnlineTracker.update` for one completed phase of a held-out demonstration,
with the feature counts alone and with the shape evidence too, at 200 and 500
posterior draws (median of 200 updates). The cost depends on the draws and the
tasks, not on the number of training demonstrations.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time

import numpy as np

from motionpatterns.io.lasa import load_lasa
from motionpatterns.recognize import MotionLibrary, OnlineTracker
from motionpatterns.recognize.classify import evidence

#: the update latency does not depend on how the posterior was fitted: the approximation
#: fits the 30 shapes in seconds
FIT = {"method": "fast"}

CONFIG = {"segment": {"method": "arclength", "n_phases": 5}, "align": {"reference": "time"}}


def _median_ms(tracker: OnlineTracker, counts, shape, n: int = 200) -> float:
    times = []
    for _ in range(n):
        tracker.reset()
        t0 = time.perf_counter()
        tracker.update(counts, shape)
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times[10:]))


def main() -> int:
    data = load_lasa()
    train = {s: v[1:] for s, v in data.items()}
    lib = MotionLibrary(config=CONFIG, model_config={"segments_per_phase": 3}, **FIT).fit(
        train, random_seed=0
    )
    print("| draws | tasks | features (ms) | features + shape (ms) |")
    print("|---:|---:|---:|---:|")
    for draws in (200, 500):
        ev = evidence(lib, data["GShape"][0], likelihood="both", max_draws=draws)
        tracker = OnlineTracker(lib, max_draws=draws)
        counts = {t: {k: c[0] for k, c in ev.counts[t].items()} for t in lib.tasks}
        shape = {t: (parts[:, :, 0], w) for t, (parts, w) in ev.shape_parts.items()}
        feats = _median_ms(tracker, counts, None)
        both = _median_ms(tracker, counts, shape)
        print(f"| {draws} | {len(lib.tasks)} | {feats:.2f} | {both:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
