"""Batch classification on a Dask cluster: wall time, trials per second, client memory.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_batch.py [--trials 100 1000 10000]
        [--workers 1 2] [--data data/embedded] [--files]

Protocol: the three embedded tasks are learned once (fast posterior, subjects 1-2)
into a library folder. The held-out subject 3's 21 simulated trials are repeated
(each copy with its own trial id) until there are N, and streamed into one corpus
store (``motionpatterns.io.store``; its writing time and size are reported);
``motionpatterns.batch.classify_many`` classifies the store's trials on a new
local cluster of 1 and of 2 single-threaded worker processes (the cluster's start,
with the workers importing the package, is timed apart). With ``--files`` the
trials are the 21 files repeated to N paths instead. Reported per row: wall time
of the batch, trials per second, and the client process's peak resident memory
so far (its own, not the workers'; printed once before the batches too, after
learning the library and the loop below, so that what a batch adds shows: the
JSON result per trial). Beside it, the same trials read from the store and
classified in this process one after the other (at most 200 of them, timed per
trial).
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
from motionpatterns.io.store import TrialStore, write_store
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
    ap.add_argument("--files", action="store_true", help="trial files, not a store")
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
        trials = [load_any(f)[0] for f in held_out]
        store = Path(tmp) / "corpus.nc"

        def copies():
            for k in range(max(args.trials)):
                ds = trials[k % len(trials)]
                yield ds.assign_attrs(trial_id=f"{ds.attrs['trial_id']}-copy{k // len(trials)}")

        start = time.perf_counter()
        write_store(copies(), store)
        took = time.perf_counter() - start
        print(
            f"store of {max(args.trials)} trials written in {took:.1f} s "
            f"({1e3 * took / max(args.trials):.1f} ms per trial), "
            f"{store.stat().st_size / 2**20:.0f} MiB"
        )
        lib = load_libraries(folder)
        classify(lib, trials[0])
        n_seq = min(200, max(args.trials))
        with TrialStore(store) as opened:
            start = time.perf_counter()
            for k in range(n_seq):  # the work of a worker's task: read the trial, classify
                if args.files:
                    classify(lib, load_any(held_out[k % len(held_out)])[0])
                else:
                    classify(lib, opened.read(k))
            seq_ms = 1e3 * (time.perf_counter() - start) / n_seq
            ids = opened.trial_ids
        print(f"one process, one trial after another (read and classified): {seq_ms:.1f} ms")
        print(f"client peak memory after learning and that loop: {_peak_mib():.0f} MiB\n")
        print(
            "| trials | workers | cluster start and imports (s) | batch wall (s) "
            "| trials per second | client peak memory (MiB) | failed |"
        )
        print("|---:|---:|---:|---:|---:|---:|---:|")
        for n in args.trials:
            paths = [held_out[k % len(held_out)] for k in range(n)]
            if not args.files:  # the first n trials of the store
                part = Path(tmp) / f"corpus-{n}.nc"
                if n == max(args.trials):
                    part = store
                else:
                    with TrialStore(store) as opened:
                        write_store((opened.read(t) for t in ids[:n]), part)
                paths = [part]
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
