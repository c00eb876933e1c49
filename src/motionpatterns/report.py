"""Reports of fitted model files: relevance tables and generalized trajectories."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def write_model_report(models: Sequence[Path], out: Path) -> Path:
    """Write ``out/report.md`` and its figures for each library file in ``models``.

    For every task: the credible relevance table, a forest plot of the occurrence
    probabilities of its phases, and its generalized trajectory with the 94% band
    over normalised time (when the model has a trajectory part).
    """
    from motionpatterns import plotting
    from motionpatterns.model import plot_relevance
    from motionpatterns.recognize import MotionLibrary

    out = Path(out)
    figures = out / "figures"
    lines = ["# motionpatterns model report", ""]
    for path in models:
        lib = MotionLibrary.load(path)
        stem = Path(path).stem
        lines += [f"## {Path(path).name}", "", f"tasks: {', '.join(lib.tasks)}", ""]
        table = lib.relevance()
        for task in lib.tasks:
            rel = table[(table["task"] == task) & table["relevant"]]
            lines += [
                f"### {task}",
                "",
                "| phase | kind | feature | P(relevant) |",
                "|---|---|---|---:|",
            ]
            lines += [
                f"| {r.phase} | {r.kind} | {r.feature} | {r.prob_relevant:.2f} |"
                for r in rel.itertuples()
            ]
            lines.append("")
            name = f"{stem}_{task}_relevance.png"
            plotting.save_figure(
                plot_relevance(
                    lib.model_.idata,
                    kind="dir",
                    task=task,
                    phase=lib.task_phases_[task],
                    min_mean=0.05,
                ),
                figures / name,
            )
            lines += [f"![{task} relevance](figures/{name})", ""]
            if lib.trajectory:
                g = lib.generalized(task)
                name = f"{stem}_{task}_generalized.png"
                plotting.save_figure(
                    plotting.plot_generalized_time(
                        g["mean"],
                        g["low"],
                        g["high"],
                        units=lib.units_ or None,
                        title=f"{task}: generalized trajectory",
                    ),
                    figures / name,
                )
                lines += [f"![{task} generalized](figures/{name})", ""]
    report = out / "report.md"
    from motionpatterns.io._atomic import atomic_file

    with atomic_file(report) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return report
