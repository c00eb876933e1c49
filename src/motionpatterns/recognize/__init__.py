"""Recognition: the task library, classification 1:N, matching 1:1, generalized curves."""

from __future__ import annotations

from motionpatterns.recognize.classify import (
    Classification,
    TaskClassifier,
    beliefs_from_evidence,
    classify,
    evidence,
)
from motionpatterns.recognize.interpolate import (
    arclength_curve,
    curve_to_position_trial,
    generalized_from_points,
)
from motionpatterns.recognize.library import MotionLibrary
from motionpatterns.recognize.matching import MatchResult, Prototype, match, prototype_from_trials
from motionpatterns.recognize.online import OnlineTracker

__all__ = [
    "Classification",
    "MatchResult",
    "MotionLibrary",
    "OnlineTracker",
    "Prototype",
    "TaskClassifier",
    "arclength_curve",
    "beliefs_from_evidence",
    "classify",
    "curve_to_position_trial",
    "evidence",
    "generalized_from_points",
    "match",
    "prototype_from_trials",
]
