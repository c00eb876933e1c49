"""Figures of the paper's section IV, each built from the project's xarray objects.

Every function returns a :class:`matplotlib.figure.Figure` made with the
object-oriented API (outside pyplot's figure registry); :func:`save_figure`
writes one to a PNG file atomically. Phase colours are keyed by phase name in
:mod:`motionpatterns.plotting.style`.

==================================  =====================================================
:func:`plot_trajectories_3d`        raw hand trajectories of a data set (Fig. 5)
:func:`plot_sensors_with_phases`    sensor signals over the detected phases (Fig. 6)
:func:`plot_feature_points`         feature points, all or relevant only (Figs. 7, 8)
:func:`plot_feature_selection`      all and relevant feature points side by side
:func:`plot_generalized`            generalized trajectory in 2-D views (Fig. 9)
:func:`plot_generalized_time`       generalized trajectory per axis over normalised time
:func:`plot_arclength_interpolation`  curve through the feature points (Fig. 10)
:func:`plot_relevance_forest`       occurrence probabilities and the relevance threshold
:func:`plot_beliefs`                task beliefs phase by phase (Table I)
==================================  =====================================================

Every function draws inside :func:`~motionpatterns.plotting.style.figure_style`
(one font scale for all figures) and titles its figure with the task when the
data name it.
"""

from __future__ import annotations

from motionpatterns.plotting.beliefs import plot_beliefs
from motionpatterns.plotting.feature_points import (
    plot_feature_points,
    plot_feature_selection,
    points_frame,
)
from motionpatterns.plotting.generalized import (
    band_polygons,
    plot_generalized,
    plot_generalized_time,
)
from motionpatterns.plotting.relevance import plot_relevance_forest
from motionpatterns.plotting.save import save_figure
from motionpatterns.plotting.sensors import plot_sensors_with_phases
from motionpatterns.plotting.style import figure_style, phase_color, phase_colors
from motionpatterns.plotting.trajectories import (
    plot_arclength_interpolation,
    plot_trajectories_3d,
)

__all__ = [
    "band_polygons",
    "figure_style",
    "phase_color",
    "phase_colors",
    "plot_arclength_interpolation",
    "plot_beliefs",
    "plot_feature_points",
    "plot_feature_selection",
    "plot_generalized",
    "plot_generalized_time",
    "plot_relevance_forest",
    "plot_sensors_with_phases",
    "plot_trajectories_3d",
    "points_frame",
    "save_figure",
]
