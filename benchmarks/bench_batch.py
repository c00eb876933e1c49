"""Batch classification on a Dask cluster: wall time, trials per second, client memory.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_batch.py [--trials 100 1000 10000]
        [--workers 1 2] [--data data/embedded]

Protocol: the three embedded tasks are learned once (fast posterior, subjects 1-2)
into a library folder; the held-out subject 3's 21 trial files are repeated until
there are N paths, and ``motionpatterns.batch.classify_many`` classifies them on a
new local cluster of 1 and of 2 single-threaded worker processes (the cluster's
start, with the workers importing the package, is timed apart). Reported per row:
wall time of the batch, trials per second, and the client process's peak resident
memory so far (its own, not the workers'; printed once before the batches too,
after learning the library and the loop below, so that what a batch adds shows:
the JSON result per trial). Beside it, the same trials read and classified in
this process one after the other (at most 200 of them, timed per trial).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import importlib
import resource
import tempfile
import time
from pathlib import Path

from motionpatterns.batch import classify_many, open_client
from motionpatterns.io.load import load_any
from motionpatterns.recognize import MotionLibrary, classify
from motionpatterns.recognize.library import load_libraries

TASKS = ("pick_and_place", "pick_and_lift", "push_and_slide")


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--data", type=Path, default=Path("data/embedded"))
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "tasks"
        for task in TASKS:
            files = [f for s in ("s1", "s2") for f in sorted(args.data.glob(f"{task}-{s}-*.nc"))]
            trials = [t for f in files for t in load_any(f)]
            MotionLibrary(method="fast").fit({task: trials}, random_seed=0).save(
                folder / f"{task}.nc"
            )
        held_out = sorted(args.data.glob("*-s3-*.nc"))
        lib = load_libraries(folder)
        classify(lib, load_any(held_out[0])[0])
        n_seq = min(200, max(args.trials))
        start = time.perf_counter()
        for k in range(n_seq):  # the work of a worker's task: read the file, classify
            classify(lib, load_any(held_out[k % len(held_out)])[0])
        seq_ms = 1e3 * (time.perf_counter() - start) / n_seq
        print(f"one process, one trial after another (read and classified): {seq_ms:.1f} ms")
        print(f"client peak memory after learning and that loop: {_peak_mib():.0f} MiB\n")
        print(
            "| trials | workers | cluster start and imports (s) | batch wall (s) "
            "| trials per second | client peak memory (MiB) | failed |"
        )
        print("|---:|---:|---:|---:|---:|---:|---:|")
        for n in args.trials:
            paths = [held_out[k % len(held_out)] for k in range(n)]
            for w in args.workers:
                start = time.perf_counter()
                with open_client(n_workers=w) as client:
                    client.wait_for_workers(w)
                    client.run(importlib.import_module, "motionpatterns.batch")
                    client.run(importlib.import_module, "motionpatterns.recognize.classify")
                    up = time.perf_counter() - start
                    start = time.perf_counter()
                    out = classify_many(folder, paths, client=client)
                    wall = time.perf_counter() - start
                failed = sum(not o.ok for o in out)
                print(
                    f"| {n} | {w} | {up:.1f} | {wall:.1f} | {n / wall:.1f} | {_peak_mib():.0f} "
                    f"| {failed} |",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
