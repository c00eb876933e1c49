"""The ``motionpatterns`` command: it parses, calls the API and prints.

Exit codes: 0 ok, 1 unknown / not matched, 2 bad input, 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from motionpatterns import dims
from motionpatterns.demo import DEFAULT_DATA
from motionpatterns.errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NO_MATCH,
    EXIT_OK,
    InputError,
    ModelFileError,
    MotionPatternsError,
)
from motionpatterns.jsontypes import json_default


def _print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=2, default=json_default))


# -- commands -----------------------------------------------------------------


def cmd_simulate(args: argparse.Namespace) -> int:
    from motionpatterns.simulate.write import write_simulated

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


def _phase_list(seg) -> list[dict[str, Any]]:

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
    from motionpatterns.io.load import load_one
    from motionpatterns.phases import segment

    ds = load_one(args.trial)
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
    from motionpatterns.io.text import read_text

    path = Path(value)
    try:
        return json.loads(read_text(path))
    except OSError as e:
        raise InputError("cannot read grammar file", path=path) from e
    except json.JSONDecodeError as e:
        raise InputError(f"not valid JSON ({e.msg})", path=path, line=e.lineno) from e


def cmd_features(args: argparse.Namespace) -> int:
    from motionpatterns.features import phase_counts, trial_features
    from motionpatterns.features.dataset import as_kind
    from motionpatterns.io.load import load_one
    from motionpatterns.phases import segment

    ds = load_one(args.trial)
    seg = segment(ds, grammar=_grammar_arg(args.grammar), n_phases=args.phases)
    feats = trial_features(ds, system=args.system, phase_labels=seg["phase_code"])
    kinds = ["direction"] + (["orientation"] if "orientation" in feats.data_vars else [])
    out: dict[str, Any] = {"trial_id": str(ds.attrs.get("trial_id", "")), "phases": {}}
    for kind in kinds:
        counts = phase_counts(feats, kind=as_kind(kind))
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


def _load_trials(paths: Sequence[Path], max_gap_s: float | None = None):
    from motionpatterns.io.load import load_any

    opts: dict[str, Any] = {} if max_gap_s is None else {"max_gap_s": max_gap_s}
    trials = []
    for path in paths:
        trials += load_any(path, **opts)
    if not trials:
        raise InputError("no trials found", path=paths[0] if paths else None)
    return trials


def _load_library(path: Path):
    """One library file, or every library of a folder merged into one."""
    from motionpatterns.recognize.library import load_libraries

    return load_libraries(path)


@contextlib.contextmanager
def _one_line_warnings(command: str):
    """Model warnings (convergence) as one line each on stderr, without a source line."""
    from motionpatterns.model.diagnostics import ConvergenceWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        yield
    for w in caught:
        if issubclass(w.category, ConvergenceWarning):
            print(f"motionpatterns {command}: warning: {w.message}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)


def cmd_learn(args: argparse.Namespace) -> int:
    from motionpatterns.recognize.store import learn_target, learn_task
    from motionpatterns.settings import read_settings

    if args.task is None:
        return _learn_corpus(args)
    learn_target(args.out, args.task)  # a bad task name or target before reading any trial
    config, model_config = read_settings(args.config, args.preset)
    trials = _load_trials(args.trials, max_gap_s=args.max_gap)
    with _one_line_warnings("learn"):
        summary = learn_task(
            args.task,
            trials,
            args.out,
            **_fit_options(args, config, model_config),
            config_path=args.config,
        )
    if args.json:
        _print_json(summary)
    elif not args.quiet:
        action = "added to" if summary["added"] else "learned into"
        print(
            f"{args.task}: {len(trials)} trials {action} {summary['model']} "
            f"(tasks: {', '.join(summary['tasks'])})"
        )
        if summary["added"] or summary.get("library_tasks", [args.task]) != [args.task]:
            print(
                "note: a task learned on its own joins the library at the weights of the "
                "evidence already there (see relevance); learn the tasks together (learn "
                "CORPUS/ --out FILE.nc, one folder of trials per task) to have them chosen on "
                "every task's held-out trials",
                file=sys.stderr,
            )
    return EXIT_OK


def _fit_options(args: argparse.Namespace, config: Any, model_config: Any) -> dict[str, Any]:
    """The keywords of ``store.learn_task`` / ``learn_tasks`` that ``learn``'s options set."""
    return {
        "config": config,
        "model_config": model_config,
        "method": args.method,
        "trajectory": not args.no_trajectory,
        "random_seed": args.seed,
        # NUTS shows its progress on a terminal, never into --json output
        "progress": args.method == "nuts" and not (args.json or args.quiet) and sys.stderr.isatty(),
        "quiet": args.json or args.quiet,
    }


