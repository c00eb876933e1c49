"""Evolution of the task beliefs over the phases of a new trial (paper Table I)."""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.plotting._common import new_figure
from motionpatterns.plotting.style import pretty, styled, task_color


def _phase_task(da: xr.DataArray, what: str) -> xr.DataArray:
    if set(da.dims) != {dims.PHASE, dims.TASK}:
        raise InputError(f"{what} needs dims (phase, task), got {da.dims}", field=what)
    return da.transpose(dims.PHASE, dims.TASK)


@styled
def plot_beliefs(
    beliefs: xr.DataArray,
    *,
    true_task: str | None = None,
    beliefs_low: xr.DataArray | None = None,
    beliefs_high: xr.DataArray | None = None,
    title: str | None = None,
) -> Figure:
    """Belief in each task after each action phase of a new trial (Table I as a plot).

    Parameters
    ----------
    beliefs : xarray.DataArray
        Dims ``(phase, task)``, each row summing to 1; phases in the order drawn.
    true_task : str, optional
        The trial's actual task: its line is drawn thicker and marked in the legend.
    beliefs_low, beliefs_high : xarray.DataArray, optional
        Lower and upper credible bounds, same dims and coordinates; drawn as
        error bars.
    title : str, optional
        Axes title; default names ``true_task`` when given.

    Returns
    -------
    matplotlib.figure.Figure
        One axes: a line with markers per task, the phases on the horizontal axis,
        belief in [0, 1]; the uniform prior as a dotted line; the legend beside the axes.
    """
    b = _phase_task(beliefs, "beliefs")
    low = None if beliefs_low is None else _phase_task(beliefs_low, "beliefs_low")
    high = None if beliefs_high is None else _phase_task(beliefs_high, "beliefs_high")
    if (low is None) != (high is None):
        raise InputError("give both beliefs_low and beliefs_high, or neither", field="beliefs_low")
    phases = [str(p) for p in b[dims.PHASE].values]
    tasks = [str(t) for t in b[dims.TASK].values]
    if true_task is not None and str(true_task) not in tasks:
        raise InputError(f"true_task {true_task!r} is not one of {tasks}", field="true_task")
    x = np.arange(len(phases))
    fig = new_figure(max(6.5, 1.15 * len(phases) + 3.5), 4.6)
    ax = fig.add_subplot()
    ax.axhline(1.0 / max(len(tasks), 1), color="#888888", ls=":", lw=1.0, label="uniform prior")
    markers = ("o", "s", "^", "D", "v", "P", "X", "*")
    dodge = 0.05 if len(tasks) > 1 and low is not None else 0.0
    for k, task in enumerate(tasks):
        y = np.asarray(b.sel({dims.TASK: task}).values, dtype=float)
        yerr = None
        if low is not None and high is not None:
            lo = np.asarray(low.sel({dims.PHASE: phases, dims.TASK: task}).values, dtype=float)
            hi = np.asarray(high.sel({dims.PHASE: phases, dims.TASK: task}).values, dtype=float)
            yerr = np.vstack([np.clip(y - lo, 0, None), np.clip(hi - y, 0, None)])
        is_true = true_task is not None and task == str(true_task)
        name = pretty(task) + (" (true task)" if is_true else "")
        ax.errorbar(
            x + dodge * (k - (len(tasks) - 1) / 2),
            y,
            yerr=yerr,
            color=task_color(task, k),
            marker=markers[k % len(markers)],
            markersize=8 if is_true else 6,
            lw=2.6 if is_true else 1.5,
            capsize=4,
            label=name,
            clip_on=False,
            zorder=4 if is_true else 3,
        )
    ax.set_xticks(x, [pretty(p) for p in phases])
    ax.set_xlim(-0.3, len(phases) - 0.7)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("action phase (belief after the phase)")
    ax.set_ylabel("belief P(task | trial so far)")
    ax.grid(alpha=0.3, lw=0.5)
    fig.legend(loc="outside right upper", title="task")
    if not title:
        title = "Task beliefs, phase by phase"
        if true_task is not None:
            title += f": a {pretty(str(true_task))} trial"
    ax.set_title(title)
    return fig


__all__ = ["plot_beliefs"]
