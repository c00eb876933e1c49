"""Frequentist selection of the relevant features of a task (paper, section III-D).

For each trial and action phase the frequency ``P(c)`` of every class ``c`` (a
direction or a hand orientation) is the share of the phase's steps in that class
(:func:`motionpatterns.features.dataset.frequencies`). A class is **frequent** in
a trial's phase when ``P(c) >= min_frequency`` and **relevant** in the phase when
it is frequent in at least ``threshold`` of the task's trials. A trial in which
the phase has no step counts as a trial where the class is not frequent.

Defaults: ``threshold = 0.7``, the paper's example; ``min_frequency = 0.1``,
about 2.7 times the uniform share of the 27 direction classes (0.037), so that
a class must make up a visible part of the phase (10 of 100 steps) to count,
while the three orientation classes pass it easily when present. Each feature
set is selected on its own, as in the paper.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.features import dataset as fds

DEFAULT_MIN_FREQUENCY = 0.1
DEFAULT_THRESHOLD = 0.7
#: columns of :func:`relevance_table`
TABLE_COLUMNS = ("phase", "feature", "kind", "fraction_of_trials", "relevant")


def relevance(
    counts: xr.DataArray,
    *,
    min_frequency: float = DEFAULT_MIN_FREQUENCY,
    threshold: float = DEFAULT_THRESHOLD,
) -> xr.Dataset:
    """Relevant classes of one feature set from per-trial counts.

    Parameters
    ----------
    counts : xarray.DataArray
        Dims ``(trial, phase, kind)`` with ``kind`` ``direction`` or
        ``orientation`` (:func:`motionpatterns.features.dataset.trials_phase_counts`).
    min_frequency : float
        Least frequency of a class in a trial's phase for it to be frequent there.
    threshold : float
        Least fraction of trials in which the class is frequent for it to be
        relevant in the phase.

    Returns
    -------
    xarray.Dataset
        ``frequency`` and ``frequent`` (trial, phase, kind), ``n_frequent``,
        ``fraction_of_trials`` and ``relevant`` (phase, kind); attributes
        ``kind``, ``min_frequency``, ``threshold`` and ``n_trials``.
    """
    if dims.TRIAL not in counts.dims or dims.PHASE not in counts.dims:
        raise InputError(f"counts need 'trial' and 'phase' dims, got {counts.dims}")
    if not 0.0 <= threshold <= 1.0:
        raise InputError(f"threshold must lie in [0, 1], got {threshold}", field="threshold")
    if not 0.0 <= min_frequency <= 1.0:
        raise InputError(
            f"min_frequency must lie in [0, 1], got {min_frequency}", field="min_frequency"
        )
    freq = fds.frequencies(counts)
    kind = freq.attrs["kind"]
    frequent = (freq >= min_frequency).fillna(False) & freq.notnull()
    n_trials = counts.sizes[dims.TRIAL]
    n_frequent = frequent.sum(dims.TRIAL)
    relevant = n_frequent >= threshold * n_trials - 1e-9
    return xr.Dataset(
        {
            "frequency": freq,
            "frequent": frequent,
            "n_frequent": n_frequent,
            "fraction_of_trials": n_frequent / n_trials,
            "relevant": relevant,
        },
        attrs={
            "kind": kind,
            "min_frequency": min_frequency,
            "threshold": threshold,
            "n_trials": n_trials,
        },
    )


def relevance_table(
    features_per_trial: Mapping[str, xr.Dataset] | Sequence[xr.Dataset],
    *,
    min_frequency: float = DEFAULT_MIN_FREQUENCY,
    threshold: float = DEFAULT_THRESHOLD,
    kinds: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Tidy table of the relevance of every class in every phase.

    Parameters
    ----------
    features_per_trial : mapping of str to xarray.Dataset, or sequence of them
        Outputs of :func:`motionpatterns.features.dataset.trial_features` for the
        trials of one task.
    min_frequency, threshold : float
        See :func:`relevance`.
    kinds : sequence of {"direction", "orientation"}, optional
        Feature sets; default those present in every trial.

    Returns
    -------
    pandas.DataFrame
        Columns ``phase``, ``feature`` (class name), ``kind``,
        ``fraction_of_trials`` and ``relevant`` (bool); one row per kind, phase
        and class.
    """
    return to_table(
        relevance_by_kind(
            features_per_trial, min_frequency=min_frequency, threshold=threshold, kinds=kinds
        )
    )


