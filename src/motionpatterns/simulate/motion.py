"""Continuous, noiseless model of one trial: subject style, trial plan and signals.

A trial is planned in *nominal* time ``u``: the phases follow each other with
drawn durations and every signal is a chain of minimum-jerk segments between
key frames (plus a few smooth overlays). True time ``t`` is a smooth monotone
warp ``t = w(u)`` of the nominal time with ``w(0) = 0`` and ``w(T) = T``; the true
phase boundaries are the warped nominal ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from motionpatterns import dims
from motionpatterns.simulate.geometry import (
    GEOMETRY,
    Geometry,
    min_jerk,
    rot_z,
    rotation_to_euler,
)
from motionpatterns.simulate.tasks import TaskSpec

GRASPS = ("top", "side")

#: subject number -> preferred grasp; other subjects draw theirs
DEFAULT_GRASPS = {1: "top", 2: "side", 3: "top"}

#: share of the holding force per tactile region, by grasp type (precision grasps)
FORCE_PATTERNS: dict[str, dict[str, float]] = {
    "top": {
        "thumb": 0.34,
        "index": 0.25,
        "middle": 0.2,
        "ring": 0.13,
        "little": 0.05,
        "palm": 0.03,
    },
    "side": {
        "thumb": 0.3,
        "index": 0.23,
        "middle": 0.2,
        "ring": 0.14,
        "little": 0.08,
        "palm": 0.05,
    },
}


def _posture(**values: float) -> np.ndarray:
    """A glove posture vector in :data:`dims.JOINTS` order from keyword angles."""
    return np.array([values[j] for j in dims.JOINTS], dtype=float)


def _hand(
    thumb: tuple[float, float, float, float],
    fingers: tuple[float, float, float],
    little: tuple[float, float, float],
    abd: tuple[float, float, float],
    arch: float,
    wrist: tuple[float, float],
) -> np.ndarray:
    t_rot, t_mcp, t_ip, t_abd = thumb
    mcp, pip, dip = fingers
    return _posture(
        thumb_rotation=t_rot, thumb_mcp=t_mcp, thumb_ip=t_ip, thumb_index_abduction=t_abd,
        index_mcp=mcp, index_pip=pip, index_dip=dip,
        middle_mcp=mcp + 2, middle_pip=pip + 3, middle_dip=dip + 2,
        middle_index_abduction=abd[0],
        ring_mcp=mcp + 1, ring_pip=pip + 2, ring_dip=dip + 1,
        ring_middle_abduction=abd[1],
        little_mcp=little[0], little_pip=little[1], little_dip=little[2],
        little_ring_abduction=abd[2],
        palm_arch=arch, wrist_pitch=wrist[0], wrist_yaw=wrist[1],
    )  # fmt: skip


#: glove postures (degrees)
POSTURES: dict[str, np.ndarray] = {
    "rest": _hand((20, 15, 10, 25), (22, 28, 12), (28, 32, 14), (8, 8, 10), 10, (5, 0)),
    "preshape": _hand((35, 5, 5, 55), (6, 10, 5), (10, 12, 6), (15, 14, 16), 5, (15, 5)),
    "top": _hand((45, 25, 20, 40), (40, 45, 20), (45, 50, 25), (5, 5, 6), 20, (-10, 0)),
    "side": _hand((30, 30, 25, 30), (50, 55, 25), (55, 60, 30), (3, 3, 4), 25, (0, 10)),
}

#: extra flexion per unit of normalised grip force (squeeze), degrees
SQUEEZE = _hand((1, 1.5, 1.5, -1), (1.5, 1.5, 1), (1, 1, 0.5), (0, 0, 0), 1, (0, 0))

#: joints that move during in-hand manipulation (weights of the in-hand overlay)
IN_HAND = _hand(
    (1, 0.8, 0.8, 0.6), (0.7, 0.5, 0.3), (0.2, 0.2, 0.1), (0.3, 0.2, 0.1), 0.3, (0.4, 0.6)
)

#: fingertip-sensor offsets in the hand frame at zero aperture, inches; the
#: aperture adds -a/2 (thumb) or +a/2 (fingers) along the first hand axis
FINGER_OFFSETS = np.array(
    [
        [0.0, -0.75, 0.0],  # thumb
        [0.0, -0.75, 0.0],  # index
        [0.45, 0.0, 0.0],  # middle
        [0.15, 0.72, 0.0],  # ring
    ]
)
APERTURE_SIGN = np.array([-0.5, 0.5, 0.5, 0.5])
#: fixed orientation of each fingertip sensor in the hand frame (azimuth, elevation, roll)
FINGER_MOUNT_DEG = np.array(
    [[-110.0, 40.0, 0.0], [-5.0, 0.0, 0.0], [0.0, 0.0, 0.0], [5.0, 0.0, 0.0]]
)
#: fingertip pitch per inch of aperture beyond the grasp aperture, degrees
FINGER_PITCH_PER_IN = np.array([-8.0, 10.0, 10.0, 10.0])


@dataclass(frozen=True)
class SubjectStyle:
    """The personal style of one subject, shared by all their trials.

    Attributes
    ----------
    subject : int
        Subject number (1-based).
    speed : float
        Duration scale of every phase (0.8 fast to 1.25 slow).
    curvature_in : float
        Signed lateral bulge of the reach and transport paths.
    arc_in : float
        Vertical arc of the reach.
    grasp : str
        Preferred grasp, ``"top"`` or ``"side"``.
    start_offset_in : numpy.ndarray
        ``(x, y)`` offset of the subject's start area from the nominal one.
    yaw_bias_deg : float
        Bias of the hand yaw at the grasp.
    force_scale : float
        Scale of the holding force.
    peak_aperture_in : float
        Maximum thumb-index aperture of the preshape.
    hand_scale : float
        Scale of the finger spread.
    glove_offset_deg : numpy.ndarray
        Per-joint offset of the glove (calibration and anatomy).
    """

    subject: int
    speed: float
    curvature_in: float
    arc_in: float
    grasp: str
    start_offset_in: np.ndarray
    yaw_bias_deg: float
    force_scale: float
    peak_aperture_in: float
    hand_scale: float
    glove_offset_deg: np.ndarray


def draw_subject_style(subject: int, rng: np.random.Generator) -> SubjectStyle:
    """Draw the style of ``subject`` from ``rng``."""
    speed = float(rng.uniform(0.8, 1.25))
    curvature = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.6, 2.5))
    grasp_draw = str(rng.choice(GRASPS))
    grasp = DEFAULT_GRASPS.get(subject, grasp_draw)
    return SubjectStyle(
        subject=subject,
        speed=speed,
        curvature_in=curvature,
        arc_in=float(rng.uniform(1.5, 3.0) if grasp == "top" else rng.uniform(0.8, 1.6)),
        grasp=grasp,
        start_offset_in=rng.normal(0.0, 1.0, 2),
        yaw_bias_deg=float(rng.normal(0.0, 5.0)),
        force_scale=float(rng.uniform(0.8, 1.2)),
        peak_aperture_in=float(rng.uniform(4.0, 5.0)),
        hand_scale=float(rng.uniform(0.92, 1.08)),
        glove_offset_deg=rng.normal(0.0, 3.0, len(dims.JOINTS)),
    )


@dataclass(frozen=True)
class _Keys:
    """Minimum-jerk key frames: ``values[k]`` at ``knots[k]`` (values ``(K, ...)``).

    ``bulge[k]`` (same trailing shape) is added with the profile ``4 m (1 - m)``
    over the interval from ``knots[k]`` to ``knots[k + 1]``.
    """

    knots: np.ndarray
    values: np.ndarray
    bulge: np.ndarray | None = None

    def __call__(self, u: np.ndarray) -> np.ndarray:
        k = self.knots
        idx = np.clip(np.searchsorted(k, u, side="right") - 1, 0, len(k) - 2)
        span = k[idx + 1] - k[idx]
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(span > 0, (u - k[idx]) / np.where(span > 0, span, 1.0), 1.0)
        m = min_jerk(s)
        shape = (-1,) + (1,) * (self.values.ndim - 1)
        m_ = m.reshape(shape)
        out = self.values[idx] + (self.values[idx + 1] - self.values[idx]) * m_
        if self.bulge is not None:
            out = out + self.bulge[idx] * (4.0 * m_ * (1.0 - m_))
        return out


@dataclass(frozen=True)
class _RotKeys:
    """Key-frame orientations joined by minimum-jerk slerp."""

    knots: np.ndarray
    rots: Rotation

    def __call__(self, u: np.ndarray) -> Rotation:
        k = self.knots
        idx = np.clip(np.searchsorted(k, u, side="right") - 1, 0, len(k) - 2)
        span = k[idx + 1] - k[idx]
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(span > 0, (u - k[idx]) / np.where(span > 0, span, 1.0), 1.0)
        rel = (self.rots[:-1].inv() * self.rots[1:]).as_rotvec()
        return self.rots[idx] * Rotation.from_rotvec(rel[idx] * min_jerk(s)[:, None])


@dataclass(frozen=True)
class _Wave:
    """Windowed sinusoid ``amp * sin(2 pi f (u - u0) + phi) * sin^2(pi s)`` on [u0, u1]."""

    u0: float
    u1: float
    amp: np.ndarray
    freq_hz: float
    phase: float

    def __call__(self, u: np.ndarray) -> np.ndarray:
        s = np.clip((u - self.u0) / (self.u1 - self.u0), 0.0, 1.0)
        w = np.sin(np.pi * s) ** 2 * np.sin(2 * np.pi * self.freq_hz * (u - self.u0) + self.phase)
        return w.reshape((-1,) + (1,) * np.ndim(self.amp)) * self.amp


@dataclass(frozen=True)
class _Bump:
    """Smooth non-negative bump ``amp * sin^2(pi s)`` on [u0, u1]."""

    u0: float
    u1: float
    amp: np.ndarray

    def __call__(self, u: np.ndarray) -> np.ndarray:
        s = np.clip((u - self.u0) / (self.u1 - self.u0), 0.0, 1.0)
        return (np.sin(np.pi * s) ** 2).reshape((-1,) + (1,) * np.ndim(self.amp)) * self.amp


@dataclass
class TrialPlan:
    """Everything that defines the continuous signals of one trial.

    Attributes
    ----------
    task : TaskSpec
        The task.
    style : SubjectStyle
        The subject's style.
    grasp : str
        Grasp type of the trial.
    duration_s : float
        Trial duration ``T`` (true and nominal).
    boundaries_nominal : numpy.ndarray
        Nominal phase boundaries, ``len(phases) + 1`` values from 0 to ``T``.
    warp : tuple of float
        Coefficients ``(a1, a2)`` of ``w(u) = u + a1 T/pi sin(pi u/T) + a2 T/(2 pi) sin(2 pi u/T)``.
    """

    task: TaskSpec
    style: SubjectStyle
    grasp: str
    duration_s: float
    boundaries_nominal: np.ndarray
    warp: tuple[float, float]
    hand_xy: _Keys = field(repr=False)
    hand_z: _Keys = field(repr=False)
    hand_rot: _RotKeys = field(repr=False)
    hand_sway: list[_Wave] = field(repr=False)
    aperture: _Keys = field(repr=False)
    glove: _Keys = field(repr=False)
    glove_waves: list[_Wave] = field(repr=False)
    force: _Keys = field(repr=False)
    force_bumps: list[_Bump | _Wave] = field(repr=False)
    force_hold: np.ndarray = field(repr=False)
    object_start: np.ndarray = field(repr=False)
    object_rot0: Rotation = field(repr=False)
    carry_nominal: tuple[float, float] = (0.0, 0.0)
    grasp_aperture_in: float = GEOMETRY.grasp_aperture_in
    finger_offsets: np.ndarray = field(repr=False, default_factory=lambda: FINGER_OFFSETS)

    # -- time ---------------------------------------------------------------
    def warp_time(self, u: np.ndarray) -> np.ndarray:
        """True time of nominal times ``u``."""
        T = self.duration_s
        a1, a2 = self.warp
        u = np.asarray(u, dtype=float)
        return (
            u
            + a1 * T / np.pi * np.sin(np.pi * u / T)
            + a2 * T / (2 * np.pi) * np.sin(2 * np.pi * u / T)
        )

    def unwarp_time(self, t: np.ndarray) -> np.ndarray:
        """Nominal time of true times ``t`` (clipped to the trial)."""
        ug = np.linspace(0.0, self.duration_s, 4001)
        return np.interp(np.asarray(t, dtype=float), self.warp_time(ug), ug)

    @property
    def boundaries(self) -> np.ndarray:
        """True phase boundaries, seconds."""
        b = self.warp_time(self.boundaries_nominal)
        b[0], b[-1] = 0.0, self.duration_s
        return b

    def phases_true(self) -> list[dict[str, float | str]]:
        """``[{"name", "start", "end"}, ...]`` in true time."""
        b = self.boundaries
        return [
            {"name": p, "start": float(b[i]), "end": float(b[i + 1])}
            for i, p in enumerate(self.task.phases)
        ]

    # -- signals --------------------------------------------------------------
    def _hand(self, u: np.ndarray) -> tuple[np.ndarray, Rotation]:
        pos = np.empty((u.size, 3))
        pos[:, :2] = self.hand_xy(u)
        pos[:, 2] = self.hand_z(u)
        for w in self.hand_sway:
            pos += w(u)
        return pos, self.hand_rot(u)

    def evaluate(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Noiseless signals at true times ``t`` (seconds from the trial start).

        Returns
        -------
        dict of str to numpy.ndarray
            Keyed by the trial variable names: ``finger_position`` (n, 4, 3),
            ``finger_orientation`` (n, 4, 3), ``object_position`` (n, 3),
            ``object_orientation`` (n, 3), ``tactile_force`` (n, 6) and
            ``glove_flexure`` (n, 22).
        """
        u = self.unwarp_time(np.atleast_1d(np.asarray(t, dtype=float)))
        n = u.size
        pos, rot = self._hand(u)
        aperture = self.aperture(u)

        # fingertips: hand centre + rotated offsets, orientation = hand * mount * pitch
        off = np.broadcast_to(self.finger_offsets, (n, 4, 3)).copy()
        off[:, :, 0] += aperture[:, None] * APERTURE_SIGN[None, :]
        fpos = pos[:, None, :] + np.stack([rot.apply(off[:, i, :]) for i in range(4)], axis=1)
        extra = aperture - self.grasp_aperture_in
        fori = np.empty((n, 4, 3))
        for i in range(4):
            mount = Rotation.from_euler("ZYX", FINGER_MOUNT_DEG[i], degrees=True)
            pitch = Rotation.from_euler(
                "y", (FINGER_PITCH_PER_IN[i] * extra)[:, None], degrees=True
            )
            fori[:, i, :] = rotation_to_euler(rot * mount * pitch)

        # object: static, then rigid with the hand while carried, then static
        u_lo, u_hi = self.carry_nominal
        uc = np.clip(u, u_lo, u_hi)
        cpos, crot = self._hand(uc)
        lo_pos, lo_rot = self._hand(np.array([u_lo]))
        rel = crot * lo_rot.inv()
        opos = cpos + rel.apply(self.object_start - lo_pos[0])
        orot = rel * self.object_rot0
        oori = rotation_to_euler(orot)

        # tactile force
        force = self.force(u)
        for b in self.force_bumps:
            force = force + b(u)
        force = np.maximum(force, 0.0)

        # glove
        glove = self.glove(u)
        grip = force.sum(axis=1) / max(float(self.force_hold.sum()), 1e-9)
        glove = glove + grip[:, None] * SQUEEZE[None, :]
        for w in self.glove_waves:
            glove = glove + w(u)

        return {
            dims.FINGER_POSITION: fpos,
            dims.FINGER_ORIENTATION: fori,
            dims.OBJECT_POSITION: opos,
            dims.OBJECT_ORIENTATION: oori,
            dims.TACTILE_FORCE: force,
            dims.GLOVE_FLEXURE: glove,
        }


