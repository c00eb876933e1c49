"""The main job on the embedded data: ``motionpatterns demo`` / ``make demo``.

It runs every stage that a user runs on their own data and writes a report folder
(Markdown summary, the same as one self-contained HTML page, and PNG figures).

Outside the repository, where ``data/embedded`` does not exist, the demo
simulates the same data set first (:func:`motionpatterns.simulate.write.write_simulated`
with the seed given; seed 0 writes the embedded files bit for bit), into a
temporary folder or the folder named.
"""

from __future__ import annotations

import contextlib
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from motionpatterns import dims
from motionpatterns._progress import progress, showing_progress
from motionpatterns.errors import EXIT_OK

#: the data set the demo reads where it exists (else it simulates the same trials)
DEFAULT_DATA = Path("data") / "embedded"


@contextlib.contextmanager
def demo_data(
    data: Path | None = None,
    *,
    simulate_into: Path | None = None,
    seed: int = 0,
    notice: Callable[[str], None] | None = None,
) -> Iterator[Path]:
    """The trials the demo reads, simulated when there are none.

    Parameters
    ----------
    data : Path, optional
        Trials to read. By default ``data/embedded`` where it exists, else the
        embedded data set simulated with ``seed``.
    simulate_into : Path, optional
        Simulate the data set into this folder and keep it there (even where
        ``data/embedded`` exists); by default a temporary folder, removed on
        leaving the block. Not together with ``data``.
    seed : int
        Seed of the simulated data set (0: the embedded one).
    notice : callable, optional
        Called with one line when the data set is simulated.

    Yields
    ------
    Path
        The folder or file of trials.
    """
    from motionpatterns.errors import InputError

    if data is not None and simulate_into is not None:
        raise InputError("give either the trials to use or a folder to simulate them into")
    if data is not None:
        yield data
        return
    if simulate_into is None and DEFAULT_DATA.is_dir():
        yield DEFAULT_DATA
        return
    from motionpatterns.simulate.write import write_simulated

    with contextlib.ExitStack() as stack:
        if simulate_into is None:
            temporary = tempfile.TemporaryDirectory(prefix="motionpatterns-demo-")
            folder = Path(stack.enter_context(temporary))
            where = f"a temporary folder, {folder} (removed afterwards)"
        else:
            folder = simulate_into
            where = str(folder)
        if notice is not None:
            reason = "" if simulate_into is not None else f"no {DEFAULT_DATA} here: "
            what = f"simulating its trials (seed {seed}; 0 gives {DEFAULT_DATA})"
            notice(f"{reason}{what} into {where}")
        write_simulated(folder, seed=seed, progress=showing_progress())
        yield folder


def run_demo(
    data: Path | None,
    out: Path,
    quiet: bool = False,
    *,
    seed: int = 0,
    simulate_into: Path | None = None,
    method: str | None = None,
) -> int:
    """Run the demo and write its report.

    Parameters
    ----------
    data : Path or None
        Trials to use; None: ``data/embedded``, or the same data set simulated
        where that folder does not exist (see :func:`demo_data`).
    out : Path
        Report folder (``report.md``, ``report.html``, ``figures/``).
    quiet : bool
        Print nothing but errors.
    seed : int
        Seed of a simulated data set and of the model fits.
    simulate_into : Path, optional
        Keep the simulated data set in this folder.
    method : str
        How the models are fitted (:data:`motionpatterns.model.methods.FIT_METHODS`):
        NUTS by default (None); ``"fast"`` for the approximate closed form.

    Returns
    -------
    int
        The exit code.
    """

    def notice(line: str) -> None:
        if not quiet:
            print(f"motionpatterns demo: {line}", file=sys.stderr)

    # imported here: the command line imports this module at start-up
    from motionpatterns.model.methods import DEFAULT_METHOD, check_method

    with demo_data(data, simulate_into=simulate_into, seed=seed, notice=notice) as folder:
        return _run_demo(folder, out, quiet, seed, check_method(method or DEFAULT_METHOD))


