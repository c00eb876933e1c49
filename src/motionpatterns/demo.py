"""The main job on the embedded data: ``motionpatterns demo`` / ``make demo``.

It runs every stage that a user runs on their own data and writes a report folder
(Markdown summary, the same as one self-contained HTML page, and PNG figures).
"""

from __future__ import annotations

from pathlib import Path

from motionpatterns import dims
from motionpatterns.errors import EXIT_OK


def run_demo(data: Path, out: Path, quiet: bool = False) -> int:
    """Run the demo; returns the exit code."""
    from motionpatterns.features import relevance_table
    from motionpatterns.io.load import load_any
    from motionpatterns.pipeline import describe_trial
    from motionpatterns.summary import format_summary, summarize

    say = (lambda *a: None) if quiet else print
    trials = load_any(data)
    info = summarize(trials)
    say(format_summary(info))
    out.mkdir(parents=True, exist_ok=True)

    described = [describe_trial(ds) for ds in trials]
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
    lines += _learn_and_recognise(trials, described, figures, say)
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


def _learn_and_recognise(trials, described, figures: Path, say) -> list[str]:
    """Learn the tasks, report relevance, Table I and held-out classification."""
    import numpy as np

    from motionpatterns import plotting
    from motionpatterns.features import relevance_table as freq_table
    from motionpatterns.features import relevant_points
    from motionpatterns.recognize import MotionLibrary, classify, generalized_from_points

    lines: list[str] = []
    train, test = _split(trials)
    lib = MotionLibrary().fit(train, random_seed=0)
    n_train = sum(len(v) for v in train.values())
    say(f"\nlearned {len(lib.tasks)} tasks from {n_train} trials; {len(test)} held out")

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
            lib.model_.idata,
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
        lib2 = MotionLibrary(trajectory=False).fit(two, random_seed=0)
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
    preds = [classify(lib, ds) for ds in test]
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