def _perp(d: np.ndarray) -> np.ndarray:
    """Unit vector in the table plane to the left of the horizontal direction ``d``."""
    v = np.array([-d[1], d[0]])
    nrm = np.linalg.norm(v)
    return v / nrm if nrm > 1e-9 else np.array([1.0, 0.0])


def _grasp_rotation(grasp: str, yaw_deg: float) -> Rotation:
    """Hand orientation at the grasp: finger plane horizontal (top) or vertical (side)."""
    r = rot_z(yaw_deg)
    if grasp == "side":
        r = r * Rotation.from_euler("x", -90.0, degrees=True)
    return r


def build_plan(
    task: TaskSpec,
    style: SubjectStyle,
    rng: np.random.Generator,
    *,
    geometry: Geometry = GEOMETRY,
    warp: bool = True,
) -> TrialPlan:
    """Draw one trial of ``task`` by a subject of ``style``.

    Parameters
    ----------
    task : TaskSpec
        The task.
    style : SubjectStyle
        The subject's style.
    rng : numpy.random.Generator
        Source of the trial-to-trial variation.
    geometry : Geometry
        Workspace.
    warp : bool
        Apply a non-linear time warp; without it true and nominal time coincide.
    """
    g = geometry
    phases = task.phases
    dur = np.array([rng.uniform(*task.durations_s[p]) * style.speed for p in phases])
    # rest before the movement onset and after the hand is back, within reach and return
    onset = rng.uniform(0.1, 0.25)
    tail = rng.uniform(0.15, 0.4)
    dur[0] += onset
    dur[-1] += tail
    B = np.concatenate([[0.0], np.cumsum(dur)])
    T = float(B[-1])
    a = tuple(float(x) for x in rng.uniform(-0.15, 0.15, 2)) if warp else (0.0, 0.0)
    i_carry0 = 2  # first carry phase
    i_release = phases.index("release")
    u_contact, u_liftoff = B[1], B[2]
    u_setdown, u_letgo = B[i_release], B[i_release + 1]
    u_onset = onset
    u_still = T - tail

    # -- poses ------------------------------------------------------------------
    z_obj = g.object_rest_z_in
    obj0 = np.array(
        [
            g.object_start_in[0] + rng.normal(0, 0.08),
            g.object_start_in[1] + rng.normal(0, 0.08),
            z_obj,
        ]
    )
    yaw_obj0 = float(rng.normal(0.0, 3.0))
    centre = np.asarray(g.start_area_in, dtype=float)
    start = centre.copy()
    start[:2] += style.start_offset_in + rng.uniform(-1, 1, 2) * g.start_area_halfwidth_in
    start[2] += rng.uniform(-0.2, 0.2)
    end = start.copy()
    end[:2] += rng.normal(0.0, 0.6, 2)
    end[2] = centre[2] + rng.uniform(-0.2, 0.2)

    grasp_z = 0.25 if style.grasp == "top" else 0.0
    p_contact = obj0 + np.array(
        [rng.normal(0, 0.08), rng.normal(0, 0.08), grasp_z + rng.normal(0, 0.04)]
    )
    p_liftoff = p_contact + rng.normal(0.0, 0.02, 3)
    d_obj = obj0 - p_liftoff  # object centre relative to the hand at lift-off

    yaw_grasp = 90.0 + style.yaw_bias_deg + rng.normal(0.0, 3.0)
    r_grasp = _grasp_rotation(style.grasp, yaw_grasp)
    roll_rest = -20.0 if style.grasp == "top" else -45.0
    r_rest0 = rot_z(75.0 + rng.normal(0, 5)) * Rotation.from_euler(
        "x", roll_rest + rng.normal(0, 5), degrees=True
    )
    r_rest1 = rot_z(75.0 + rng.normal(0, 5)) * Rotation.from_euler(
        "x", roll_rest + rng.normal(0, 5), degrees=True
    )

    # object goal
    dist = rng.uniform(*task.displacement_in)
    direction = np.deg2rad(task.direction_deg + rng.normal(0.0, 4.0))
    goal = obj0 + dist * np.array([np.cos(direction), np.sin(direction), 0.0])
    yaw = float(rng.uniform(*task.yaw_deg))
    r_yaw = rot_z(yaw)
    p_set = goal - r_yaw.apply(d_obj)

    away = np.array([rng.normal(0, 0.05), -rng.uniform(0.15, 0.3), rng.uniform(0.15, 0.35)])
    p_release = p_set + away

    curv = style.curvature_in
    reach_bulge = curv * rng.uniform(0.7, 1.3) * _perp(p_contact[:2] - start[:2])
    return_bulge = -curv * rng.uniform(0.4, 0.9) * _perp(end[:2] - p_release[:2])

    # -- key frames of the hand path -------------------------------------------
    xy_k: list[float] = [0.0, u_onset, u_contact, u_liftoff]
    xy_v: list[np.ndarray] = [start[:2], start[:2], p_contact[:2], p_liftoff[:2]]
    xy_b: list[np.ndarray] = [np.zeros(2), reach_bulge, np.zeros(2)]
    z_k: list[float] = [0.0, u_onset, u_contact, u_liftoff]
    z_v: list[float] = [start[2], start[2], p_contact[2], p_liftoff[2]]
    z_b: list[float] = [0.0, style.arc_in * rng.uniform(0.8, 1.2), 0.0]
    rot_k: list[float] = [0.0, u_onset, u_contact]
    rot_v: list[Rotation] = [r_rest0, r_rest0, r_grasp]
    sway: list[_Wave] = []
    glove_waves: list[_Wave] = []

    carry = phases[i_carry0:i_release]
    p_prev = p_liftoff
    u_prev = u_liftoff
    for j, ph in enumerate(carry):
        u_end = B[i_carry0 + j + 1]
        if ph == "lift":
            assert task.lift_in is not None
            p_next = p_prev + np.array(
                [rng.normal(0, 0.1), rng.normal(0, 0.1), rng.uniform(*task.lift_in)]
            )
            xy_k.append(u_end)
            xy_v.append(p_next[:2])
            xy_b.append(np.zeros(2))
            z_k.append(u_end)
            z_v.append(p_next[2])
            z_b.append(0.0)
        elif ph == "transport":
            p_next = p_set
            bulge = curv * rng.uniform(0.8, 1.5) * _perp(p_next[:2] - p_prev[:2])
            xy_k.append(u_end)
            xy_v.append(p_next[:2])
            xy_b.append(bulge)
            u_desc = u_prev + rng.uniform(0.3, 0.45) * (u_end - u_prev)
            z_k += [u_desc, u_end]
            z_v += [p_prev[2] + rng.uniform(0.0, 0.5), p_next[2]]
            z_b += [0.0, 0.0]
            rot_k += [u_prev, u_end]
            rot_v += [r_grasp, r_yaw * r_grasp]
            glove_waves.append(
                _Wave(
                    u_prev, u_end, 2.5 * IN_HAND, rng.uniform(0.8, 1.5), rng.uniform(0, 2 * np.pi)
                )
            )
        elif ph == "hold":
            p_next = p_set
            u_low = u_end - task.hold_lower_fraction * (u_end - u_prev)
            xy_k += [u_low, u_end]
            xy_v += [p_prev[:2], p_next[:2]]
            xy_b += [np.zeros(2), np.zeros(2)]
            z_k += [u_low, u_end]
            z_v += [p_prev[2], p_next[2]]
            z_b += [0.0, 0.0]
            rot_k += [u_low, u_end]
            rot_v += [r_grasp, r_yaw * r_grasp]
            sway.append(
                _Wave(
                    u_prev,
                    u_low,
                    rng.normal(0, 0.06, 3),
                    rng.uniform(0.7, 1.4),
                    rng.uniform(0, 2 * np.pi),
                )
            )
            glove_waves.append(
                _Wave(
                    u_prev, u_end, 1.0 * IN_HAND, rng.uniform(0.5, 1.2), rng.uniform(0, 2 * np.pi)
                )
            )
        elif ph == "slide":
            p_next = p_set
            bulge = 0.3 * curv * rng.uniform(0.5, 1.0) * _perp(p_next[:2] - p_prev[:2])
            xy_k.append(u_end)
            xy_v.append(p_next[:2])
            xy_b.append(bulge)
            z_k.append(u_end)
            z_v.append(p_next[2])
            z_b.append(0.0)
            rot_k += [u_prev, u_end]
            rot_v += [r_grasp, r_yaw * r_grasp]
            glove_waves.append(
                _Wave(
                    u_prev, u_end, 1.0 * IN_HAND, rng.uniform(0.5, 1.2), rng.uniform(0, 2 * np.pi)
                )
            )
        else:  # pragma: no cover - TaskSpec validates the phases
            raise ValueError(ph)
        p_prev, u_prev = p_next, u_end

    xy_k += [u_letgo, u_still, T]
    xy_v += [p_release[:2], end[:2], end[:2]]
    xy_b += [np.zeros(2), return_bulge, np.zeros(2)]
    z_k += [u_letgo, u_still, T]
    z_v += [p_release[2], end[2], end[2]]
    z_b += [0.0, rng.uniform(0.5, 1.5), 0.0]
    r_final = rot_v[-1]
    rot_k += [u_letgo, u_still, T]
    rot_v += [r_final, r_rest1, r_rest1]

    # -- aperture, glove, force ---------------------------------------------------
    a_grasp = g.grasp_aperture_in
    a_rest = rng.uniform(2.6, 3.1)
    a_peak = float(np.clip(style.peak_aperture_in + rng.normal(0, 0.15), 3.9, 5.2))
    a_open = a_grasp + rng.uniform(0.6, 1.1)
    u_peak = u_onset + rng.uniform(0.6, 0.72) * (u_contact - u_onset)
    ap_k = np.array([0.0, u_onset, u_peak, u_contact, u_setdown, u_letgo, u_still, T])
    aperture = _Keys(
        ap_k, np.array([a_rest, a_rest, a_peak, a_grasp, a_grasp, a_open, a_rest, a_rest])
    )
    off = style.glove_offset_deg + rng.normal(0, 1.2, len(dims.JOINTS))
    rest = POSTURES["rest"] + off
    pre = POSTURES["preshape"] + off + rng.normal(0, 1.5, len(dims.JOINTS))
    grip = POSTURES[style.grasp] + off + rng.normal(0, 1.0, len(dims.JOINTS))
    opened = grip + 0.6 * (pre - grip)
    rest1 = rest + rng.normal(0, 1.0, len(dims.JOINTS))
    glove = _Keys(ap_k, np.stack([rest, rest, pre, grip, grip, opened, rest1, rest1]))

    pattern = task.force_pattern or FORCE_PATTERNS[style.grasp]
    share = np.array([pattern[r] for r in dims.REGIONS])
    share = share * rng.uniform(0.9, 1.1, share.size)
    share = share / share.sum()
    total = rng.uniform(4.5, 7.5) * style.force_scale
    f_hold = total * share
    zero = np.zeros_like(f_hold)
    force = _Keys(
        np.array([0.0, u_contact, u_liftoff, u_setdown, u_letgo, T]),
        np.stack([zero, zero, f_hold, f_hold, zero, zero]),
    )
    u_c1 = B[i_carry0 + 1]
    bumps: list[_Bump | _Wave] = [
        _Bump(u_liftoff, u_liftoff + 0.5 * (u_c1 - u_liftoff), rng.uniform(0.15, 0.3) * f_hold),
        _Wave(
            u_liftoff,
            u_setdown,
            rng.uniform(0.02, 0.05) * f_hold,
            rng.uniform(1.0, 2.5),
            rng.uniform(0, 2 * np.pi),
        ),
    ]

    offsets = FINGER_OFFSETS.copy()
    offsets[:, 1] *= style.hand_scale

    return TrialPlan(
        task=task,
        style=style,
        grasp=style.grasp,
        duration_s=T,
        boundaries_nominal=B,
        warp=(a[0], a[1]),
        hand_xy=_Keys(np.array(xy_k), np.stack(xy_v), np.stack([*xy_b, np.zeros(2)])),
        hand_z=_Keys(np.array(z_k), np.array(z_v), np.array([*z_b, 0.0])),
        hand_rot=_RotKeys(np.array(rot_k), Rotation.concatenate(rot_v)),
        hand_sway=sway,
        aperture=aperture,
        glove=glove,
        glove_waves=glove_waves,
        force=force,
        force_bumps=bumps,
        force_hold=f_hold,
        object_start=obj0,
        object_rot0=rot_z(yaw_obj0),
        carry_nominal=(float(u_liftoff), float(u_setdown)),
        grasp_aperture_in=a_grasp,
        finger_offsets=offsets,
    )