def relevance_by_kind(
    features_per_trial: Mapping[str, xr.Dataset] | Sequence[xr.Dataset],
    *,
    min_frequency: float = DEFAULT_MIN_FREQUENCY,
    threshold: float = DEFAULT_THRESHOLD,
    kinds: Sequence[str] | None = None,
) -> dict[str, xr.Dataset]:
    """:func:`relevance` of each feature set of a set of trials.

    Parameters
    ----------
    features_per_trial : mapping of str to xarray.Dataset, or sequence of them
        Outputs of :func:`motionpatterns.features.dataset.trial_features`.
    min_frequency, threshold : float
        See :func:`relevance`.
    kinds : sequence of {"direction", "orientation"}, optional
        Feature sets; default those present in every trial.

    Returns
    -------
    dict of str to xarray.Dataset
        Kind to the output of :func:`relevance`.
    """
    items = fds.trial_items(features_per_trial)
    if not items:
        raise InputError("no trials given", field=dims.TRIAL)
    if kinds is None:
        kinds = [k for k in fds.KINDS if all(k in f.data_vars for _, f in items)]
    out = {}
    for kind in kinds:
        counts = fds.trials_phase_counts(dict(items), kind=fds.as_kind(kind))
        out[kind] = relevance(counts, min_frequency=min_frequency, threshold=threshold)
    return out


def to_table(relevances: Mapping[str, xr.Dataset] | xr.Dataset) -> pd.DataFrame:
    """The tidy table (columns :data:`TABLE_COLUMNS`) of :func:`relevance` outputs.

    Parameters
    ----------
    relevances : xarray.Dataset or mapping of kind to xarray.Dataset
        Outputs of :func:`relevance`.

    Returns
    -------
    pandas.DataFrame
    """
    if isinstance(relevances, xr.Dataset):
        relevances = {relevances.attrs["kind"]: relevances}
    frames = []
    for kind, rel in relevances.items():
        df = (
            rel[["fraction_of_trials", "relevant"]]
            .to_dataframe()
            .reset_index()
            .rename(columns={kind: "feature"})
        )
        df["kind"] = kind
        frames.append(df[list(TABLE_COLUMNS)])
    if not frames:
        return pd.DataFrame({c: [] for c in TABLE_COLUMNS})
    out = pd.concat(frames, ignore_index=True)
    out["relevant"] = out["relevant"].astype(bool)
    return out


def relevant_points(
    features_per_trial: Mapping[str, xr.Dataset] | Sequence[xr.Dataset],
    relevance: pd.DataFrame | xr.Dataset | Mapping[str, xr.Dataset],
) -> pd.DataFrame:
    """The feature points of the relevant classes only.

    Parameters
    ----------
    features_per_trial : mapping of str to xarray.Dataset, or sequence of them
        Outputs of :func:`motionpatterns.features.dataset.trial_features`; trial
        ids as in :func:`motionpatterns.features.dataset.trials_phase_counts`.
    relevance : pandas.DataFrame, xarray.Dataset or mapping of them
        :func:`relevance_table`, :func:`relevance` or :func:`relevance_by_kind`.

    Returns
    -------
    pandas.DataFrame
        One row per step whose class is relevant in its phase: ``trial``,
        ``step``, ``kind``, ``phase``, ``feature``, one column per axis
        (``x``, ``y``[, ``z``], the step's feature point), ``time`` (seconds) and
        ``ntime`` (fraction of the trial duration), sorted by trial, kind and step.
    """
    table = relevance if isinstance(relevance, pd.DataFrame) else to_table(relevance)
    chosen = table.loc[table["relevant"].astype(bool), ["kind", "phase", "feature"]]
    rows = []
    for trial, feat in fds.trial_items(features_per_trial):
        for kind in chosen["kind"].unique():
            if kind not in feat.data_vars:
                continue
            df = steps_frame(feat, kind, trial)
            rows.append(df.merge(chosen[chosen["kind"] == kind], on=["kind", "phase", "feature"]))
    if not rows:
        return pd.DataFrame(columns=["trial", "step", "kind", "phase", "feature", "time", "ntime"])
    out = pd.concat(rows, ignore_index=True)
    return out.sort_values(["trial", "kind", "step"], kind="stable").reset_index(drop=True)


def steps_frame(feat: xr.Dataset, kind: str, trial: str, missing: str = "") -> pd.DataFrame:
    """Every step of one trial's features as rows: trial, step, kind, phase, feature, axes, times.

    ``missing`` names the class of steps that could not be classified.
    """
    cls = fds.decode(feat[kind], missing=missing)
    if dims.PHASE in feat.data_vars:
        phase = fds.decode(feat[dims.PHASE]).values
    else:
        phase = np.full(feat.sizes[dims.STEP], fds.WHOLE_TRIAL_PHASE)
    pos = feat[fds.POINT_POSITION].transpose(dims.STEP, dims.AXIS)
    df = pd.DataFrame(
        {
            "trial": trial,
            "step": feat[dims.STEP].values,
            "kind": kind,
            "phase": phase,
            "feature": cls.values,
        }
    )
    for k, axis in enumerate(pos[dims.AXIS].values):
        df[str(axis)] = pos.values[:, k]
    df["time"] = feat[fds.POINT_TIME].values
    df["ntime"] = feat[fds.POINT_NTIME].values
    return df