def _load_corpus(paths: Sequence[Path], max_gap_s: float | None) -> dict[str, list[Any]]:
    """The trials at ``paths`` by task: each trial's own ``task`` (a position CSV's is its
    folder's name, so a corpus of one folder per task reads as its folders), or a corpus
    store's tasks."""
    from motionpatterns.batch import corpus_tasks, read_ref
    from motionpatterns.io.load import load_any
    from motionpatterns.io.store import is_store

    opts: dict[str, Any] = {} if max_gap_s is None else {"max_gap_s": max_gap_s}
    out: dict[str, list[Any]] = {}
    for path in paths:
        if path.is_file() and is_store(path):
            for task, refs in corpus_tasks(path).items():
                out.setdefault(task, []).extend(read_ref(ref) for ref in refs)
            continue
        for trial in load_any(path, **opts):
            task = str(trial.attrs.get("task") or "")
            if not task:
                raise InputError(
                    "a trial without a task: name it with --task, or put the trials in one "
                    "folder per task",
                    path=trial.attrs.get("source") or path,
                    field="task",
                )
            out.setdefault(task, []).append(trial)
    return out


def _learn_corpus(args: argparse.Namespace) -> int:
    """``learn CORPUS...`` without ``--task``: every task of the corpora, learned together."""
    from motionpatterns.recognize.store import learn_tasks
    from motionpatterns.settings import read_settings

    config, model_config = read_settings(args.config, args.preset)
    trials = _load_corpus(args.trials, max_gap_s=args.max_gap)
    name = args.trials[0].absolute().name if len(args.trials) == 1 else "library"
    options = _fit_options(args, config, model_config)
    with _one_line_warnings("learn"):
        summary = learn_tasks(trials, args.out, name=Path(name).stem or "library", **options)
    if args.json:
        _print_json(summary)
    elif not args.quiet:
        n = summary["trials"]
        w = summary["weights"]
        how = "chosen on held-out trials" if w["chosen"] else "not chosen (too few trials)"
        print(
            f"{len(n)} tasks ({', '.join(f'{t}: {k}' for t, k in n.items())} trials) learned "
            f"together into {summary['model']}; weights of the evidence {how} (see relevance)"
        )
    return EXIT_OK


def cmd_relevance(args: argparse.Namespace) -> int:
    lib = _load_library(args.model)
    table = lib.relevance(threshold=args.threshold, credibility=args.credibility)
    from motionpatterns.recognize.classify import feature_weight
    from motionpatterns.recognize.weights import describe_feature_weight

    if args.json:
        w = feature_weight(lib)
        rows = table.to_dict(orient="records")
        _print_json([{**row, "method": lib.method, "feature_weight": w} for row in rows])
        return EXIT_OK
    _print_approximate(lib)
    print(describe_feature_weight(lib))
    print(lib.describe_frames())
    print(lib.describe_alignment())
    rel = table[table["relevant"]]
    for (task, phase, kind), g in rel.groupby(["task", "phase", "kind"], sort=False):
        items = ", ".join(
            f"{f} ({p:.2f})" for f, p in zip(g["feature"], g["prob_relevant"], strict=True)
        )
        print(f"{task:<16} {phase:<10} {kind:<4} {items}")
    return EXIT_OK


def _print_approximate(lib: Any) -> None:
    """Say so where the results shown come from the fast approximation, not from NUTS."""
    from motionpatterns.model.methods import NUTS, method_label

    if lib.method != NUTS:
        print(f"posterior: {method_label(lib.method)}")


