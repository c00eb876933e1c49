"""Deterministic simulator of the reference experiment (a cube moved on a table).

Raw multi-clock sessions (:func:`simulate_session`, :func:`iter_sessions`) for
the reader and the synchroniser, and merged trials on a regular grid
(:func:`simulate_trial`, :func:`simulate_dataset`) for the later stages; both
carry the true phases. See :data:`TASKS` for the tasks and their phases.
"""

from __future__ import annotations

from motionpatterns.io.truth import NO_PHASE, phase_truth_variables
from motionpatterns.simulate.core import (
    COMPUTERS,
    SimulationOptions,
    iter_sessions,
    iter_trials,
    simulate_dataset,
    simulate_session,
    simulate_sessions,
    simulate_trial,
    subject_style,
    trial_id,
    trial_plan,
)
from motionpatterns.simulate.geometry import GEOMETRY, Geometry, min_jerk
from motionpatterns.simulate.motion import SubjectStyle, TrialPlan
from motionpatterns.simulate.tasks import PHASE_NAMES, TASKS, TaskSpec, phase_code

__all__ = [
    "COMPUTERS",
    "GEOMETRY",
    "NO_PHASE",
    "PHASE_NAMES",
    "TASKS",
    "Geometry",
    "SimulationOptions",
    "SubjectStyle",
    "TaskSpec",
    "TrialPlan",
    "iter_sessions",
    "iter_trials",
    "min_jerk",
    "phase_code",
    "phase_truth_variables",
    "simulate_dataset",
    "simulate_session",
    "simulate_sessions",
    "simulate_trial",
    "subject_style",
    "trial_id",
    "trial_plan",
]
