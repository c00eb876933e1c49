"""Fit time of one task with NUTS: PyMC's sampler against nutpie, and end to end.

**Sampler comparison.** One task from 7 trials: direction counts over 5 phases x
27 directions and a 3-D trajectory of about 1000 samples per trial, simulated
from the model (:func:`motionpatterns.model.synthetic.simulate_tasks`). Each
sampler runs in its own process, so that peak memory (maximum resident set
size) and compilation are its own; each fits the task twice, the second time
with the compiled model of the first (nutpie: its kernel, compiled once per
machine; PyMC: PyTensor's compile cache on disk).

**End to end.** 7 simulated multi-sensor trials of ``pick_and_lift`` at 200 Hz
(about 1000 samples each) written as NetCDF, then load, segment, describe
(directions, orientations), DTW-align and fit with the default sampler; then a
second task (another subject's 7 trials) in the same process, whose fit reuses
the compiled kernel. This runs twice, each in a new process: first with empty
PyTensor and Numba cache folders (the first fit on a machine: nutpie's kernel and
tslearn's DTW kernels are compiled), then with the folders the first run filled::

    python benchmarks/bench_model.py [--draws 1000] [--tune 500] [--samples 1000]
    python benchmarks/bench_model.py --skip-end-to-end --samplers nutpie

Prints markdown tables.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _env(overrides: dict[str, str] | None = None) -> dict[str, str]:
    env = {**os.environ, **(overrides or {})}
    cache = ROOT / ".cache"
    if "base_compiledir" not in env.get("PYTENSOR_FLAGS", ""):
        flags = env.get("PYTENSOR_FLAGS", "")
        env["PYTENSOR_FLAGS"] = ",".join(
            f for f in (flags, f"base_compiledir={cache / 'pytensor'}") if f
        )
    env.setdefault("TMPDIR", str(cache / "tmp"))
    Path(env["TMPDIR"]).mkdir(parents=True, exist_ok=True)
    return env


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_one(sampler: str, draws: int, tune: int, samples: int) -> dict[str, float | str]:
    """Fit the benchmark task twice with one sampler; return timings and diagnostics."""
    import warnings

    from motionpatterns.model import ConvergenceWarning, TaskModel
    from motionpatterns.model.synthetic import simulate_tasks

    warnings.simplefilter("ignore", ConvergenceWarning)
    data, _ = simulate_tasks(
        seed=0,
        n_tasks=1,
        n_phases=5,
        n_directions=27,
        n_orientations=None,
        n_trials=7,
        n_time=samples,
    )
    ds = next(iter(data.values()))
    model = TaskModel(
        sampler_config={"sampler": sampler, "draws": draws, "tune": tune, "chains": 2},
        name="bench",
    )
    out: dict[str, float | str] = {"sampler": sampler}
    t0 = time.perf_counter()
    model.fit(ds, random_seed=1)
    out["first_fit_s"] = time.perf_counter() - t0
    timings = model.last_timings or {}
    out["compile_s"] = timings["compile_s"]
    out["sample_s"] = timings["sample_s"]
    diag = model.last_diagnostics or {}
    out["rhat_max"] = float(diag["rhat_max"])
    out["ess_bulk_min"] = float(diag["ess_bulk_min"])
    out["divergences"] = float(diag["divergences"])
    out["ess_per_s"] = out["ess_bulk_min"] / max(float(out["sample_s"]), 1e-9)
    t0 = time.perf_counter()
    model.fit(ds, random_seed=2)
    out["cached_fit_s"] = time.perf_counter() - t0
    out["cached_compile_s"] = (model.last_timings or {})["compile_s"]
    out["peak_rss_mib"] = _peak_mib()
    return out


def run_end_to_end(sampler: str, draws: int, tune: int) -> dict[str, float | str]:
    """Simulate, write, then load, describe, align and fit two tasks of 7 trials."""
    import warnings

    from motionpatterns.io import load_any
    from motionpatterns.io.netcdf import save_trial
    from motionpatterns.model import ConvergenceWarning, TaskModel
    from motionpatterns.pipeline import prepare_task
    from motionpatterns.simulate import simulate_trial

    warnings.simplefilter("ignore", ConvergenceWarning)
    out: dict[str, float | str] = {"sampler": sampler}
    with tempfile.TemporaryDirectory() as tmp:
        folders = {}
        for subject in (1, 2):
            folder = Path(tmp) / f"s{subject}"
            folder.mkdir()
            for trial in range(1, 8):
                ds = simulate_trial("pick_and_lift", subject, trial, seed=3, rate_hz=200.0)
                save_trial(ds, folder / f"t{trial}.nc")
            folders[subject] = folder
        for run, subject in (("first", 1), ("cached", 2)):
            t0 = time.perf_counter()
            trials = load_any(folders[subject])
            t1 = time.perf_counter()
            model_input = prepare_task(trials, task=f"pick_and_lift_s{subject}")
            t2 = time.perf_counter()
            model = TaskModel(
                sampler_config={"sampler": sampler, "draws": draws, "tune": tune, "chains": 2},
                name="e2e",
            )
            model.fit(model_input, random_seed=subject)
            t3 = time.perf_counter()
            timings = model.last_timings or {}
            diag = model.last_diagnostics or {}
            out[f"{run}_samples_per_trial"] = float(
                sum(t.sizes["time"] for t in trials) / len(trials)
            )
            out[f"{run}_load_s"] = t1 - t0
            out[f"{run}_describe_align_s"] = t2 - t1
            out[f"{run}_compile_s"] = float(timings["compile_s"])
            out[f"{run}_sample_s"] = float(timings["sample_s"])
            out[f"{run}_fit_s"] = t3 - t2
            out[f"{run}_total_s"] = t3 - t0
            out[f"{run}_rhat_max"] = float(diag["rhat_max"])
            out[f"{run}_ess_bulk_min"] = float(diag["ess_bulk_min"])
            out[f"{run}_divergences"] = float(diag["divergences"])
    out["peak_rss_mib"] = _peak_mib()
    return out


def _subprocess(args: list[str], timeout: float, env: dict[str, str] | None = None) -> dict | None:
    cmd = [sys.executable, __file__, *args]
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, env=_env(env), check=False, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        print(f"{args}: no result within {timeout} s", file=sys.stderr)
        return None
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
        return None
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    print(json.dumps(row), file=sys.stderr, flush=True)
    return row


def _table(rows: list[dict], cols: list[tuple[str, str, str]]) -> None:
    print("| " + " | ".join(head for _, head, _ in cols) + " |")
    print("|" + "|".join("---" if k == "sampler" else "---:" for k, _, _ in cols) + "|")
    for r in rows:
        cells = [r[k] if isinstance(r[k], str) else format(r[k], fmt) for k, _, fmt in cols]
        print("| " + " | ".join(cells) + " |")


def main(argv: list[str] | None = None) -> int:
    """Run the samplers and the end-to-end fit in subprocesses and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--draws", type=int, default=None, help="default: the package's")
    parser.add_argument("--tune", type=int, default=None, help="default: the package's")
    parser.add_argument("--samples", type=int, default=1000, help="samples per trial")
    parser.add_argument("--samplers", nargs="+", default=["nutpie", "pymc"])
    parser.add_argument("--e2e-sampler", default=None, help="default: the package default")
    parser.add_argument("--skip-end-to-end", action="store_true")
    parser.add_argument("--timeout", type=float, default=1200.0, help="seconds per process")
    parser.add_argument("--one", choices=("pymc", "nutpie"), help=argparse.SUPPRESS)
    parser.add_argument("--e2e", choices=("pymc", "nutpie"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    from motionpatterns.model import DEFAULT_SAMPLER_CONFIG

    args.draws = args.draws or int(DEFAULT_SAMPLER_CONFIG["draws"])
    args.tune = args.tune or int(DEFAULT_SAMPLER_CONFIG["tune"])
    common = ["--draws", str(args.draws), "--tune", str(args.tune)]
    if args.one:
        print(json.dumps(run_one(args.one, args.draws, args.tune, args.samples)))
        return 0
    if args.e2e:
        print(json.dumps(run_end_to_end(args.e2e, args.draws, args.tune)))
        return 0
    rows = []
    for sampler in args.samplers:
        row = _subprocess(["--one", sampler, *common, "--samples", str(args.samples)], args.timeout)
        if row is not None:
            rows.append(row)
    print(
        f"Sampler comparison: one task, 7 trials, 5 phases x 27 directions, 3-D trajectory of "
        f"{args.samples} samples/trial, 2 chains x {args.draws} draws ({args.tune} tune)\n"
    )
    _table(
        rows,
        [
            ("sampler", "sampler", ""),
            ("compile_s", "compile (s)", ".1f"),
            ("sample_s", "sample (s)", ".1f"),
            ("first_fit_s", "first fit (s)", ".1f"),
            ("cached_fit_s", "cached fit (s)", ".1f"),
            ("peak_rss_mib", "peak memory (MiB)", ".0f"),
            ("rhat_max", "max r-hat", ".3f"),
            ("ess_bulk_min", "min bulk ESS", ".0f"),
            ("divergences", "divergences", ".0f"),
            ("ess_per_s", "min ESS / s", ".1f"),
        ],
    )
    if args.skip_end_to_end:
        return 0
    if args.e2e_sampler is None:
        args.e2e_sampler = DEFAULT_SAMPLER_CONFIG["sampler"]
    # a new process with empty compile caches, then a new process that finds them filled
    with tempfile.TemporaryDirectory() as compiledir:
        flags = os.environ.get("PYTENSOR_FLAGS", "")
        caches = {
            "PYTENSOR_FLAGS": ",".join(
                f for f in (flags, f"base_compiledir={compiledir}/pytensor") if f
            ),
            "NUMBA_CACHE_DIR": f"{compiledir}/numba",
        }
        e2e = ["--e2e", args.e2e_sampler, *common]
        row = _subprocess(e2e, args.timeout, caches)
        warm = _subprocess(e2e, args.timeout, caches)
    if row is None or warm is None:
        return 1
    print(
        f"\nEnd to end: 7 trials of pick_and_lift at 200 Hz "
        f"({row['first_samples_per_trial']:.0f} samples/trial), {args.e2e_sampler}, "
        f"2 chains x {args.draws} draws ({args.tune} tune); peak memory "
        f"{row['peak_rss_mib']:.0f} MiB\n"
    )
    labels = {
        "first": "new process, empty compile cache",
        "warm": "new process, compile cache on disk",
        "cached": "same process, another subject",
    }
    lines = [
        {
            "sampler": labels[run],
            **{k[len(key) + 1 :]: v for k, v in src.items() if k.startswith(key)},
        }
        for run, key, src in (
            ("first", "first", row),
            ("warm", "first", warm),
            ("cached", "cached", row),
        )
    ]
    _table(
        lines,
        [
            ("sampler", "fit", ""),
            ("load_s", "load (s)", ".1f"),
            ("describe_align_s", "segment + features + align (s)", ".1f"),
            ("compile_s", "compile (s)", ".1f"),
            ("sample_s", "sample (s)", ".1f"),
            ("total_s", "total (s)", ".1f"),
            ("rhat_max", "max r-hat", ".3f"),
            ("ess_bulk_min", "min bulk ESS", ".0f"),
            ("divergences", "divergences", ".0f"),
        ],
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
