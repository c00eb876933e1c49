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

from motionpatterns.errors import InputError, ModelFileError, MotionPatternsError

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


def _load_trials(paths: Sequence[Path]):
    from motionpatterns.io.load import load_any

    trials = []
    for path in paths:
        trials += load_any(path)
    if not trials:
        raise InputError("no trials found", path=paths[0] if paths else None)
    return trials


def _load_library(path: Path):
    from motionpatterns.recognize import MotionLibrary

    return MotionLibrary.load(path)


def cmd_learn(args: argparse.Namespace) -> int:
    from motionpatterns.recognize import MotionLibrary

    trials = _load_trials(args.trials)
    if args.out.exists():
        lib = _load_library(args.out)
        lib.add_task(args.task, trials, random_seed=args.seed)
        action = "added to"
    else:
        lib = MotionLibrary(method=args.method, trajectory=not args.no_trajectory)
        lib.fit({args.task: trials}, random_seed=args.seed)
        action = "learned into"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    path = lib.save(args.out)
    summary = {
        "task": args.task,
        "trials": len(trials),
        "model": str(path),
        "tasks": lib.tasks,
        "phases": lib.task_phases_[args.task],
        "method": lib.method,
    }
    if args.json:
        _print_json(summary)
    elif not args.quiet:
        print(f"{args.task}: {len(trials)} trials {action} {path} (tasks: {', '.join(lib.tasks)})")
    return EXIT_OK


def cmd_relevance(args: argparse.Namespace) -> int:
    lib = _load_library(args.model)
    table = lib.relevance(threshold=args.threshold, credibility=args.credibility)
    if args.json:
        _print_json(table.to_dict(orient="records"))
        return EXIT_OK
    rel = table[table["relevant"]]
    for (task, phase, kind), g in rel.groupby(["task", "phase", "kind"], sort=False):
        items = ", ".join(
            f"{f} ({p:.2f})" for f, p in zip(g["feature"], g["prob_relevant"], strict=True)
        )
        print(f"{task:<16} {phase:<10} {kind:<4} {items}")
    return EXIT_OK


def cmd_classify(args: argparse.Namespace) -> int:
    from motionpatterns.recognize import classify

    lib = _load_library(args.model)
    trial = _one_trial(args.trial)
    result = classify(lib, trial, credible_mass=args.credible_mass, random_seed=args.seed)
    if args.json:
        _print_json({"trial_id": str(trial.attrs.get("trial_id", "")), **result.to_dict()})
    else:
        print(f"{trial.attrs.get('trial_id', args.trial)}: beliefs (%) after each phase")
        print(result.table().to_string())
        print(f"predicted: {result.predicted}")
    return EXIT_OK


def cmd_match(args: argparse.Namespace) -> int:
    from motionpatterns.recognize import match, prototype_from_trials

    proto = prototype_from_trials(_load_trials(args.prototype), task=args.task)
    result = match(proto, _one_trial(args.trial))
    if args.json:
        _print_json(result.to_dict())
    else:
        verdict = "matched" if result.matched else "not matched"
        print(f"{verdict}: probability {result.probability:.3f} ({len(result.pairs)} active pairs)")
    return EXIT_OK if result.matched else EXIT_NO_MATCH


def cmd_generalize(args: argparse.Namespace) -> int:
    from motionpatterns.io.format import position_trial
    from motionpatterns.io.positions import write_position_csv

    lib = _load_library(args.model)
    g = lib.generalized(args.task, n_points=args.points, credible_mass=args.credible_mass)
    if args.out is not None:
        if args.out.suffix == ".csv":
            trial = position_trial(
                g["ntime"].values, g["mean"].values, task=args.task, trial_id="generalized"
            )
            write_position_csv(trial, args.out)
        elif args.out.suffix == ".nc":
            from motionpatterns.io._atomic import atomic_file

            with atomic_file(args.out) as tmp:
                g.to_netcdf(tmp, engine="netcdf4")
        else:
            raise InputError("output must end in .csv or .nc", path=args.out)
    if args.json:
        _print_json(
            {
                "task": args.task,
                "credible_mass": args.credible_mass,
                "ntime": g["ntime"].values,
                "axis": g["axis"].values,
                "mean": g["mean"].values,
                "low": g["low"].values,
                "high": g["high"].values,
            }
        )
    elif not args.quiet:
        width = float((g["high"] - g["low"]).mean())
        where = f" written to {args.out}" if args.out else ""
        print(f"{args.task}: generalized trajectory, mean band width {width:.3f}{where}")
    return EXIT_OK


