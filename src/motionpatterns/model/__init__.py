"""Hierarchical Bayesian models of manipulation tasks (features and trajectories).

Public API: :class:`TaskLibrary` and :class:`TaskModel` (:mod:`.builder`),
:func:`feature_relevance` and :func:`plot_relevance` (:mod:`.relevance`),
:func:`save` and :func:`load` (:mod:`.io`), :func:`conjugate_direction_posterior`
(:mod:`.conjugate`), :func:`diagnostics` and :class:`ConvergenceWarning`
(:mod:`.diagnostics`).
"""

from __future__ import annotations

import warnings

# arviz 0.23 announces its refactor with a FutureWarning at import
warnings.filterwarnings("ignore", category=FutureWarning, message=r"\s*ArviZ is undergoing")
warnings.filterwarnings("ignore", category=FutureWarning, module=r"arviz(\..*)?")

from motionpatterns.model.builder import (  # noqa: E402
    DEFAULT_MODEL_CONFIG,
    DEFAULT_SAMPLER_CONFIG,
    NotFittedError,
    TaskLibrary,
    TaskModel,
)
from motionpatterns.model.conjugate import (  # noqa: E402
    DirichletPosterior,
    conjugate_direction_posterior,
)
from motionpatterns.model.diagnostics import ConvergenceWarning, diagnostics  # noqa: E402
from motionpatterns.model.io import load, save  # noqa: E402
from motionpatterns.model.relevance import (  # noqa: E402
    feature_relevance,
    occurrence_probability,
    plot_relevance,
)

__all__ = [
    "DEFAULT_MODEL_CONFIG",
    "DEFAULT_SAMPLER_CONFIG",
    "ConvergenceWarning",
    "DirichletPosterior",
    "NotFittedError",
    "TaskLibrary",
    "TaskModel",
    "conjugate_direction_posterior",
    "diagnostics",
    "feature_relevance",
    "load",
    "occurrence_probability",
    "plot_relevance",
    "save",
]
