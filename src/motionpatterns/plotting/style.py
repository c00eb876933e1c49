"""Colours and labels shared by every figure of :mod:`motionpatterns.plotting`.

Phases are coloured by name through :func:`phase_color` (one colour per phase
name across all tasks and figures), tasks through :func:`task_color`, and the
classes of a feature vocabulary through :func:`class_colors`. Every figure
function draws inside :func:`figure_style` (the :func:`styled` decorator), one
set of :data:`FIGURE_RC` parameters, so that all figures share a font scale.
"""

from __future__ import annotations

import functools
import re
import zlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, ParamSpec, TypeVar, cast

import matplotlib as mpl
import numpy as np
from matplotlib.colors import ListedColormap

#: font sizes (points) shared by every figure: titles, axis labels, ticks, legends
FONT_SIZES: dict[str, float] = {"title": 11.0, "label": 10.0, "tick": 9.0, "legend": 9.0}

#: the matplotlib parameters every figure of :mod:`motionpatterns.plotting` is drawn with
FIGURE_RC: dict[str, object] = {
    "font.size": FONT_SIZES["label"],
    "axes.titlesize": FONT_SIZES["title"],
    "figure.titlesize": FONT_SIZES["title"],
    "axes.labelsize": FONT_SIZES["label"],
    "xtick.labelsize": FONT_SIZES["tick"],
    "ytick.labelsize": FONT_SIZES["tick"],
    "legend.fontsize": FONT_SIZES["legend"],
    "legend.title_fontsize": FONT_SIZES["legend"],
    "figure.labelsize": FONT_SIZES["label"],
    "axes.titleweight": "normal",
    "figure.titleweight": "normal",
    "lines.linewidth": 1.3,
    "lines.markersize": 5.0,
    "legend.frameon": True,
    "legend.framealpha": 0.9,
    "savefig.facecolor": "white",
}

_P = ParamSpec("_P")
_R = TypeVar("_R")


@contextmanager
def figure_style() -> Iterator[None]:
    """The :data:`FIGURE_RC` parameters, for the duration of a ``with`` block."""
    with mpl.rc_context(cast(Any, FIGURE_RC)):
        yield


def styled(func: Callable[_P, _R]) -> Callable[_P, _R]:
    """Decorator: call ``func`` (a figure function) inside :func:`figure_style`."""

    @functools.wraps(func)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with figure_style():
            return func(*args, **kwargs)

    return wrapper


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


def listed_colors(name: str) -> tuple[str, ...]:
    """The colours of one of matplotlib's listed (qualitative) colormaps, as hex strings."""
    cmap = cast(ListedColormap, mpl.colormaps[name])
    colors = cast(Sequence[Any], cmap.colors)
    return tuple(mpl.colors.to_hex(tuple(c)) for c in colors)


_TAB10 = listed_colors("tab10")
_TAB10_NO_GREY = tuple(c for c in _TAB10 if c != "#7f7f7f")
_DARK2 = listed_colors("Dark2")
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
    r, g, bl = (1.0 - amount) * a + amount * b
    return mpl.colors.to_hex((float(r), float(g), float(bl)))


def _direction_families(names: list[str]) -> tuple[list[list[str]], list[str]] | None:
    """Each direction class's tokens and the horizontal families in order of appearance.

    None when the names are not direction classes, or have more families than
    :data:`_TAB10_NO_GREY` has hues.
    """
    parts = [n.split("-") for n in names]
    if not all(set(p) <= _DIRECTION_TOKENS for p in parts):
        return None
    families: list[str] = []
    for p in parts:
        fam = "-".join(t for t in p if t not in _VERTICAL)
        if fam != "still" and fam not in families:
            families.append(fam)
    if len(families) > len(_TAB10_NO_GREY):
        return None
    return parts, families


def _direction_colors(names: list[str]) -> dict[str, str] | None:
    """Hue by horizontal direction, lighter for ``up`` and darker for ``down``."""
    found = _direction_families(names)
    if found is None:
        return None
    parts, families = found
    palette = _TAB10_NO_GREY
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
            palette = [*listed_colors("tab20"), *listed_colors("tab20b")]
            palette = [c for c in palette if c not in ("#7f7f7f", "#c7c7c7")]
        out = {n: palette[k % len(palette)] for k, n in enumerate(names)}
    out[MISSING_CLASS_LABEL] = MISSING_CLASS_COLOR
    return out


