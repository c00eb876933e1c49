"""Forest plot of the credible feature relevance of a task model."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.plotting._common import new_figure
from motionpatterns.plotting.style import pretty, styled

if TYPE_CHECKING:
    import arviz as az

#: colours of the features called relevant and of the others
RELEVANT_COLOR = "#b2182b"
OTHER_COLOR = "#2166ac"
_KIND_NAMES = {"dir": "direction", "ori": "orientation"}
_SAMPLE_DIMS = ("chain", "draw")


def _hdi(samples: NDArray[np.float64], prob: float) -> tuple[float, float]:
    """The narrowest interval holding ``prob`` of the samples."""
    x = np.sort(samples[np.isfinite(samples)])
    if x.size == 0:
        return float("nan"), float("nan")
    k = max(int(np.floor(prob * x.size)), 1)
    if k >= x.size:
        return float(x[0]), float(x[-1])
    widths = x[k:] - x[: x.size - k]
    i = int(np.argmin(widths))
    return float(x[i]), float(x[i + k])


def _as_list(value: str | Sequence[str] | None) -> list[str] | None:
    if value is None:
        return None
    return [value] if isinstance(value, str) else [str(v) for v in value]


@styled
def plot_relevance_forest(
    idata: az.InferenceData | xr.DataArray,
    kind: str = "dir",
    task: str | Sequence[str] | None = None,
    phase: str | Sequence[str] | None = None,
    threshold: float = 0.7,
    hdi_prob: float = 0.94,
    credibility: float = 0.9,
    min_count: int = 1,
    min_frequency: float | None = None,
    min_mean: float = 0.0,
    *,
    title: str | None = None,
) -> Figure:
    """Per-trial occurrence probability of each feature, with the relevance threshold.

    One row per (phase, feature): the posterior mean (a dot) and its HDI (a
    line); features whose probability of reaching ``threshold`` exceeds
    ``credibility`` (the relevance rule of
    :func:`~motionpatterns.model.relevance_table`) are drawn in
    :data:`RELEVANT_COLOR`. Drawn with the package's figure style, unlike
    :func:`arviz.plot_forest`, whose fonts grow with the figure.

    Parameters
    ----------
    idata : arviz.InferenceData or xarray.DataArray
        A fitted task model, or the draws of
        :func:`~motionpatterns.model.occurrence_probability` (dims chain, draw,
        task, phase and a feature dimension).
    kind : {"dir", "ori"}
        Direction or orientation features (with ``idata`` a model).
    task, phase : str or sequence of str, optional
        Selection; all by default.
    threshold : float
        Drawn as a vertical line.
    hdi_prob : float
        Mass of the interval drawn.
    credibility : float
        Posterior probability above which a feature is called relevant.
    min_count, min_frequency
        Occurrence definition (see :func:`~motionpatterns.model.occurrence_probability`).
    min_mean : float
        Rows (a feature in a phase) whose mean occurrence probability is at
        most this are left out.
    title : str, optional
        Axes title; default names the tasks and the kind.

    Returns
    -------
    matplotlib.figure.Figure
        One axes: rows labelled ``phase: feature``, the probability on the
        horizontal axis.
    """
    if isinstance(idata, xr.DataArray):
        p = idata
    else:
        from motionpatterns.model.relevance import occurrence_probability

        p = occurrence_probability(idata, kind, min_count, min_frequency)
    fdims = [d for d in p.dims if d not in (*_SAMPLE_DIMS, dims.TASK, dims.PHASE)]
    if len(fdims) != 1 or not {*_SAMPLE_DIMS, dims.TASK, dims.PHASE} <= set(p.dims):
        raise InputError(
            f"occurrence draws need dims (chain, draw, task, phase, feature), got {p.dims}",
            field="idata",
        )
    fdim = fdims[0]
    sel = {}
    tasks = _as_list(task)
    phases = _as_list(phase)
    if tasks is not None:
        sel[dims.TASK] = tasks
    if phases is not None:
        sel[dims.PHASE] = phases
    p = p.sel(sel).transpose(dims.TASK, dims.PHASE, fdim, *_SAMPLE_DIMS)
    tasks = [str(t) for t in p[dims.TASK].values]
    several = len(tasks) > 1
    labels, centres, lows, highs, relevant, groups = [], [], [], [], [], []
    for t in tasks:
        for ph in [str(v) for v in p[dims.PHASE].values]:
            for f in [str(v) for v in p[fdim].values]:
                draws = np.asarray(
                    p.sel({dims.TASK: t, dims.PHASE: ph, fdim: f}).values, dtype=float
                ).ravel()
                centre = float(np.nanmean(draws)) if np.isfinite(draws).any() else np.nan
                if min_mean > 0 and not centre > min_mean:
                    continue
                lo, hi = _hdi(draws, hdi_prob)
                labels.append(f"{pretty(t)} · {ph}: {f}" if several else f"{ph}: {f}")
                centres.append(centre)
                lows.append(lo)
                highs.append(hi)
                relevant.append(float(np.mean(draws >= threshold)) > credibility)
                groups.append((t, ph))
    n = len(labels)
    if n == 0:
        raise InputError(f"no feature has a mean occurrence above {min_mean}", field="min_mean")
    fig = new_figure(7.5, max(3.0, 0.26 * n + 1.6))
    ax = fig.add_subplot()
    y = np.arange(n)[::-1]
    starts = [k for k in range(n) if k == 0 or groups[k] != groups[k - 1]] + [n]
    for j in range(0, len(starts) - 1, 2):  # every other phase shaded
        ax.axhspan(n - starts[j + 1] - 0.5, n - starts[j] - 0.5, color="#f0f0f0", lw=0, zorder=0)
    colors = [RELEVANT_COLOR if r else OTHER_COLOR for r in relevant]
    ax.hlines(y, lows, highs, colors=colors, lw=2.0, zorder=2)
    ax.scatter(centres, y, c=colors, s=22, zorder=3, edgecolors="white", linewidths=0.6)
    ax.axvline(threshold, color="#333333", ls="--", lw=1.0, zorder=1)
    ax.set_yticks(y, labels)
    ax.set_ylim(-0.6, n - 0.4)
    ax.set_xlim(-0.02, 1.02)
    ax.set_xlabel("P(feature occurs in a trial of the task)")
    ax.set_ylabel("phase: feature")
    ax.grid(axis="x", alpha=0.3, lw=0.5)
    handles = [
        Line2D([], [], color=RELEVANT_COLOR, marker="o", lw=2.0, label="relevant"),
        Line2D([], [], color=OTHER_COLOR, marker="o", lw=2.0, label="not relevant"),
        Line2D([], [], color="#333333", ls="--", lw=1.0, label=f"threshold {threshold:g}"),
    ]
    fig.legend(
        handles=handles,
        loc="outside right upper",
        title=f"mean, {100 * hdi_prob:.0f}% HDI",
    )
    if not title:
        what = _KIND_NAMES.get(kind, kind) if not isinstance(idata, xr.DataArray) else fdim
        title = f"{', '.join(pretty(t) for t in tasks)}: occurrence of the {what} features"
    ax.set_title(title)
    return fig


__all__ = ["OTHER_COLOR", "RELEVANT_COLOR", "plot_relevance_forest"]
