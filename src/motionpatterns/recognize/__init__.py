"""Recognition: the task library, classification 1:N, matching 1:1, generalized curves."""

from __future__ import annotations

from motionpatterns._lazy import lazy_exports

_EXPORTS = {
    "arclength_curve": "interpolate",
    "curve_to_position_trial": "interpolate",
    "generalized_from_points": "interpolate",
    "MotionLibrary": "library",
    "MatchResult": "matching",
    "Prototype": "matching",
    "match": "matching",
    "prototype_from_trials": "matching",
    "OnlineTracker": "online",
    "TaskClassifier": "estimator",
}


# a function named like its module is imported now: importing the module later
# would otherwise shadow it on the package
from motionpatterns.recognize.classify import (  # noqa: E402
    Classification,
    beliefs_from_evidence,
    classify,
    evidence,
)

# modules imported on first use: PyMC and ArviZ take seconds to import, and
# reading a library for classification needs neither
__getattr__ = lazy_exports(__name__, _EXPORTS)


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