@dataclass(frozen=True)
class ClassStyle:
    """How the points of one feature class are drawn, and under which legend entries.

    ``group`` names the legend entry of the colour (several classes may share
    it); ``shape`` the legend entry of the marker, or None where the marker
    carries no meaning.
    """

    color: str
    marker: str
    group: str
    shape: str | None = None


#: classes given a colour of their own before the rarest are grouped as "other"
MAX_CLASS_COLORS = len(_TAB10_NO_GREY) - 1
#: colour of the rare classes grouped together
OTHER_CLASS_COLOR = "#8c8c8c"
#: markers of the vertical part of a direction class, and their legend entries
VERTICAL_MARKERS: dict[str, tuple[str, str]] = {
    "": ("o", "level"),
    "up": ("^", "up"),
    "down": ("v", "down"),
}


def _direction_styles(names: list[str]) -> dict[str, ClassStyle] | None:
    """Hue by horizontal direction, marker by vertical direction; None if not directions."""
    found = _direction_families(names)
    if found is None:
        return None
    parts, families = found
    out = {}
    for n, p in zip(names, parts, strict=True):
        if n == "still":
            out[n] = ClassStyle("#000000", "o", "still")
            continue
        fam = "-".join(t for t in p if t not in _VERTICAL)
        vertical = next((t for t in p if t in _VERTICAL), "")
        marker, shape = VERTICAL_MARKERS[vertical]
        color = _TAB10_NO_GREY[families.index(fam)]
        out[n] = ClassStyle(color, marker, fam or "vertical only", shape)
    return out


def class_styles(
    vocabulary: Sequence[str], counts: dict[str, int] | None = None
) -> dict[str, ClassStyle]:
    """Colour, marker and legend entries of each class of a feature vocabulary.

    Direction vocabularies (``further-up-left``, ...) get one qualitative hue per
    horizontal direction (vertical-only moves share one, ``still`` is black) and
    a marker per vertical direction (circle level, triangle up or down), so the
    legend has one entry per hue and one per marker instead of one per class.
    Other vocabularies take ``tab10`` (greys left out) in vocabulary order; with
    more classes than :data:`MAX_CLASS_COLORS`, only the most frequent in
    ``counts`` keep a colour and the rest are grouped as one grey "other"
    entry. The missing class (:data:`MISSING_CLASS_LABEL`) is light grey.
    """
    names = [str(v) for v in vocabulary]
    out = _direction_styles(names)
    if out is None:
        if len(names) <= len(_TAB10_NO_GREY):
            kept = names
        else:
            counts = counts or {}
            ranked = sorted(names, key=lambda n: (-counts.get(n, 0), names.index(n)))
            kept = [n for n in names if n in ranked[:MAX_CLASS_COLORS]]
        rest = len(names) - len(kept)
        out = {}
        for n in names:
            if n in kept:
                out[n] = ClassStyle(_TAB10_NO_GREY[kept.index(n)], "o", n)
            else:
                out[n] = ClassStyle(OTHER_CLASS_COLOR, "o", f"other ({rest} classes)")
    out[MISSING_CLASS_LABEL] = ClassStyle(MISSING_CLASS_COLOR, "o", MISSING_CLASS_LABEL)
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
    "FIGURE_RC",
    "FONT_SIZES",
    "MAX_CLASS_COLORS",
    "MEAN_COLOR",
    "MISSING_CLASS_COLOR",
    "MISSING_CLASS_LABEL",
    "OTHER_CLASS_COLOR",
    "PHASE_ALPHA",
    "PHASE_COLORS",
    "TASK_COLORS",
    "VERTICAL_MARKERS",
    "ClassStyle",
    "class_colors",
    "class_styles",
    "figure_style",
    "label",
    "phase_color",
    "phase_colors",
    "pretty",
    "styled",
    "task_color",
]