def _run_demo(data: Path, out: Path, quiet: bool, seed: int, method: str) -> int:
    from motionpatterns.features import relevance_table
    from motionpatterns.io.load import load_any
    from motionpatterns.pipeline import describe_trial
    from motionpatterns.summary import format_summary, summarize

    say = (lambda *a: None) if quiet else print
    trials = load_any(data)
    info = summarize(trials)
    say(format_summary(info))
    out.mkdir(parents=True, exist_ok=True)

    described = [describe_trial(ds) for ds in progress(trials, desc="phases and features")]
    lines = ["# motionpatterns report", "", "## Data", "", "```", format_summary(info), "```", ""]
    if all(dims.PHASE_TRUE in ds.data_vars for ds in trials):
        from motionpatterns.phases.evaluate import evaluate_trial, markdown, summarise

        rows = summarise([evaluate_trial(d.trial, d.segmentation) for d in described])
        _, acc, med, _, _ = rows[-1]
        say(
            f"phase segmentation: {100 * acc:.1f}% of samples as in the truth, "
            f"median boundary error {med:.0f} ms"
        )
        lines += ["## Phase segmentation against the simulator's truth", "", markdown(rows), ""]

    from motionpatterns import plotting

    figures = out / "figures"
    first = described[0]
    plotting.save_figure(
        plotting.plot_sensors_with_phases(first.trial, first.segmentation),
        figures / "sensors_phases.png",
    )
    lines += ["![sensors and phases](figures/sensors_phases.png)", ""]

    tasks = sorted({d.trial.attrs["task"] for d in described})
    lines += ["## Frequentist feature relevance (threshold 0.7 of the trials)", ""]
    for task in tasks:
        feats = [d.features for d in described if d.trial.attrs["task"] == task]
        table = relevance_table(feats)
        rel = table[table["relevant"]]
        task_trials = [d.trial for d in described if d.trial.attrs["task"] == task]
        plotting.save_figure(
            plotting.plot_trajectories_3d(task_trials, title=f"{task}: raw hand trajectories"),
            figures / f"{task}_trajectories.png",
        )
        plotting.save_figure(
            plotting.plot_feature_selection(feats, table, title=f"{task}: relevant directions"),
            figures / f"{task}_feature_selection.png",
        )
        say(f"\n{task}: relevant features per phase")
        lines += [f"### {task}", "", "| phase | kind | relevant features |", "|---|---|---|"]
        for (phase, kind), g in rel.groupby(["phase", "kind"], sort=False):
            names = ", ".join(g["feature"])
            say(f"  {phase:<10} {kind:<12} {names}")
            lines.append(f"| {phase} | {kind} | {names} |")
        lines += [
            "",
            f"![{task} trajectories](figures/{task}_trajectories.png)",
            f"![{task} feature selection](figures/{task}_feature_selection.png)",
            "",
        ]
    lines += _learn_and_recognise(trials, described, figures, say, seed, method)
    from motionpatterns.report import write_report

    report = write_report("\n".join(lines) + "\n", out)
    say(f"\nreport written to {report} and {report.with_suffix('.html')}")
    return EXIT_OK


def _split(trials, held_out: str = "t07"):
    train: dict[str, list] = {}
    test = []
    for ds in trials:
        if str(ds.attrs["trial_id"]).endswith(held_out):
            test.append(ds)
        else:
            train.setdefault(str(ds.attrs["task"]), []).append(ds)
    return train, test


