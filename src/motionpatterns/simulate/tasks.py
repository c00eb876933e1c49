"""Declarative description of the simulated manipulation tasks and their phases."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

#: every phase name a task may use; the integer code of a phase is its index here
PHASE_NAMES: tuple[str, ...] = (
    "reach",
    "load",
    "lift",
    "transport",
    "hold",
    "slide",
    "release",
    "return",
)

#: phases during which the object is held and moves with the hand
CARRY_PHASES: tuple[str, ...] = ("lift", "transport", "hold", "slide")


def phase_code(name: str) -> int:
    """Integer code of a phase name (its index in :data:`PHASE_NAMES`)."""
    return PHASE_NAMES.index(name)


@dataclass(frozen=True)
class TaskSpec:
    """One task goal: its phase sequence and the ranges its trials are drawn from.

    Attributes
    ----------
    name : str
        Task name, a key of :data:`TASKS`.
    phases : tuple of str
        Phase sequence; the phases are contiguous and cover the trial.
    durations_s : mapping of str to (float, float)
        Range of the duration of each phase for a subject of average speed.
    lift_in : (float, float) or None
        Range of the vertical rise of the lift phase; None when nothing is lifted.
    displacement_in : (float, float)
        Range of the distance between the start and the final position of the
        object on the table.
    direction_deg : float
        Direction of that displacement in the table plane, degrees from ``+x``
        towards ``+y``.
    yaw_deg : (float, float)
        Range of the rotation of the object about the vertical axis.
    hold_lower_fraction : float
        For a ``hold`` phase, the fraction of it spent lowering the object back
        onto the table (the first part is held still).
    force_pattern : mapping of str to float or None
        Share of the holding force per tactile region; None uses the pattern of
        the grasp type.
    description : str
        One sentence.
    """

    name: str
    phases: tuple[str, ...]
    durations_s: Mapping[str, tuple[float, float]]
    lift_in: tuple[float, float] | None = None
    displacement_in: tuple[float, float] = (0.0, 0.0)
    direction_deg: float = 0.0
    yaw_deg: tuple[float, float] = (0.0, 0.0)
    hold_lower_fraction: float = 0.45
    force_pattern: Mapping[str, float] | None = None
    description: str = ""
    carry_phases: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        unknown = [p for p in self.phases if p not in PHASE_NAMES]
        if unknown:
            raise ValueError(f"task {self.name!r}: unknown phases {unknown}")
        missing = [p for p in self.phases if p not in self.durations_s]
        if missing:
            raise ValueError(f"task {self.name!r}: no duration for phases {missing}")
        if self.phases[:2] != ("reach", "load") or self.phases[-2:] != ("release", "return"):
            raise ValueError(f"task {self.name!r}: must start reach, load, end release, return")
        object.__setattr__(self, "durations_s", MappingProxyType(dict(self.durations_s)))
        carry = tuple(p for p in self.phases if p in CARRY_PHASES)
        object.__setattr__(self, "carry_phases", carry)

    @property
    def code_of(self) -> dict[str, int]:
        """Phase name to integer code (see :func:`phase_code`)."""
        return {p: phase_code(p) for p in self.phases}


_REACH = (0.8, 1.3)
_LOAD = (0.25, 0.45)
_LIFT = (0.4, 0.7)
_RELEASE = (0.3, 0.5)
_RETURN = (0.8, 1.3)

#: the simulated tasks, by name
TASKS: Mapping[str, TaskSpec] = MappingProxyType(
    {
        "pick_and_place": TaskSpec(
            name="pick_and_place",
            phases=("reach", "load", "lift", "transport", "release", "return"),
            durations_s={
                "reach": _REACH,
                "load": _LOAD,
                "lift": _LIFT,
                "transport": (1.0, 1.6),
                "release": _RELEASE,
                "return": _RETURN,
            },
            lift_in=(3.0, 5.0),
            displacement_in=(8.0, 12.0),
            direction_deg=165.0,
            yaw_deg=(-98.0, -82.0),
            description="pick the cube up and put it down about 10 in away, turned by 90 deg",
        ),
        "pick_and_lift": TaskSpec(
            name="pick_and_lift",
            phases=("reach", "load", "lift", "hold", "release", "return"),
            durations_s={
                "reach": _REACH,
                "load": _LOAD,
                "lift": _LIFT,
                "hold": (1.2, 2.0),
                "release": _RELEASE,
                "return": _RETURN,
            },
            lift_in=(6.0, 8.0),
            displacement_in=(0.0, 0.25),
            direction_deg=90.0,
            yaw_deg=(-5.0, 5.0),
            description="lift the cube straight up, hold it, lower it back where it was",
        ),
        "push_and_slide": TaskSpec(
            name="push_and_slide",
            phases=("reach", "load", "slide", "release", "return"),
            durations_s={
                "reach": _REACH,
                "load": _LOAD,
                "slide": (0.8, 1.4),
                "release": _RELEASE,
                "return": _RETURN,
            },
            lift_in=None,
            displacement_in=(5.0, 7.0),
            direction_deg=45.0,
            yaw_deg=(-12.0, 12.0),
            force_pattern={
                "thumb": 0.28,
                "index": 0.27,
                "middle": 0.22,
                "ring": 0.1,
                "little": 0.05,
                "palm": 0.08,
            },
            description="slide the cube on the table away and to the right, without lifting it",
        ),
    }
)
