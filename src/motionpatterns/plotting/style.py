"""Colours and labels shared by every figure of :mod:`motionpatterns.plotting`.

Phases are coloured by name through :func:`phase_color` (one colour per phase
name across all tasks and figures), tasks through :func:`task_color`, and the
classes of a feature vocabulary through :func:`class_colors`.
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Sequence
from typing import Any

import matplotlib as mpl
import numpy as np

#: colour of each known action phase (the grammars' phase names)
PHASE_COLORS: dict[str, str] = {
    "reach": "#1f77b4",
    "load": "#ff7f0e",
    "lift": "#2ca02c",
    "transport": "#d62728",
    "hold": "#9467bd",
    "slide": "#8c564b",
    "release": "#e377c2",
    "return": "#7f7f7f",
    "all": "#bcbd22",
}

#: colour of each known task goal
TASK_COLORS: dict[str, str] = {
    "pick_and_place": "#1f77b4",
    "pick_and_lift": "#d62728",
    "push_and_slide": "#2ca02c",
}

#: transparency of the phase shading behind time series
PHASE_ALPHA = 0.18
#: colour of feature points whose class is missing
MISSING_CLASS_COLOR = "#c8c8c8"
#: label of feature points whose class is missing
MISSING_CLASS_LABEL = "unclassified"
#: colour of the demonstrations drawn behind a generalized trajectory
DEMO_COLOR = "#9a9a9a"
#: colour of a generalized trajectory and of its credible band
MEAN_COLOR = "#08306b"
BAND_COLOR = "#9ecae1"


def _palette(name: str) -> list[str]:
    """The colours, as hex, of one of matplotlib's listed (qualitative) colormaps."""
    colors: Sequence[Any] = mpl.colormaps[name].colors  # type: ignore[attr-defined]
    return [mpl.colors.to_hex(c) for c in colors]


_TAB10 = tuple(_palette("tab10"))
_TAB10_NO_GREY = tuple(c for c in _TAB10 if c != "#7f7f7f")
_DARK2 = tuple(_palette("Dark2"))
_NUMBERED = re.compile(r"^phase_(\d+)$")


def phase_color(name: str) -> str:
    """Colour of an action phase, keyed by its name.

    Parameters
    ----------
    name : str
        Phase name: one of :data:`PHASE_COLORS`, ``phase_<k>`` (the kinematic
        fallback's names, coloured in ``tab10`` order) or any other name (a
        fixed ``Dark2`` colour derived from the name).

    Returns
    -------
    str
        Hex colour.
    """
    name = str(name)
    if name in PHASE_COLORS:
        return PHASE_COLORS[name]
    m = _NUMBERED.match(name)
    if m:
        return _TAB10[(int(m.group(1)) - 1) % len(_TAB10)]
    return _DARK2[zlib.crc32(name.encode()) % len(_DARK2)]


def phase_colors(names: Sequence[str]) -> dict[str, str]:
    """:func:`phase_color` of each name."""
    return {str(n): phase_color(n) for n in names}


def task_color(name: str, position: int = 0) -> str:
    """Colour of a task goal: :data:`TASK_COLORS`, else ``tab10`` by ``position``."""
    name = str(name)
    if name in TASK_COLORS:
        return TASK_COLORS[name]
    return _TAB10[(position + 3) % len(_TAB10)]


_DIRECTION_TOKENS = frozenset({"still", "up", "down", "left", "right", "further", "closer"})
_VERTICAL = ("up", "down")


def _mix(color: str, other: str, amount: float) -> str:
    a = np.asarray(mpl.colors.to_rgb(color))
    b = np.asarray(mpl.colors.to_rgb(other))
    return mpl.colors.to_hex((1.0 - amount) * a + amount * b)  # type: ignore[arg-type]


def _direction_colors(names: list[str]) -> dict[str, str] | None:
    """Hue by horizontal direction, lighter for ``up`` and darker for ``down``."""
    parts = [n.split("-") for n in names]
    if not all(set(p) <= _DIRECTION_TOKENS for p in parts):
        return None
    families: list[str] = []
    for p in parts:
        fam = "-".join(t for t in p if t not in _VERTICAL)
        if fam != "still" and fam not in families:
            families.append(fam)
    palette = _TAB10_NO_GREY
    if len(families) > len(palette):
        return None
    base = {f: palette[k] for k, f in enumerate(families)}
    out = {}
    for n, p in zip(names, parts, strict=True):
        fam = "-".join(t for t in p if t not in _VERTICAL)
        if n == "still":
            out[n] = "#000000"
        elif "up" in p:
            out[n] = _mix(base[fam], "#ffffff", 0.45)
        elif "down" in p:
            out[n] = _mix(base[fam], "#000000", 0.4)
        else:
            out[n] = base[fam]
    return out


def class_colors(vocabulary: Sequence[str]) -> dict[str, str]:
    """Colour of each class of a feature vocabulary.

    Direction vocabularies get one hue per horizontal direction (``left``,
    ``further-right``, ...; vertical-only moves share one), lightened for ``up``
    and darkened for ``down``; ``still`` is black. Other vocabularies take
    ``tab10`` (greys left out) in vocabulary order, or ``tab20`` and ``tab20b``
    beyond 9 classes. The missing class (:data:`MISSING_CLASS_LABEL`) is light
    grey.
    """
    names = [str(v) for v in vocabulary]
    out = _direction_colors(names)
    if out is None:
        if len(names) <= len(_TAB10_NO_GREY):
            palette = list(_TAB10_NO_GREY)
        else:
            palette = _palette("tab20") + _palette("tab20b")
            palette = [c for c in palette if c not in ("#7f7f7f", "#c7c7c7")]
        out = {n: palette[k % len(palette)] for k, n in enumerate(names)}
    out[MISSING_CLASS_LABEL] = MISSING_CLASS_COLOR
    return out


def label(name: str, units: str | None = None) -> str:
    """Axis label ``"name (units)"``, or ``name`` alone without units."""
    units = "" if units is None else str(units).strip()
    return f"{name} ({units})" if units else str(name)


def pretty(name: str) -> str:
    """A snake-case name for display: ``pick_and_place`` -> ``pick and place``."""
    return str(name).replace("_", " ")


__all__ = [
    "BAND_COLOR",
    "DEMO_COLOR",
    "MEAN_COLOR",
    "MISSING_CLASS_COLOR",
    "MISSING_CLASS_LABEL",
    "PHASE_ALPHA",
    "PHASE_COLORS",
    "TASK_COLORS",
    "class_colors",
    "label",
    "phase_color",
    "phase_colors",
    "pretty",
    "task_color",
]