def _learn_and_recognise(
    trials, described, figures: Path, say, seed: int, method: str
) -> list[str]:
    """Learn the tasks, report relevance, Table I and held-out classification."""
    import numpy as np

    from motionpatterns import plotting
    from motionpatterns.features import relevance_table as freq_table
    from motionpatterns.features import relevant_points
    from motionpatterns.model.methods import method_label
    from motionpatterns.recognize import MotionLibrary, classify, generalized_from_points

    lines: list[str] = []
    train, test = _split(trials)
    lib = MotionLibrary(method=method).fit(train, random_seed=seed)
    n_train = sum(len(v) for v in train.values())
    say(f"\nlearned {len(lib.tasks)} tasks from {n_train} trials; {len(test)} held out")
    say(f"posterior: {method_label(method)}")
    lines += [f"Posterior: {method_label(method)}.", ""]

    # credible relevance
    table = lib.relevance()
    rel = table[table["relevant"]]
    lines += [
        "## Credible feature relevance",
        "",
        "Posterior probability that a feature occurs in at least 70% of a task's trials; "
        "relevant above 0.9.",
        "",
        "| task | phase | kind | relevant features (posterior probability) |",
        "|---|---|---|---|",
    ]
    say("\ncredible feature relevance (P(occurs in >= 70% of trials) > 0.9)")
    for (task, phase, kind), g in rel.groupby(["task", "phase", "kind"], sort=False):
        items = ", ".join(
            f"{f} ({p:.2f})" for f, p in zip(g["feature"], g["prob_relevant"], strict=True)
        )
        say(f"  {task:<16} {phase:<10} {kind:<4} {items}")
        lines.append(f"| {task} | {phase} | {kind} | {items} |")
    task0 = lib.tasks[0]
    plotting.save_figure(
        plotting.plot_relevance_forest(
            lib.model_.fit_groups,
            kind="dir",
            task=task0,
            phase=[p for p in ("lift", "transport", "hold") if p in lib.task_phases_[task0]],
            min_mean=0.2,
        ),
        figures / "relevance_forest.png",
    )
    lines += ["", "![relevance](figures/relevance_forest.png)", ""]

    # generalized trajectories and the arc-length alternative
    lines += ["## Generalized trajectories", ""]
    for task in lib.tasks:
        g = lib.generalized(task)
        plotting.save_figure(
            plotting.plot_generalized(
                lib.data_[task]["position"],
                g["mean"],
                g["low"],
                g["high"],
                units="in",
                title=f"{task}: generalized trajectory, 94% credible band",
            ),
            figures / f"{task}_generalized.png",
        )
        feats = [d.features for d in described if d.trial.attrs["task"] == task]
        points = relevant_points(feats, freq_table(feats))
        curve = generalized_from_points(points, units="in")
        plotting.save_figure(
            plotting.plot_arclength_interpolation(
                points, curve, units="in", title=f"{task}: arc-length interpolation"
            ),
            figures / f"{task}_arclength.png",
        )
        lines += [
            f"![{task} generalized](figures/{task}_generalized.png)",
            f"![{task} arc length](figures/{task}_arclength.png)",
            "",
        ]

    # Table I: two tasks learned from 7 trials each, a new pick-and-place classified
    s1 = [ds for ds in trials if ds.attrs["subject"] == "s1"]
    two = {
        t: [ds for ds in s1 if ds.attrs["task"] == t] for t in ("pick_and_place", "pick_and_lift")
    }
    if all(len(v) >= 2 for v in two.values()):
        lib2 = MotionLibrary(trajectory=False, method=method).fit(two, random_seed=seed)
        new = next(
            ds
            for ds in trials
            if ds.attrs["task"] == "pick_and_place" and ds.attrs["subject"] != "s1"
        )
        c = classify(lib2, new)
        say(f"\nTable I: beliefs (%) for the new trial {new.attrs['trial_id']}")
        say(c.table().to_string())
        plotting.save_figure(
            plotting.plot_beliefs(
                c.beliefs,
                true_task="pick_and_place",
                beliefs_low=c.low,
                beliefs_high=c.high,
                title=f"Beliefs per phase for {new.attrs['trial_id']}",
            ),
            figures / "table1_beliefs.png",
        )
        lines += [
            "## Table I: classification phase by phase",
            "",
            f"Learned from 7 trials each of subject s1; new trial {new.attrs['trial_id']}.",
            "",
            c.table().to_markdown()
            if _has_tabulate()
            else "```\n" + c.table().to_string() + "\n```",
            "",
            "![beliefs](figures/table1_beliefs.png)",
            "",
        ]

    # held-out trials, all tasks
    preds = [classify(lib, ds) for ds in progress(test, desc="held-out trials")]
    truth = [str(ds.attrs["task"]) for ds in test]
    acc = float(np.mean([p.predicted == t for p, t in zip(preds, truth, strict=True)]))
    p_true = [float(p.final.sel(task=t)) for p, t in zip(preds, truth, strict=True)]
    say(
        f"\nheld-out trials: accuracy {acc:.3f} ({len(test)} trials), "
        f"median belief in the true task {np.median(p_true):.3f}"
    )
    lines += [
        "## Held-out trials",
        "",
        f"Accuracy {acc:.3f} over {len(test)} held-out trials (the 7th of each subject and task); "
        f"median final belief in the true task {np.median(p_true):.3f}.",
        "",
    ]
    return lines


def _has_tabulate() -> bool:
    try:
        import tabulate  # noqa: F401
    except ImportError:
        return False
    return True
