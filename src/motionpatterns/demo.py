"""The main job on the embedded data: ``motionpatterns demo`` / ``make demo``.

It runs every stage that a user runs on their own data and writes a report folder
(Markdown summary and PNG figures).
"""

from __future__ import annotations

from pathlib import Path

from motionpatterns import dims
from motionpatterns.cli import EXIT_OK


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
    (out / "report.md").write_text("\n".join(lines) + "\n")
    say(f"\nreport written to {out / 'report.md'}")
    return EXIT_OK
