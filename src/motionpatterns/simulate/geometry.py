"""Geometry of the simulated workspace and the small kinematic primitives of the simulator.

All lengths are in inches, in the frame of the magnetic tracker: the emitter sits
at the origin on the table, ``z`` points up and the table surface is ``z = 0``.
The subject is seated in front of the long edge ``y = -table_width / 2`` and
reaches towards ``+y``.

Orientations follow the Polhemus convention: azimuth, elevation and roll are
intrinsic rotations about ``z``, ``y`` and ``x`` (``R = Rz(az) @ Ry(el) @ Rx(roll)``),
mapping sensor coordinates to tracker coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import overload

import numpy as np
from scipy.spatial.transform import Rotation

CM_PER_IN = 2.54


@dataclass(frozen=True)
class Geometry:
    """Workspace of the reference experiment (inches, tracker frame).

    Attributes
    ----------
    table_length_in, table_width_in : float
        Table top, 75 cm along ``x`` and 50 cm along ``y``.
    table_height_in : float
        Height of the table top above the floor (100 cm); the tracker frame has
        its origin on the table, so this value only documents the setup.
    table_x_min_in : float
        ``x`` of the left end of the table (the emitter is near that end).
    cube_size_in : float
        Edge of the Rubik cube.
    object_start_in : tuple of float
        ``(x, y)`` of the marked start position of the cube centre, about 50 cm
        from the emitter.
    start_area_in : tuple of float
        ``(x, y, z)`` of the centre of the (unmarked) area where the hand rests
        before the trial; ``z`` is the height of the grasp centre of a hand
        resting on the table.
    start_area_halfwidth_in : float
        Half-width of the square in which the start position varies per trial.
    sensor_thickness_in : float
        Distance from a fingertip pad to its tracker sensor; the thumb-index
        distance while holding the cube is ``cube_size_in + sensor_thickness_in``.
    """

    table_length_in: float = 75.0 / CM_PER_IN
    table_width_in: float = 50.0 / CM_PER_IN
    table_height_in: float = 100.0 / CM_PER_IN
    table_x_min_in: float = -3.0
    cube_size_in: float = 2.24
    object_start_in: tuple[float, float] = (50.0 / CM_PER_IN, 0.0)
    start_area_in: tuple[float, float, float] = (16.5, -7.0, 1.5)
    start_area_halfwidth_in: float = 2.0
    sensor_thickness_in: float = 0.06

    @property
    def table_x_range_in(self) -> tuple[float, float]:
        """``(x_min, x_max)`` of the table top."""
        return (self.table_x_min_in, self.table_x_min_in + self.table_length_in)

    @property
    def table_y_range_in(self) -> tuple[float, float]:
        """``(y_min, y_max)`` of the table top (the subject sits at ``y_min``)."""
        return (-self.table_width_in / 2.0, self.table_width_in / 2.0)

    @property
    def object_rest_z_in(self) -> float:
        """Height of the centre of the cube resting on the table."""
        return self.cube_size_in / 2.0

    @property
    def grasp_aperture_in(self) -> float:
        """Thumb-index sensor distance while the cube is held."""
        return self.cube_size_in + self.sensor_thickness_in


GEOMETRY = Geometry()


@overload
def min_jerk(s: np.ndarray) -> np.ndarray: ...
@overload
def min_jerk(s: float) -> float: ...
def min_jerk(s: np.ndarray | float) -> np.ndarray | float:
    """Minimum-jerk profile ``10 s^3 - 15 s^4 + 6 s^5`` of ``s`` clipped to [0, 1]."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def rot_z(deg: float) -> Rotation:
    """Rotation of ``deg`` degrees about the vertical axis."""
    return Rotation.from_euler("z", deg, degrees=True)


def euler_to_rotation(angles_deg: np.ndarray) -> Rotation:
    """Rotation(s) from ``(..., 3)`` azimuth, elevation, roll in degrees."""
    a = np.asarray(angles_deg, dtype=float)
    return Rotation.from_euler("ZYX", a.reshape(-1, 3), degrees=True)


def rotation_to_euler(rot: Rotation) -> np.ndarray:
    """Azimuth, elevation, roll in degrees, shape ``(n, 3)``, of rotation(s) ``rot``."""
    out = rot.as_euler("ZYX", degrees=True)
    return np.atleast_2d(out)


def wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to ``[-180, 180)`` degrees."""
    return (np.asarray(a, dtype=float) + 180.0) % 360.0 - 180.0
