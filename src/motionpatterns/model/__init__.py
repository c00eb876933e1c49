"""Hierarchical Bayesian models of manipulation tasks (features and trajectories).

Public API: :class:`TaskLibrary` and :class:`TaskModel` (:mod:`.builder`),
:func:`feature_relevance` and :func:`plot_relevance` (:mod:`.relevance`),
:func:`save` (:mod:`.io`) and :func:`load` (:mod:`.builder`), :func:`conjugate_direction_posterior`
(:mod:`.conjugate`), :func:`diagnostics` and :class:`ConvergenceWarning`
(:mod:`.diagnostics`).
"""

from __future__ import annotations

import warnings

# arviz 0.23 announces its refactor with a FutureWarning at import
warnings.filterwarnings("ignore", category=FutureWarning, message=r"\s*ArviZ is undergoing")
warnings.filterwarnings("ignore", category=FutureWarning, module=r"arviz(\..*)?")

from motionpatterns._lazy import lazy_exports  # noqa: E402

_EXPORTS = {
    "DEFAULT_MODEL_CONFIG": "config",
    "DEFAULT_SAMPLER_CONFIG": "config",
    "NotFittedError": "builder",
    "TaskLibrary": "builder",
    "TaskModel": "builder",
    "model_quantities": "deterministics",
    "is_sampler_coordinate": "deterministics",
    "DirichletPosterior": "conjugate",
    "conjugate_direction_posterior": "conjugate",
    "load": "builder",
    "save": "io",
    "feature_relevance": "relevance",
    "occurrence_probability": "relevance",
    "plot_relevance": "relevance",
}


# a function named like its module is imported now: importing the module later
# would otherwise shadow it on the package
from motionpatterns.model.diagnostics import ConvergenceWarning, diagnostics  # noqa: E402

# modules imported on first use: PyMC and ArviZ take seconds to import, and
# reading a library for classification needs neither
__getattr__ = lazy_exports(__name__, _EXPORTS)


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
    "is_sampler_coordinate",
    "load",
    "model_quantities",
    "occurrence_probability",
    "plot_relevance",
    "save",
]
