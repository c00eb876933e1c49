"""Discrete features of trajectories: movement directions and hand orientation.

:mod:`~motionpatterns.features.core` works on NumPy arrays (Cartesian axis last),
:mod:`~motionpatterns.features.dataset` on trial Datasets by dimension name, and
:mod:`~motionpatterns.features.relevance` selects the relevant classes of a task.
"""

from __future__ import annotations

from motionpatterns.features.core import (
    DIRECTIONS,
    DIRECTIONS_2D,
    MISSING,
    ORIENTATIONS,
    decode_direction,
    direction_vocabulary,
    encode_direction,
    orientation_codes,
    path_directions,
    resample_arclength,
)
from motionpatterns.features.dataset import (
    frequencies,
    phase_counts,
    trial_features,
    trials_phase_counts,
)
from motionpatterns.features.relevance import (
    relevance,
    relevance_by_kind,
    relevance_table,
    relevant_points,
)

__all__ = [
    "DIRECTIONS",
    "DIRECTIONS_2D",
    "MISSING",
    "ORIENTATIONS",
    "decode_direction",
    "direction_vocabulary",
    "encode_direction",
    "frequencies",
    "orientation_codes",
    "path_directions",
    "phase_counts",
    "relevance",
    "relevance_by_kind",
    "relevance_table",
    "relevant_points",
    "resample_arclength",
    "trial_features",
    "trials_phase_counts",
]
