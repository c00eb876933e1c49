"""The ``motionpatterns`` command: it parses, calls the API and prints.

Exit codes: 0 ok, 1 unknown / not matched, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from motionpatterns.errors import InputError, MotionPatternsError

EXIT_OK = 0
EXIT_NO_MATCH = 1
EXIT_BAD_INPUT = 2

DEFAULT_DATA = Path("data") / "embedded"


def _print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=2, default=_json_default))


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


# -- commands -----------------------------------------------------------------


def cmd_simulate(args: argparse.Namespace) -> int:
    from motionpatterns.io.simulated import write_simulated

    written = write_simulated(
        args.out,
        tasks=args.tasks,
        subjects=args.subjects,
        trials=args.trials,
        seed=args.seed,
        fmt=args.format,
        rate_hz=args.rate,
        progress=not args.quiet,
    )
    if args.json:
        _print_json({"out": str(args.out), "written": [str(p) for p in written]})
    elif not args.quiet:
        print(f"wrote {len(written)} trials to {args.out}")
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    from motionpatterns.io.load import load_any
    from motionpatterns.summary import summarize

    trials = load_any(args.path)
    info = summarize(trials)
    if args.json:
        _print_json(info)
    else:
        from motionpatterns.summary import format_summary

        print(format_summary(info))
    return EXIT_OK


def _one_trial(path: Path):
    from motionpatterns.io.load import load_any

    trials = load_any(path)
    if len(trials) != 1:
        raise InputError(f"expected one trial, found {len(trials)}", path=path)
    return trials[0]


def _phase_list(seg) -> list[dict[str, Any]]:
    from motionpatterns import dims

    return [
        {"name": str(n), "start": float(s), "end": float(e)}
        for n, s, e in zip(
            seg[dims.PHASE].values,
            seg["phase_start"].values,
            seg["phase_end"].values,
            strict=True,
        )
    ]


def cmd_segment(args: argparse.Namespace) -> int:
    from motionpatterns.phases import segment

    ds = _one_trial(args.trial)
    seg = segment(ds, grammar=_grammar_arg(args.grammar), n_phases=args.phases)
    phases = _phase_list(seg)
    if args.json:
        _print_json(phases)
    else:
        method = seg.attrs.get("segmentation", "")
        print(f"{ds.attrs.get('trial_id', args.trial)} ({method})")
        for p in phases:
            print(f"  {p['name']:<10} {p['start']:7.3f} s  to {p['end']:7.3f} s")
    return EXIT_OK


def _grammar_arg(value: str | None):
    """A grammar name, or a JSON file with a grammar dictionary."""
    if value is None or not value.endswith(".json"):
        return value
    path = Path(value)
    try:
        return json.loads(path.read_text())
    except OSError as e:
        raise InputError("cannot read grammar file", path=path) from e
    except json.JSONDecodeError as e:
        raise InputError(f"not valid JSON ({e.msg})", path=path, line=e.lineno) from e


def cmd_features(args: argparse.Namespace) -> int:
    from motionpatterns.features import phase_counts, trial_features
    from motionpatterns.phases import segment

    ds = _one_trial(args.trial)
    seg = segment(ds, grammar=_grammar_arg(args.grammar), n_phases=args.phases)
    feats = trial_features(ds, system=args.system, phase_labels=seg["phase_code"])
    kinds = ["direction"] + (["orientation"] if "orientation" in feats.data_vars else [])
    out: dict[str, Any] = {"trial_id": str(ds.attrs.get("trial_id", "")), "phases": {}}
    for kind in kinds:
        counts = phase_counts(feats, kind=kind)
        for phase in counts["phase"].values:
            row = counts.sel(phase=phase)
            nz = {str(k): int(v) for k, v in zip(row[kind].values, row.values, strict=True) if v}
            out["phases"].setdefault(str(phase), {})[kind] = nz
    if args.json:
        _print_json(out)
    else:
        print(out["trial_id"])
        for phase, kinds_ in out["phases"].items():
            print(f"  {phase}")
            for kind, nz in kinds_.items():
                items = ", ".join(f"{k} {v}" for k, v in sorted(nz.items(), key=lambda x: -x[1]))
                print(f"    {kind:<12} {items}")
    return EXIT_OK


def cmd_demo(args: argparse.Namespace) -> int:
    from motionpatterns.demo import run_demo

    return run_demo(data=args.data, out=args.out, quiet=args.quiet)


# -- parser -------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``motionpatterns`` command."""
    from motionpatterns import __version__

    p = argparse.ArgumentParser(
        prog="motionpatterns",
        description=(
            "Learn the motion patterns of manipulation tasks from demonstrations and "
            "recognise new demonstrations phase by phase."
        ),
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def add(name: str, func: Callable[[argparse.Namespace], int], help_: str):
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.set_defaults(func=func)
        sp.add_argument("--quiet", "-q", action="store_true", help="print only results")
        return sp

    sp = add(
        "simulate",
        cmd_simulate,
        "Simulate trials of the reference experiment (default: the embedded data set).",
    )
    sp.add_argument("--out", type=Path, required=True, help="output folder")
    sp.add_argument(
        "--tasks",
        nargs="+",
        default=None,
        help="tasks to simulate (default: all: pick_and_place pick_and_lift push_and_slide)",
    )
    sp.add_argument("--subjects", type=int, default=3, help="number of subjects (default 3)")
    sp.add_argument("--trials", type=int, default=7, help="trials per subject and task (7)")
    sp.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sp.add_argument(
        "--format",
        choices=("netcdf", "csv"),
        default="netcdf",
        help="one NetCDF file per trial, or one session folder of per-sensor CSVs per trial",
    )
    sp.add_argument(
        "--rate", type=float, default=100.0, help="common timeline rate in Hz (netcdf, 100)"
    )
    sp.add_argument("--json", action="store_true", help="print the written files as JSON")

    sp = add("info", cmd_info, "Summarise trials: tasks, subjects, sensors, rates, durations.")
    sp.add_argument(
        "path",
        type=Path,
        help="a NetCDF trial or trial set, a session folder, a position CSV, or a folder of them",
    )
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    for name, func, help_ in (
        ("segment", cmd_segment, "Cut one trial into action phases; print {name, start, end}."),
        ("features", cmd_features, "Per-phase counts of the direction and orientation features."),
    ):
        sp = add(name, func, help_)
        sp.add_argument(
            "trial", type=Path, help="a NetCDF trial, a session folder or a position CSV"
        )
        sp.add_argument(
            "--grammar",
            default=None,
            help="phase grammar: a built-in name (pick_and_place, pick_and_lift, "
            "push_and_slide, default) or a JSON file; default: from the trial's task",
        )
        sp.add_argument(
            "--phases",
            type=int,
            default=None,
            help="number of phases for position-only trials (kinematic segmentation)",
        )
        if name == "features":
            sp.add_argument(
                "--system",
                choices=("cylindrical", "spherical"),
                default="cylindrical",
                help="coordinates of the direction classes (default cylindrical)",
            )
        sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add("demo", cmd_demo, "Run the main job on the embedded data and write a report.")
    sp.add_argument(
        "--data", type=Path, default=DEFAULT_DATA, help=f"trials to use (default {DEFAULT_DATA})"
    )
    sp.add_argument("--out", type=Path, default=Path("report"), help="report folder (report)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except InputError as e:
        print(f"motionpatterns {args.command}: error: {e.one_line()}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MotionPatternsError as e:
        print(f"motionpatterns {args.command}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # output piped into a pager or `head` that closed early
        sys.stderr.close()
        return EXIT_OK
    except FileNotFoundError as e:
        print(f"motionpatterns {args.command}: error: {e.filename}: no such file", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
