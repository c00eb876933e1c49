"""Temporal alignment of the trials of a task with dynamic time warping (tslearn).

:mod:`motionpatterns.align.core` works on NumPy ``(sz, d)`` series;
:mod:`motionpatterns.align.dataset` on trial Datasets, returning one aligned Dataset
with dims ``(trial, ntime, ...)``.
"""

from __future__ import annotations

from motionpatterns.align.core import (
    dba_reference,
    derivative_estimate,
    medoid_index,
    normalise,
    paths_to_reference,
    resample,
    unwarp,
    warp,
    warp_index,
    warp_time,
    warping_path,
)
from motionpatterns.align.dataset import (
    ALIGN_CHANNEL,
    PATH_PAIR,
    PATH_STEP,
    TRIAL_SAMPLE,
    align_trials,
    alignment_features,
    to_ntime,
    to_trial_time,
    trial_path,
)

__all__ = [
    "ALIGN_CHANNEL",
    "PATH_PAIR",
    "PATH_STEP",
    "TRIAL_SAMPLE",
    "align_trials",
    "alignment_features",
    "dba_reference",
    "derivative_estimate",
    "medoid_index",
    "normalise",
    "paths_to_reference",
    "resample",
    "to_ntime",
    "to_trial_time",
    "trial_path",
    "unwarp",
    "warp",
    "warp_index",
    "warp_time",
    "warping_path",
]