def cmd_report(args: argparse.Namespace) -> int:
    from motionpatterns.report import write_model_report

    files = sorted(args.models.glob("*.nc")) if args.models.is_dir() else [args.models]
    if not files:
        raise InputError("no model files (*.nc) found", path=args.models)
    path = write_model_report(files, args.out)
    if args.json:
        _print_json({"report": str(path), "models": [str(f) for f in files]})
    elif not args.quiet:
        print(f"report written to {path}")
    return EXIT_OK


def cmd_lasa(args: argparse.Namespace) -> int:
    from motionpatterns.io.lasa import export_lasa

    written = export_lasa(args.out, shapes=args.shapes, subset=args.subset)
    if args.json:
        per_shape: dict[str, list[str]] = {}
        for path in written:
            per_shape.setdefault(path.parent.name, []).append(str(path))
        _print_json({"out": str(args.out), "subset": args.subset, "written": per_shape})
    elif not args.quiet:
        n_shapes = len({p.parent for p in written})
        print(f"wrote {len(written)} LASA demonstrations ({n_shapes} shapes) to {args.out}")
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

    sp = add("learn", cmd_learn, "Learn a task from trials into a model file (or add it).")
    sp.add_argument(
        "trials",
        nargs="+",
        type=Path,
        help="NetCDF trials, session folders or position-only CSV files, or folders of them",
    )
    sp.add_argument("--task", required=True, help="name of the task")
    sp.add_argument("--out", type=Path, required=True, help="model file, e.g. models/NAME.nc")
    sp.add_argument(
        "--method",
        choices=("fast", "nuts"),
        default="fast",
        help="closed-form posterior (fast, default) or NUTS sampling of the full model",
    )
    sp.add_argument("--no-trajectory", action="store_true", help="features only")
    sp.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add("relevance", cmd_relevance, "The credible feature relevance table of a model.")
    sp.add_argument("--model", type=Path, required=True, help="model file")
    sp.add_argument("--threshold", type=float, default=0.7, help="fraction of trials (0.7)")
    sp.add_argument("--credibility", type=float, default=0.9, help="credibility level (0.9)")
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add("classify", cmd_classify, "Beliefs over the learned tasks, phase by phase.")
    sp.add_argument("trial", type=Path, help="a NetCDF trial, a session folder or a CSV")
    sp.add_argument("--model", type=Path, required=True, help="model file")
    sp.add_argument("--credible-mass", type=float, default=0.94, help="of the intervals (0.94)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the draw subsample")
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add("match", cmd_match, "Match one trial 1:1 against a prototype learned from trials.")
    sp.add_argument("trial", type=Path, help="the trial to match")
    sp.add_argument(
        "--prototype", nargs="+", type=Path, required=True, help="the task's training trials"
    )
    sp.add_argument("--task", default=None, help="name of the prototype's task")
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add("generalize", cmd_generalize, "The generalized trajectory of a learned task.")
    sp.add_argument("--model", type=Path, required=True, help="model file")
    sp.add_argument("--task", required=True, help="a learned task")
    sp.add_argument("--out", type=Path, default=None, help="write to .csv (time,x,y[,z]) or .nc")
    sp.add_argument("--points", type=int, default=101, help="points in normalised time (101)")
    sp.add_argument("--credible-mass", type=float, default=0.94, help="of the band (0.94)")
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add("report", cmd_report, "Write a report (Markdown + PNG figures) of model files.")
    sp.add_argument("--models", type=Path, required=True, help="a model file or a folder of them")
    sp.add_argument("--out", type=Path, required=True, help="report folder")
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add(
        "lasa",
        cmd_lasa,
        "Export the LASA handwriting data set as position CSVs (time,x,y in s, mm), "
        'one folder per shape (needs pip install "motionpatterns[lasa]").',
    )
    sp.add_argument("--out", type=Path, required=True, help="output folder")
    sp.add_argument(
        "--shapes", nargs="+", default=None, metavar="NAME", help="shapes (default: the subset)"
    )
    sp.add_argument(
        "--subset",
        choices=("30", "26"),
        default="30",
        help="all 30 shapes, or the 26 without the Multi_Models (default 30)",
    )
    sp.add_argument("--json", action="store_true", help="print the written files per shape")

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
    except ModelFileError as e:
        print(f"motionpatterns {args.command}: error: {e}", file=sys.stderr)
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
