"""Credible feature relevance: which features occur in most of a task's trials.

For every posterior draw, task ``g``, phase ``i`` and feature ``k`` the
per-trial occurrence probability is the probability that a new trial with the
phase's typical count ``n`` (median over the task's trials) shows the feature at
least ``m`` times (``m = max(min_count, ceil(min_frequency * n))``). Under the
Dirichlet-multinomial the count of one feature is beta-binomial, so::

    p_occ = P(X_k >= m),  X_k ~ BetaBinomial(n, conc * theta_k, conc * (1 - theta_k))

The feature is *relevant* (the paper's threshold rule, "found in the majority of
the trajectories") when the posterior probability that ``p_occ`` reaches the
threshold (default 0.7) exceeds the credibility level (default 0.9).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

import arviz as az
import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.figure import Figure
from scipy import stats

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.model.data import COUNT_KINDS

COLUMNS = [
    "task",
    "phase",
    "kind",
    "feature",
    "p_occurrence_mean",
    "hdi_low",
    "hdi_high",
    "prob_relevant",
    "relevant",
]


def _kinds(idata: az.InferenceData, kinds: Sequence[str] | None) -> list[str]:
    have = [k for k in COUNT_KINDS if f"theta_{k}" in idata["posterior"]]
    if kinds is None:
        return have
    for k in kinds:
        if k not in have:
            raise InputError(f"no '{k}' part in the model (have {have})", field="kind")
    return list(kinds)


def typical_counts(idata: az.InferenceData, kind: str) -> xr.DataArray:
    """Median total count per task and phase over the task's trials (at least 1)."""
    const = idata["constant_data"]
    n = const[f"n_{kind}"]
    tot = const["task_of_trial"].values
    tasks = idata["posterior"][dims.TASK].values
    med = np.stack(
        [
            np.median(n.values[tot == g], axis=0) if np.any(tot == g) else np.ones(n.shape[1])
            for g in range(len(tasks))
        ]
    )
    med = np.maximum(np.round(med), 1).astype(np.int64)
    return xr.DataArray(
        med,
        dims=(dims.TASK, dims.PHASE),
        coords={dims.TASK: tasks, dims.PHASE: n[dims.PHASE].values},
    )


