"""Fit time of one task: compilation, sampling and peak memory, PyMC against nutpie.

One task from 7 trials: direction counts over 5 phases x 27 directions and a 3-D
trajectory of about 1000 samples per trial. Each sampler runs in its own
process so that peak memory (maximum resident set size) is its own::

    python benchmarks/bench_model.py [--draws 1000] [--tune 1000] [--samples 1000]

Prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    cache = ROOT / ".cache"
    if "base_compiledir" not in env.get("PYTENSOR_FLAGS", ""):
        flags = env.get("PYTENSOR_FLAGS", "")
        env["PYTENSOR_FLAGS"] = ",".join(
            f for f in (flags, f"base_compiledir={cache / 'pytensor'}") if f
        )
    env.setdefault("TMPDIR", str(cache / "tmp"))
    Path(env["TMPDIR"]).mkdir(parents=True, exist_ok=True)
    return env


def run_one(sampler: str, draws: int, tune: int, samples: int) -> dict[str, float | str]:
    """Fit the benchmark task twice with one sampler; return timings and peak RSS."""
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
    if sampler == "pymc":
        t0 = time.perf_counter()
        m = model.build_model(ds)
        m.compile_logp()
        m.compile_dlogp()
        out["compile_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    model.fit(ds, random_seed=1)
    out["first_fit_s"] = time.perf_counter() - t0
    timings = model.last_timings or {}
    if sampler == "nutpie":
        out["compile_s"] = timings["compile_s"]
    out["sample_s"] = timings["sample_s"]
    t0 = time.perf_counter()
    model.fit(ds, random_seed=2)
    out["cached_fit_s"] = time.perf_counter() - t0
    diag = model.last_diagnostics or {}
    out["rhat_max"] = float(diag.get("rhat_max", float("nan")))
    out["ess_bulk_min"] = float(diag.get("ess_bulk_min", float("nan")))
    out["divergences"] = float(diag.get("divergences", float("nan")))
    out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def main(argv: list[str] | None = None) -> int:
    """Run both samplers in subprocesses and print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--draws", type=int, default=1000)
    parser.add_argument("--tune", type=int, default=1000)
    parser.add_argument("--samples", type=int, default=1000, help="samples per trial")
    parser.add_argument("--samplers", nargs="+", default=["nutpie", "pymc"])
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per sampler")
    parser.add_argument("--one", choices=("pymc", "nutpie"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        print(json.dumps(run_one(args.one, args.draws, args.tune, args.samples)))
        return 0
    rows = []
    for sampler in args.samplers:
        cmd = [sys.executable, __file__, "--one", sampler, "--draws", str(args.draws)]
        cmd += ["--tune", str(args.tune), "--samples", str(args.samples)]
        try:
            proc = subprocess.run(
                cmd, capture_output=True, text=True, env=_env(), check=False, timeout=args.timeout
            )
        except subprocess.TimeoutExpired:
            print(f"{sampler}: no result within {args.timeout} s", file=sys.stderr)
            continue
        if proc.returncode != 0:
            print(proc.stderr[-3000:], file=sys.stderr)
            return proc.returncode
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    cols = [
        "sampler",
        "compile_s",
        "sample_s",
        "first_fit_s",
        "cached_fit_s",
        "peak_rss_mib",
        "rhat_max",
        "ess_bulk_min",
        "divergences",
    ]
    print(
        f"one task, 7 trials, 5 phases x 27 directions, 3-D trajectory of {args.samples} "
        f"samples/trial, 2 chains x {args.draws} draws ({args.tune} tune)\n"
    )
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        cells = [r[c] if isinstance(r[c], str) else f"{r[c]:.2f}" for c in cols]
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