def cmd_classify(args: argparse.Namespace) -> int:
    if args.online and len(args.trial) > 1:
        raise InputError(f"--online follows one trial, got {len(args.trial)}", field="--online")
    lib = _load_library(args.models)  # once, for every trial
    several = len(args.trial) > 1
    failed: list[str] = []
    unknown = False
    for k, path in enumerate(args.trial):
        try:
            decision = _classify_one(lib, path, args, several=several, first=k == 0)
        except (InputError, OSError) as exc:
            if not several:
                raise
            # one bad trial of several: named, and the others still classified
            problem = exc.one_line() if isinstance(exc, InputError) else f"{path}: {exc}"
            print(f"motionpatterns classify: error: {problem}", file=sys.stderr)
            failed.append(str(path))
            continue
        unknown = unknown or decision == "unknown"
    if failed:
        print(
            f"motionpatterns classify: {len(failed)} of {len(args.trial)} trials could not be "
            f"classified: {', '.join(failed)}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    return EXIT_NO_MATCH if unknown else EXIT_OK


def _classify_one(lib: Any, path: Path, args: argparse.Namespace, *, several: bool, first: bool):
    """Classify and print one trial; returns its decision.

    With several trials, ``--json`` prints one JSON document per line (JSON Lines)
    and the tables are separated by a blank line.
    """
    from motionpatterns.io.load import load_one
    from motionpatterns.recognize import classify

    trial = load_one(path)
    trial_id = str(trial.attrs.get("trial_id", "") or path)
    result = classify(
        lib,
        trial,
        likelihood=args.likelihood,
        partial=args.partial,
        credible_mass=args.credible_mass,
        random_seed=args.seed,
    )
    decision = result.decision
    if args.online:
        from motionpatterns.recognize.online import replay

        steps = replay(
            lib, trial, likelihood=args.likelihood, partial=args.partial, random_seed=args.seed
        )
        for k, (name, row) in enumerate(steps):
            if args.json:
                print(json.dumps({"update": k + 1, "name": name, "beliefs": row}), flush=True)
            else:
                items = ", ".join(f"{t} {100 * p:5.1f} %" for t, p in row.items())
                print(f"after {name}: {items}", flush=True)
    if args.json:
        doc = {**result.to_dict(), "trial_id": trial_id, "method": lib.method}
        if args.online or several:  # one JSON document per line
            print(json.dumps(doc, default=json_default), flush=True)
        else:
            _print_json(doc)
    else:
        if first:
            _print_approximate(lib)
        else:
            print()
        mass = f"{100 * result.credible_mass:g}%"
        print(f"{trial_id}: beliefs (%) after each phase [{mass} credible interval]")
        print(result.table(intervals=True).to_string())
        print(f"decision: {decision}", flush=True)
    return decision


def _batch_outcomes(command: str, outcomes: list[Any], args: argparse.Namespace) -> int:
    """Print a batch's results (JSON Lines with --json) and name its failures at the end."""
    failed = [o for o in outcomes if not o.ok]
    for o in outcomes:
        if o.ok and args.json:
            print(json.dumps({"name": o.name, **o.result}, default=json_default), flush=True)
        elif o.ok and not args.quiet:
            print(_batch_line(o))
    for o in failed:
        print(f"motionpatterns batch {command}: error: {o.error}", file=sys.stderr)
    if failed:
        print(
            f"motionpatterns batch {command}: {len(failed)} of {len(outcomes)} failed: "
            f"{', '.join(o.name for o in failed)}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    return EXIT_OK


def _batch_line(o: Any) -> str:
    r = o.result
    if "decision" in r:
        final = r["phases"][-1]["beliefs"] if r.get("phases") else {}
        top = max(final.values()) if final else float("nan")
        return f"{r['trial_id']}: {r['decision']} (belief {100 * top:.1f} %)"
    return f"{r['task']}: {r['trials']} trials learned into {r['file']}"


def cmd_batch_classify(args: argparse.Namespace) -> int:
    from motionpatterns.batch import classify_many

    outcomes = classify_many(
        args.models,
        args.trial,
        scheduler=args.scheduler,
        n_workers=args.workers,
        likelihood=args.likelihood,
        partial=args.partial,
        credible_mass=args.credible_mass,
        random_seed=args.seed,
    )
    code = _batch_outcomes("classify", outcomes, args)
    unknown = any(o.result is not None and o.result["decision"] == "unknown" for o in outcomes)
    return EXIT_NO_MATCH if code == EXIT_OK and unknown else code


def cmd_batch_learn(args: argparse.Namespace) -> int:
    from motionpatterns.batch import corpus_tasks, learn_many
    from motionpatterns.settings import read_settings

    config, model_config = read_settings(args.config, args.preset)
    outcomes = learn_many(
        corpus_tasks(args.corpus),
        args.out,
        scheduler=args.scheduler,
        n_workers=args.workers,
        config=config,
        model_config=model_config,
        method=args.method,
        trajectory=not args.no_trajectory,
        max_gap_s=args.max_gap,
        random_seed=args.seed,
    )
    return _batch_outcomes("learn", outcomes, args)


def cmd_batch_pack(args: argparse.Namespace) -> int:
    from motionpatterns.batch import pack_corpus

    ids = pack_corpus(args.corpus, args.out)
    if args.json:
        print(json.dumps({"store": str(args.out), "trials": len(ids)}))
    elif not args.quiet:
        print(f"{len(ids)} trials packed into {args.out}")
    return EXIT_OK


def cmd_match(args: argparse.Namespace) -> int:
    from motionpatterns.io.load import load_one
    from motionpatterns.recognize import match, prototype_from_trials
    from motionpatterns.recognize.matching import DEFAULT_THRESHOLD

    threshold = DEFAULT_THRESHOLD if args.threshold is None else args.threshold
    if args.prototype:
        proto = prototype_from_trials(_load_trials(args.prototype), task=args.task)
    else:
        proto = _load_library(args.model).prototype(args.task)
    trial = load_one(args.trial)
    result = match(proto, trial, threshold=threshold)
    if args.json:
        _print_json({**result.to_dict(), "trial_id": str(trial.attrs.get("trial_id", ""))})
    else:
        verdict = "matched" if result.matched else "not matched"
        print(
            f"{verdict} with {result.task}: probability {result.probability:.3f} "
            f"(threshold {threshold:g}, {len(result.pairs)} active pairs)"
        )
    return EXIT_OK if result.matched else EXIT_NO_MATCH


def cmd_generalize(args: argparse.Namespace) -> int:
    from motionpatterns.io.format import position_trial
    from motionpatterns.io.positions import write_position_csv

    lib = _load_library(args.model)
    task = lib.resolve_task(args.task)
    g = lib.generalized(
        task, n_points=args.points, credible_mass=args.credible_mass, mode=args.mode
    )
    duration = g.attrs["duration_s"]
    time_s = g["time_s"].values
    if args.out is not None:
        if args.out.suffix == ".csv":
            trial = position_trial(time_s, g["mean"].values, task=task, trial_id="generalized")
            write_position_csv(trial, args.out)
        elif args.out.suffix == ".nc":
            from motionpatterns.io.atomic import atomic_file

            with atomic_file(args.out) as tmp:
                g.to_netcdf(tmp, engine="netcdf4")
        else:
            raise InputError("output must end in .csv or .nc", path=args.out)
    if args.json:
        _print_json(
            {
                "task": task,
                "mode": int(g.attrs["mode"]),
                "n_modes": int(g.attrs["n_modes"]),
                "credible_mass": args.credible_mass,
                "units": lib.units_,
                "duration_s": None if not duration else float(duration),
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
        print(f"{task}: generalized trajectory, mean band width {width:.3f}{where}")
    return EXIT_OK


def cmd_report(args: argparse.Namespace) -> int:
    from motionpatterns.recognize.library import library_files
    from motionpatterns.report import write_model_report

    files = library_files(args.models) if args.models.is_dir() else [args.models]
    if not files:
        raise InputError("no model files (*.nc) found", path=args.models)
    path = write_model_report(files, args.out)
    html = path.with_suffix(".html")
    if args.json:
        _print_json({"report": str(path), "html": str(html), "models": [str(f) for f in files]})
    elif not args.quiet:
        print(f"report written to {path} and {html}")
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

    return run_demo(
        data=args.data,
        out=args.out,
        quiet=args.quiet,
        seed=args.seed,
        simulate_into=args.simulate_into,
        method=args.method,
    )


# -- parser -------------------------------------------------------------------


def _number_in(
    low: float,
    high: float,
    *,
    closed: bool = False,
    integer: bool = False,
    high_closed: bool = False,
):
    """An argparse type: a finite number in ``(low, high)``.

    ``closed``: in ``[low, high]``; ``high_closed``: in ``(low, high]``.
    """

    def parse(text: str) -> float:
        try:
            if "_" in text:  # Python reads "1_000" as 1000; a typo should not pass
                raise ValueError(text)
            value = int(text) if integer else float(text)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(f"not {kind}: {text!r}") from None
        above = low <= value if closed else low < value
        below = value <= high if closed or high_closed else value < high
        if not (math.isfinite(value) and above and below):
            lo = "[" if closed else "("
            hi = "]" if closed or high_closed else ")"
            raise argparse.ArgumentTypeError(f"{text} is not in {lo}{low:g}, {high:g}{hi}")
        return value

    return parse


#: random seeds: numpy's generators take non-negative integers
_SEED = _number_in(0, 2**32 - 1, closed=True, integer=True)
#: counts of subjects or trials to simulate
_COUNT = _number_in(1, 1000, closed=True, integer=True)
#: probabilities strictly between 0 and 1 (credible masses, credibility levels)
_MASS = _number_in(0.0, 1.0)
#: fractions from 0 to 1 (thresholds)
_FRACTION = _number_in(0.0, 1.0, closed=True)


def _rate(text: str) -> float:
    """An argparse type: a sampling rate in Hz, in ``(0, MAX_RATE_HZ]``."""
    from motionpatterns.io.format import MAX_RATE_HZ

    return _number_in(0.0, MAX_RATE_HZ, high_closed=True)(text)


def _add_fit_settings(sp: argparse.ArgumentParser) -> None:
    """The options of how tasks are learned (learn, batch learn)."""
    from motionpatterns.model.methods import DEFAULT_METHOD, FIT_METHODS

    sp.add_argument(
        "--method",
        choices=FIT_METHODS,
        default=DEFAULT_METHOD,
        help="nuts (default): sample the hierarchical model with NUTS (seconds per task); "
        "fast: an empirical-Bayes approximation in about a second, labelled approximate wherever "
        "its results are shown",
    )
    sp.add_argument("--no-trajectory", action="store_true", help="features only")
    from motionpatterns.presets import preset_names

    settings = sp.add_mutually_exclusive_group()
    settings.add_argument(
        "--config",
        type=Path,
        default=None,
        help="JSON file of settings: sections segment, features, frame, align (pipeline) and "
        "model; frame.invariance is absolute, translation, translation+scale (the default "
        "of position-only data) or similarity; frame.turn_sd the prior sd, in degrees, of a "
        "turn that a translation or translation+scale task does not decide",
    )
    settings.add_argument(
        "--preset",
        choices=preset_names(),
        default=None,
        help="named settings shipped with the package (handwriting: the LASA benchmark's)",
    )
    sp.add_argument(
        "--max-gap",
        type=_number_in(0.0, 3600.0, closed=True),
        default=None,
        metavar="S",
        help="longest run of missing samples filled by interpolation, seconds (default 0.1 for "
        "sensor recordings; position CSVs are resampled onto a uniform clock and any pause "
        "is kept)",
    )
    sp.add_argument("--seed", type=_SEED, default=0, help="random seed (default 0)")


def _add_classify_settings(sp: argparse.ArgumentParser) -> None:
    """The options of how trials are classified (classify, batch classify)."""
    sp.add_argument(
        "--likelihood",
        choices=("features", "shape", "both"),
        default=None,
        help="evidence: feature counts, the trajectory shape, or both (default: both when "
        "the library learned trajectories, else features)",
    )
    sp.add_argument(
        "--partial",
        action="store_true",
        help="the trial is still in progress: place its phases by each task's timing",
    )
    sp.add_argument("--credible-mass", type=_MASS, default=0.94, help="of the intervals (0.94)")
    sp.add_argument("--seed", type=_SEED, default=0, help="seed of the draw subsample")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``motionpatterns`` command."""
    from motionpatterns import __version__
    from motionpatterns.model.methods import DEFAULT_METHOD, FIT_METHODS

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
    sp.add_argument("--subjects", type=_COUNT, default=3, help="number of subjects, 1 to 1000 (3)")
    sp.add_argument(
        "--trials", type=_COUNT, default=7, help="trials per subject and task, 1 to 1000 (7)"
    )
    sp.add_argument("--seed", type=_SEED, default=0, help="random seed (default 0)")
    sp.add_argument(
        "--format",
        choices=("netcdf", "csv"),
        default="netcdf",
        help="one NetCDF file per trial, or one session folder of per-sensor CSVs per trial",
    )
    sp.add_argument(
        "--rate",
        type=_rate,
        default=100.0,
        help="common timeline rate in Hz (netcdf, 100; at most 10,000)",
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

    sp = add(
        "learn",
        cmd_learn,
        "Learn a task from trials into a library file, or add it to an existing library "
        "file or folder; without --task, learn every task of a corpus together.",
    )
    sp.epilog = (
        "Tasks learned together (learn CORPUS/ --out FILE.nc, CORPUS holding one folder of "
        "trials per task, named as the task, or trials that name their task, or a corpus "
        "store) are fitted as one library, "
        "and the weights of the feature counts and of the shape, for complete trials and "
        "for trials in progress, are chosen on their held-out trials; position-only tasks "
        "also choose there how their trials are aligned (phase by phase onto the tasks' mean "
        "phase bounds, or linearly in time; align.reference in --config sets it). A task "
        "learned on its own joins a library at the weights already there."
    )
    sp.add_argument(
        "trials",
        nargs="+",
        type=Path,
        help="NetCDF trials, session folders or position-only CSV files, or folders of them; "
        "without --task each trial goes to its own task (a CSV's is its folder's name: a "
        "corpus folder of one folder per task), or corpus stores",
    )
    sp.add_argument(
        "--task",
        default=None,
        help="name of the task; without it every task of the corpora is learned together",
    )
    sp.add_argument(
        "--out",
        required=True,
        help="library file (models/NAME.nc; an existing one gains the task; tasks learned "
        "together need a new one) or library folder (existing or ending in /: writes "
        "FOLDER/TASK.nc, or FOLDER/CORPUS.nc for tasks learned together)",
    )
    _add_fit_settings(sp)
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    models_help = "a library file, or a folder of them (*.nc) whose tasks are taken together"
    sp = add("relevance", cmd_relevance, "The credible feature relevance table of a model.")
    sp.add_argument("--model", "--models", dest="model", type=Path, required=True, help=models_help)
    sp.add_argument("--threshold", type=_FRACTION, default=0.7, help="fraction of trials (0.7)")
    sp.add_argument("--credibility", type=_MASS, default=0.9, help="credibility level (0.9)")
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add(
        "classify",
        cmd_classify,
        "Beliefs over the learned tasks, phase by phase, with credible intervals, for one "
        "trial or many; exit 1 when a trial is unknown, 2 when one cannot be read.",
    )
    sp.epilog = (
        "A belief is the posterior probability of a task given the trial's evidence so far, "
        "under a uniform prior over the learned tasks. Its interval shows how much that "
        "belief rests on the uncertain model parameters (a Bayesian bootstrap of the "
        "posterior draws holding --credible-mass of the replicates): narrow when every "
        "plausible parameter value tells the same story. It is not a frequency of being "
        "right; how often beliefs of a given size are right is measured in benchmarks/."
    )
    sp.add_argument(
        "trial",
        type=Path,
        nargs="+",
        help="trials: NetCDF files, session folders or CSVs, each one trial; with several, the "
        "library is read once, --json prints one JSON document per line, and a trial that "
        "cannot be read is named on stderr while the others are still classified (exit 2)",
    )
    sp.add_argument(
        "--models", "--model", dest="models", type=Path, required=True, help=models_help
    )
    sp.add_argument(
        "--online",
        action="store_true",
        help="feed the trial phase by phase through the online tracker and print the beliefs "
        "after each update (with --json: one JSON document per line, the last one the result)",
    )
    _add_classify_settings(sp)
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = sub.add_parser(
        "batch",
        help="Learn or classify many trials at once on a Dask cluster (local by default).",
        description="Learn or classify many trials at once on a Dask cluster: a local one of "
        "one worker process per core by default, or the cluster at --scheduler. A trial or "
        "task that fails is named on stderr and the others go on (exit 2 if any failed). "
        "batch pack writes a corpus folder into one corpus store, which both read a trial at "
        "a time.",
    )
    batch = sp.add_subparsers(dest="batch_command", metavar="COMMAND", required=True)

    def add_batch(
        name: str, func: Callable[[argparse.Namespace], int], help_: str, cluster: bool = True
    ):
        bp = batch.add_parser(name, help=help_, description=help_)
        bp.set_defaults(func=func)
        bp.add_argument("--quiet", "-q", action="store_true", help="print only results")
        if cluster:
            bp.add_argument(
                "--scheduler",
                default=None,
                metavar="ADDRESS",
                help="address of a running Dask scheduler (tcp://HOST:8786); default: a local "
                "cluster for this run",
            )
            bp.add_argument(
                "--workers",
                type=_COUNT,
                default=None,
                help="worker processes of the local cluster (default: one per core)",
            )
        bp.add_argument(
            "--json", action="store_true", help="one JSON document per line, with its name"
        )
        return bp

    bp = add_batch(
        "learn",
        cmd_batch_learn,
        "Learn every task of a corpus (one subfolder of trials per task, named as the task, "
        "or a corpus store) into a library folder: each trial read and framed as a worker "
        "task, then one fit per task.",
    )
    bp.add_argument(
        "corpus",
        type=Path,
        help="folder with one subfolder of trials per task, or a corpus store (batch pack)",
    )
    bp.add_argument("--out", type=Path, required=True, help="library folder (FOLDER/TASK.nc)")
    _add_fit_settings(bp)
    bp = add_batch(
        "classify",
        cmd_batch_classify,
        "Classify many trials against a library, one trial per worker task; exit 1 when a "
        "trial is unknown, 2 when one failed.",
    )
    bp.add_argument(
        "trial",
        type=Path,
        nargs="+",
        help="trial files, one trial each, or corpus stores (each trial of the store)",
    )
    bp.add_argument(
        "--models", "--model", dest="models", type=Path, required=True, help=models_help
    )
    _add_classify_settings(bp)
    bp = add_batch(
        "pack",
        cmd_batch_pack,
        "Pack a corpus folder (one subfolder of trials per task) into one corpus store: a "
        "NetCDF file of many trials, each read on its own by batch learn and batch classify.",
        cluster=False,
    )
    bp.add_argument("corpus", type=Path, help="folder with one subfolder of trials per task")
    bp.add_argument("--out", type=Path, required=True, help="the store file (.nc)")

    sp = add(
        "match",
        cmd_match,
        "Match one trial 1:1 against a learned task's prototype; exit 1 when not matched.",
    )
    sp.add_argument("trial", type=Path, help="the trial to match")
    src = sp.add_mutually_exclusive_group(required=True)
    src.add_argument("--model", "--models", dest="model", type=Path, help=models_help)
    src.add_argument(
        "--prototype",
        nargs="+",
        type=Path,
        default=None,
        metavar="TRIALS",
        help="or learn the prototype from these training trials",
    )
    sp.add_argument(
        "--task", default=None, help="the task to match (default: the library's only task)"
    )
    sp.add_argument(
        "--threshold",
        type=_FRACTION,
        default=None,
        help="least match probability (default: recognize.matching.DEFAULT_THRESHOLD)",
    )
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add("generalize", cmd_generalize, "The generalized trajectory of a learned task.")
    sp.add_argument("--model", "--models", dest="model", type=Path, required=True, help=models_help)
    sp.add_argument("--task", default=None, help="a learned task (default: the only one)")
    sp.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write the mean to .csv (time,x,y[,z]; time in s over the task's mean duration) "
        "or mean and band to .nc",
    )
    sp.add_argument(
        "--mode",
        type=int,
        default=None,
        help="mode of a multi-modal task (0, 1, ...; default: the mode of most trials)",
    )
    sp.add_argument(
        "--points",
        type=_number_in(2, 100_000, closed=True, integer=True),
        default=101,
        help="points in normalised time (101; 2 to 100,000)",
    )
    sp.add_argument("--credible-mass", type=_MASS, default=0.94, help="of the band (0.94)")
    sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = add(
        "report",
        cmd_report,
        "Write a report of library files: report.md and a self-contained report.html, "
        "with PNG figures.",
    )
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
        "--method",
        choices=FIT_METHODS,
        default=DEFAULT_METHOD,
        help="how the models are fitted, as for learn: nuts (default, about two minutes) or "
        "fast (the approximate closed form, about a minute; the report says so)",
    )
    where = sp.add_mutually_exclusive_group()
    where.add_argument(
        "--data",
        type=Path,
        default=None,
        help=f"trials to use (default {DEFAULT_DATA}; where it does not exist, the same data "
        "set is simulated into a temporary folder first)",
    )
    where.add_argument(
        "--simulate-into",
        type=Path,
        default=None,
        metavar="DIR",
        help="simulate the data set into DIR and keep it there",
    )
    sp.add_argument(
        "--seed",
        type=_SEED,
        default=0,
        help="seed of a simulated data set and of the model fits (default 0; "
        f"data set 0 is {DEFAULT_DATA})",
    )
    sp.add_argument("--out", type=Path, default=Path("report"), help="report folder (report)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    from motionpatterns._interrupt import interrupted, sigint_caught

    with sigint_caught():
        try:
            code = _run(argv)
        except KeyboardInterrupt:
            code = EXIT_INTERRUPTED
        if interrupted():  # also where an extension swallowed the exception and went on
            code = EXIT_INTERRUPTED
    if code == EXIT_INTERRUPTED:
        # files being written are temporary ones, never committed once Ctrl-C arrived
        # and removed on the way out (io.atomic)
        print("motionpatterns: interrupted (no file is left half-written)", file=sys.stderr)
    return code


@contextlib.contextmanager
def _warnings_as_lines(command: str):
    """Every warning shown as one line on stderr: its message and category, no source line."""

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        text = " ".join(str(message).split())
        print(f"motionpatterns {command}: warning: {text} ({category.__name__})", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


def _keep_dask_out() -> None:
    """Keep Dask out of a process whose command runs no cluster.

    With Dask installed (the ``cluster`` extra), xarray imports it the first time
    it decodes a file, only to ask whether an array is Dask's: a third of a second
    of a short command's start. Mapped to None in :data:`sys.modules`, Dask reads
    as not installed to every import in this process (xarray then takes its
    arrays as NumPy's). Only for the command line of a process (``main()``
    without arguments): a caller of :func:`main` in its own process keeps its Dask.
    """
    sys.modules.setdefault("dask", None)  # type: ignore[arg-type]


def _run(argv: Sequence[str] | None) -> int:
    from motionpatterns._progress import progress_shown

    parser = build_parser()
    args = parser.parse_args(argv)
    if argv is None and args.command != "batch":
        _keep_dask_out()
    # progress bars on a terminal only, never with --quiet or into --json output
    shown = not (args.quiet or getattr(args, "json", False))
    try:
        with progress_shown(shown), _warnings_as_lines(args.command):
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
    except OSError as e:  # permissions, a full disk, a folder where a file is expected
        where = f"{e.filename}: " if e.filename else ""
        print(f"motionpatterns {args.command}: error: {where}{e.strerror or e}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