def _betabinom_sf(m: np.ndarray, n: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """P(X >= m) for X ~ BetaBinomial(n, a, b), elementwise.

    ``m = 1`` (the common case: the feature occurs at all) has the closed form
    ``1 - B(a, b + n) / B(a, b)``; other thresholds use scipy.
    """
    from scipy.special import gammaln

    m, n, a, b = np.broadcast_arrays(m, n, a, b)
    out = np.zeros(m.shape)
    one = (m <= 1) & (n >= 1)
    p0 = np.exp(
        gammaln(b[one] + n[one])
        + gammaln(a[one] + b[one])
        - gammaln(a[one] + b[one] + n[one])
        - gammaln(b[one])
    )
    out[one] = 1.0 - p0
    out[(m <= 0)] = 1.0
    rest = (m > 1) & (m <= n)
    if rest.any():
        out[rest] = stats.betabinom.sf(m[rest] - 1, n[rest], a[rest], b[rest])
    return out


def occurrence_probability(
    idata: az.InferenceData,
    kind: str = "dir",
    min_count: int = 1,
    min_frequency: float | None = None,
) -> xr.DataArray:
    """Posterior draws of the per-trial occurrence probability of each feature.

    Parameters
    ----------
    idata : arviz.InferenceData
        A fitted task model.
    kind : {"dir", "ori"}
        Direction or orientation features.
    min_count : int
        Smallest count that counts as an occurrence.
    min_frequency : float, optional
        Alternatively, the smallest fraction of the phase's steps.

    Returns
    -------
    xarray.DataArray
        Dims (chain, draw, task, phase, feature), named ``p_occurrence``.
    """
    _kinds(idata, [kind])
    post = idata["posterior"]
    theta = post[f"theta_{kind}"]
    conc = post[f"conc_{kind}"]
    n = typical_counts(idata, kind)
    if min_frequency is not None:
        # numpy's ufuncs give a DataArray for a DataArray
        m = cast(xr.DataArray, np.maximum(np.ceil(min_frequency * n), min_count)).astype(np.int64)
    else:
        m = xr.full_like(n, max(int(min_count), 1))
    a = (conc * theta).clip(1e-12, None)
    b = (conc * (1.0 - theta)).clip(1e-12, None)
    nn, mm = xr.broadcast(n, m)
    nn, mm, a, b = xr.broadcast(nn, mm, a, b)
    p = _betabinom_sf(mm.values, nn.values, a.values, b.values)
    return xr.DataArray(np.clip(p, 0.0, 1.0), dims=a.dims, coords=a.coords, name="p_occurrence")


def relevance_dataset(
    idata: az.InferenceData,
    threshold: float = 0.7,
    credibility: float = 0.9,
    hdi_prob: float = 0.94,
    kinds: Sequence[str] | None = None,
    min_count: int = 1,
    min_frequency: float | None = None,
) -> xr.Dataset:
    """Relevance statistics as an :class:`xarray.Dataset`.

    Returns
    -------
    xarray.Dataset
        Variables ``p_occurrence_mean_<kind>``, ``hdi_low_<kind>``,
        ``hdi_high_<kind>``, ``prob_relevant_<kind>`` and ``relevant_<kind>``
        with dims (task, phase, feature); ``threshold``, ``credibility`` and
        ``hdi_prob`` in the attributes.
    """
    for name, value, closed in (
        ("threshold", threshold, True),
        ("credibility", credibility, False),
        ("hdi_prob", hdi_prob, False),
    ):
        inside = 0.0 <= value <= 1.0 if closed else 0.0 < value < 1.0
        if not (isinstance(value, int | float) and math.isfinite(value) and inside):
            span = "[0, 1]" if closed else "(0, 1)"
            raise InputError(f"must be a probability in {span}, got {value!r}", field=name)
    out: dict[str, xr.DataArray] = {}
    for kind in _kinds(idata, kinds):
        p = occurrence_probability(idata, kind, min_count, min_frequency)
        hdi = az.hdi(p.to_dataset(), hdi_prob=hdi_prob)["p_occurrence"]
        prob = (p >= threshold).mean(("chain", "draw"))
        out[f"p_occurrence_mean_{kind}"] = p.mean(("chain", "draw"))
        out[f"hdi_low_{kind}"] = hdi.sel(hdi="lower", drop=True)
        out[f"hdi_high_{kind}"] = hdi.sel(hdi="higher", drop=True)
        out[f"prob_relevant_{kind}"] = prob
        out[f"relevant_{kind}"] = prob > credibility
    return xr.Dataset(
        out, attrs={"threshold": threshold, "credibility": credibility, "hdi_prob": hdi_prob}
    )


def feature_relevance(
    idata: az.InferenceData,
    threshold: float = 0.7,
    credibility: float = 0.9,
    hdi_prob: float = 0.94,
    kinds: Sequence[str] | None = None,
    min_count: int = 1,
    min_frequency: float | None = None,
) -> pd.DataFrame:
    """Tidy table of the credible relevance of every task, phase and feature.

    Parameters
    ----------
    idata : arviz.InferenceData
        A fitted task model.
    threshold : float
        Fraction of trials in which a relevant feature occurs (paper: 0.7).
    credibility : float
        Posterior probability above which a feature is called relevant.
    hdi_prob : float
        Mass of the reported HDI of the occurrence probability.
    kinds : sequence of {"dir", "ori"}, optional
        Feature kinds; all in the model by default.
    min_count, min_frequency
        Occurrence definition (see :func:`occurrence_probability`).

    Returns
    -------
    pandas.DataFrame
        Columns ``task, phase, kind, feature, p_occurrence_mean, hdi_low,
        hdi_high, prob_relevant, relevant``.
    """
    ds = relevance_dataset(idata, threshold, credibility, hdi_prob, kinds, min_count, min_frequency)
    frames = []
    for kind in _kinds(idata, kinds):
        fdim = COUNT_KINDS[kind][1]
        stats_ = [c for c in COLUMNS[4:]]
        sub = xr.Dataset({c: ds[f"{c}_{kind}"] for c in stats_})
        df = sub.to_dataframe().reset_index().rename(columns={fdim: "feature"})
        df["kind"] = kind
        frames.append(df[COLUMNS])
    table = pd.concat(frames, ignore_index=True)
    table["relevant"] = table["relevant"].astype(bool)
    return table


def plot_relevance(
    idata: az.InferenceData,
    kind: str = "dir",
    task: str | Sequence[str] | None = None,
    phase: str | Sequence[str] | None = None,
    threshold: float = 0.7,
    hdi_prob: float = 0.94,
    min_count: int = 1,
    min_frequency: float | None = None,
    min_mean: float = 0.0,
) -> Figure:
    """Forest plot of the occurrence probabilities with the relevance threshold.

    Parameters
    ----------
    idata : arviz.InferenceData
    kind : {"dir", "ori"}
    task, phase : str or sequence of str, optional
        Selection; all by default.
    threshold : float
        Drawn as a vertical line.
    hdi_prob : float
    min_count, min_frequency
        Occurrence definition (see :func:`occurrence_probability`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    p = occurrence_probability(idata, kind, min_count, min_frequency)
    sel = {}
    if task is not None:
        sel[dims.TASK] = [task] if isinstance(task, str) else list(task)
    if phase is not None:
        sel[dims.PHASE] = [phase] if isinstance(phase, str) else list(phase)
    p = p.sel(sel)
    if min_mean > 0:
        fdim = next(d for d in p.dims if d not in ("chain", "draw", dims.TASK, dims.PHASE))
        mean = p.mean(("chain", "draw"))
        keep = (mean > min_mean).any([d for d in mean.dims if d != fdim])
        p = p.sel({fdim: keep.values})
    rows = math.prod(p.sizes[d] for d in p.dims if d not in ("chain", "draw"))
    axes = az.plot_forest(
        p.to_dataset(),
        combined=True,
        hdi_prob=hdi_prob,
        figsize=(7.0, max(3.0, 0.18 * rows + 1.0)),
    )
    ax = np.ravel(axes)[0]
    ax.axvline(threshold, color="C3", linestyle="--", linewidth=1.0)
    ax.set_xlim(-0.02, 1.02)
    ax.set_title(f"per-trial occurrence probability ({kind}), threshold {threshold}")
    ax.set_xlabel("P(feature occurs in a trial of the task)")
    ax.figure.subplots_adjust(left=0.38, right=0.97)
    return ax.figure
