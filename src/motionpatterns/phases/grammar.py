"""Declarative grammars of action phases, after the paper's dictionary.

A manipulative task is a left-to-right sequence of *action phases* (reach, load,
lift, ...) separated by *events* (touch, lift-off, ...). Each event names the
sensor predicate that detects it and may override thresholds of the
segmentation configuration; each phase lists the sensor states expected while
it lasts (the paper's assumptions of section III-C) and whether it may be
empty. A grammar never allows a phase to repeat or to come out of order.

Grammars are plain data: :meth:`PhaseGrammar.to_dict` and
:func:`grammar_from_dict` convert them to and from JSON-compatible dicts, so
other tasks can be described in a JSON file.

Examples
--------
>>> g = get_grammar("pick_and_place")
>>> g.phase_names
('reach', 'load', 'lift', 'transport', 'release', 'return')
>>> g.allowed(["reach", "load", "lift", "transport", "release"])
True
>>> g.allowed(["reach", "lift", "load", "transport", "release", "return"])
False
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from motionpatterns import dims
from motionpatterns.errors import InputError


@dataclass(frozen=True)
class Predicate:
    """A named sensor predicate.

    Attributes
    ----------
    name : str
        Name used by grammars.
    kind : {"event", "state"}
        ``"event"`` predicates locate one instant; ``"state"`` predicates hold or
        not at each sample.
    variables : tuple of str
        Trial variables the predicate reads.
    direction : {"forward", "backward", ""}
        For event predicates: ``"forward"`` searches after the previous event,
        ``"backward"`` searches before the next one.
    description : str
        What the predicate means.
    """

    name: str
    kind: str
    variables: tuple[str, ...]
    direction: str
    description: str


_F = (dims.TACTILE_FORCE,)
_O = (dims.OBJECT_POSITION,)

#: every predicate a grammar may reference, by name
PREDICATES: dict[str, Predicate] = {
    p.name: p
    for p in (
        Predicate(
            "force_onset",
            "event",
            _F,
            "forward",
            "total tactile force rises above force_on_N; refined back to the onset "
            "where it leaves the noise floor",
        ),
        Predicate(
            "force_offset",
            "event",
            _F,
            "backward",
            "total tactile force falls back below force_off_N for good; refined forward "
            "to where it reaches the noise floor",
        ),
        Predicate(
            "motion_onset",
            "event",
            _O,
            "forward",
            "object leaves its rest position (displacement above object_move_in or speed "
            "above object_speed_in_s); refined back to the onset",
        ),
        Predicate(
            "rise_end",
            "event",
            _O,
            "forward",
            "vertical rise of the object is done: the height reaches rise_fraction of the "
            "highest point before the next event; refined to where the vertical velocity "
            "falls below rise_speed_in_s",
        ),
        Predicate(
            "motion_end",
            "event",
            _O,
            "backward",
            "object static again until the next event (speed below object_speed_in_s); "
            "refined forward to the end of the motion",
        ),
        Predicate("contact", "state", _F, "", "total force above force_on_N"),
        Predicate("no_contact", "state", _F, "", "total force below force_on_N"),
        Predicate("object_static", "state", _O, "", "object speed below object_speed_in_s"),
        Predicate("object_moving", "state", _O, "", "object speed above object_speed_in_s"),
        Predicate(
            "object_rising", "state", _O, "", "object vertical velocity above rise_speed_in_s"
        ),
    )
}


def _freeze_params(params: Mapping[str, float] | Iterable[tuple[str, float]] | None, where: str):
    if params is None:
        return ()
    items = params.items() if isinstance(params, Mapping) else params
    out = []
    for k, v in items:
        if not isinstance(k, str):
            raise InputError(f"parameter names must be strings, got {k!r}", field=where)
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
            raise InputError(f"parameter '{k}' must be a number, got {v!r}", field=where)
        out.append((k, float(v)))
    return tuple(sorted(out))


@dataclass(frozen=True)
class Rule:
    """A predicate with threshold overrides.

    Attributes
    ----------
    predicate : str
        A key of :data:`PREDICATES`.
    params : tuple of (str, float)
        Overrides of configuration keys (for example ``("force_on_N", 0.5)``),
        applied to this rule only. A mapping is accepted and frozen.
    """

    predicate: str
    params: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _freeze_params(self.params, "params"))
        if self.predicate not in PREDICATES:
            raise InputError(
                f"unknown predicate {self.predicate!r}; known: {sorted(PREDICATES)}",
                field="predicate",
            )

    def config(self, base: Mapping[str, float]) -> dict[str, float]:
        """``base`` updated with this rule's overrides."""
        out = dict(base)
        out.update(self.params)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible form."""
        d: dict[str, Any] = {"predicate": self.predicate}
        if self.params:
            d["params"] = dict(self.params)
        return d


@dataclass(frozen=True)
class Phase:
    """An action phase.

    Attributes
    ----------
    name : str
        Phase name (unique in its grammar).
    optional : bool
        Whether the phase may be empty (for example ``return`` when the
        recording stops at let-go).
    state : tuple of Rule
        State predicates expected to hold during the phase (all of them).
    description : str
        What the phase is.
    """

    name: str
    optional: bool = False
    state: tuple[Rule, ...] = ()
    description: str = ""


@dataclass(frozen=True)
class Event:
    """An event: the boundary that ends one phase and starts the next.

    Attributes
    ----------
    name : str
        Event name (unique in its grammar).
    rule : Rule
        The event predicate that detects it.
    description : str
        What happens.
    """

    name: str
    rule: Rule
    description: str = ""


@dataclass(frozen=True)
class PhaseGrammar:
    """A left-to-right grammar of action phases and the events between them.

    Attributes
    ----------
    name : str
        Grammar name (usually the task).
    phases : tuple of Phase
        The phases, in temporal order.
    events : tuple of Event
        ``events[i]`` ends ``phases[i]`` and starts ``phases[i + 1]``; there is
        one event fewer than phases.
    description : str
        Free text.
    """

    name: str
    phases: tuple[Phase, ...]
    events: tuple[Event, ...]
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "phases", tuple(self.phases))
        object.__setattr__(self, "events", tuple(self.events))
        if not self.phases:
            raise InputError("a grammar needs at least one phase", field="phases")
        if len(self.events) != len(self.phases) - 1:
            raise InputError(
                f"{len(self.phases)} phases need {len(self.phases) - 1} events, "
                f"got {len(self.events)}",
                field="events",
            )
        for what, names in (("phases", self.phase_names), ("events", self.event_names)):
            seen = set()
            for i, n in enumerate(names):
                if not n:
                    raise InputError("empty name", field=f"{what}[{i}].name")
                if n in seen:
                    raise InputError(f"duplicate name {n!r}", field=f"{what}[{i}].name")
                seen.add(n)
        for i, e in enumerate(self.events):
            if PREDICATES[e.rule.predicate].kind != "event":
                raise InputError(
                    f"{e.rule.predicate!r} is a state predicate, an event needs an event one",
                    field=f"events[{i}].predicate",
                )
        for i, p in enumerate(self.phases):
            for j, r in enumerate(p.state):
                if PREDICATES[r.predicate].kind != "state":
                    raise InputError(
                        f"{r.predicate!r} is an event predicate, a phase state needs a state one",
                        field=f"phases[{i}].state[{j}].predicate",
                    )
        if all(p.optional for p in self.phases):
            raise InputError("at least one phase must be required", field="phases")

    # -- views -------------------------------------------------------------
    @property
    def phase_names(self) -> tuple[str, ...]:
        """Phase names in order."""
        return tuple(p.name for p in self.phases)

    @property
    def event_names(self) -> tuple[str, ...]:
        """Event names in order."""
        return tuple(e.name for e in self.events)

    @property
    def optional(self) -> tuple[bool, ...]:
        """Per phase: may it be empty."""
        return tuple(p.optional for p in self.phases)

    @property
    def required_variables(self) -> tuple[str, ...]:
        """Trial variables the event predicates read, in first-use order."""
        out: list[str] = []
        for e in self.events:
            for v in PREDICATES[e.rule.predicate].variables:
                if v not in out:
                    out.append(v)
        return tuple(out)

    def code(self, name: str) -> int:
        """Integer code of phase ``name`` (its index)."""
        try:
            return self.phase_names.index(name)
        except ValueError:
            raise InputError(f"no phase {name!r} in grammar {self.name!r}", field="phase") from None

    def allowed(self, sequence: Sequence[str] | Sequence[int] | np.ndarray) -> bool:
        """Whether a sequence of phases obeys the grammar.

        Parameters
        ----------
        sequence : sequence of str or int
            Phase names or integer codes (indices into :attr:`phases`), one per
            sample or one per segment; consecutive repeats are merged.

        Returns
        -------
        bool
            True when the merged sequence is the grammar's phase order with
            some optional phases left out: every required phase present, no
            phase repeated, none out of order, no unknown phase.
        """
        seq = list(np.asarray(sequence).tolist()) if isinstance(sequence, np.ndarray) else sequence
        idx: list[int] = []
        names = self.phase_names
        for s in seq:
            if isinstance(s, str):
                if s not in names:
                    return False
                k = names.index(s)
            elif isinstance(s, int | np.integer) and not isinstance(s, bool):
                k = int(s)
                if not 0 <= k < len(names):
                    return False
            else:
                return False
            if not idx or idx[-1] != k:
                idx.append(k)
        if any(b <= a for a, b in itertools.pairwise(idx)):
            return False
        present = set(idx)
        return all(p.optional or i in present for i, p in enumerate(self.phases))

    # -- serialisation -----------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible form, the inverse of :func:`grammar_from_dict`."""
        return {
            "name": self.name,
            "description": self.description,
            "phases": [
                {
                    "name": p.name,
                    "optional": p.optional,
                    "description": p.description,
                    "state": [r.to_dict() for r in p.state],
                }
                for p in self.phases
            ],
            "events": [
                {"name": e.name, "description": e.description, **e.rule.to_dict()}
                for e in self.events
            ],
        }


# -- dict / JSON -----------------------------------------------------------------
def _get(d: Mapping[str, Any], key: str, where: str, types: type | tuple[type, ...], default=...):
    if key not in d:
        if default is ...:
            raise InputError("missing", field=f"{where}{key}")
        return default
    v = d[key]
    if not isinstance(v, types) or (isinstance(v, bool) and bool not in _as_tuple(types)):
        raise InputError(f"must be {_type_names(types)}, got {v!r}", field=f"{where}{key}")
    return v


def _as_tuple(types: type | tuple[type, ...]) -> tuple[type, ...]:
    return types if isinstance(types, tuple) else (types,)


def _type_names(types: type | tuple[type, ...]) -> str:
    return " or ".join(t.__name__ for t in _as_tuple(types))


def _rule_from(d: Mapping[str, Any], where: str) -> Rule:
    pred = _get(d, "predicate", where, str)
    if pred not in PREDICATES:
        raise InputError(
            f"unknown predicate {pred!r}; known: {sorted(PREDICATES)}", field=f"{where}predicate"
        )
    params = _get(d, "params", where, dict, {})
    try:
        return Rule(pred, _freeze_params(params, f"{where}params"))
    except InputError as e:
        if e.field == "params":
            raise InputError(e.problem, field=f"{where}params") from None
        raise


_PHASE_KEYS = {"name", "optional", "description", "state"}
_EVENT_KEYS = {"name", "description", "predicate", "params"}
_GRAMMAR_KEYS = {"name", "description", "phases", "events"}


def _no_extra(d: Mapping[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise InputError(
            f"unknown key(s) {extra}; allowed: {sorted(allowed)}", field=f"{where}{extra[0]}"
        )


def grammar_from_dict(d: Mapping[str, Any]) -> PhaseGrammar:
    """Build and validate a grammar from its dict (JSON) form.

    Parameters
    ----------
    d : mapping
        ``{"name": str, "description": str (optional), "phases": [{"name": str,
        "optional": bool (default false), "description": str, "state":
        [{"predicate": str, "params": {key: number}}]}, ...], "events":
        [{"name": str, "predicate": str, "params": {...}, "description": str},
        ...]}`` with one event fewer than phases; ``events[i]`` ends
        ``phases[i]``. Predicates are keys of :data:`PREDICATES`; params
        override keys of :data:`motionpatterns.phases.rules.DEFAULT_CONFIG`.

    Returns
    -------
    PhaseGrammar

    Raises
    ------
    InputError
        Naming the offending field, e.g. ``events[2].predicate``.
    """
    if not isinstance(d, Mapping):
        raise InputError(f"a grammar must be a dict, got {type(d).__name__}", field="grammar")
    _no_extra(d, _GRAMMAR_KEYS, "")
    name = _get(d, "name", "", str)
    description = _get(d, "description", "", str, "")
    raw_phases = _get(d, "phases", "", list)
    raw_events = _get(d, "events", "", list)
    phases = []
    for i, p in enumerate(raw_phases):
        where = f"phases[{i}]."
        if not isinstance(p, Mapping):
            raise InputError(f"must be a dict, got {p!r}", field=f"phases[{i}]")
        _no_extra(p, _PHASE_KEYS, where)
        states = []
        for j, s in enumerate(_get(p, "state", where, list, [])):
            if not isinstance(s, Mapping):
                raise InputError(f"must be a dict, got {s!r}", field=f"{where}state[{j}]")
            _no_extra(s, {"predicate", "params"}, f"{where}state[{j}].")
            states.append(_rule_from(s, f"{where}state[{j}]."))
        phases.append(
            Phase(
                name=_get(p, "name", where, str),
                optional=_get(p, "optional", where, bool, False),
                state=tuple(states),
                description=_get(p, "description", where, str, ""),
            )
        )
    events = []
    for i, e in enumerate(raw_events):
        where = f"events[{i}]."
        if not isinstance(e, Mapping):
            raise InputError(f"must be a dict, got {e!r}", field=f"events[{i}]")
        _no_extra(e, _EVENT_KEYS, where)
        events.append(
            Event(
                name=_get(e, "name", where, str),
                rule=_rule_from(e, where),
                description=_get(e, "description", where, str, ""),
            )
        )
    return PhaseGrammar(name, tuple(phases), tuple(events), description)


# -- built-in grammars -------------------------------------------------------------
def _r(predicate: str, **params: float) -> Rule:
    return Rule(predicate, tuple(params.items()))


_REACH = Phase(
    "reach",
    state=(_r("no_contact"), _r("object_static")),
    description="the hand approaches the object (preshape, aperture); no force, object static",
)
_LOAD = Phase(
    "load",
    state=(_r("contact"), _r("object_static")),
    description="grip force builds up while the object is still at rest",
)
_LIFT = Phase(
    "lift",
    state=(_r("contact"), _r("object_rising")),
    description="the object rises (mainly in z) held in the grasp",
)
_RELEASE = Phase(
    "release",
    state=(_r("contact"), _r("object_static")),
    description="the object rests on the table again; the grip opens until let-go",
)
_RETURN = Phase(
    "return",
    optional=True,
    state=(_r("no_contact"), _r("object_static")),
    description="the hand withdraws; may be empty when the recording stops at let-go",
)
_TOUCH = Event("touch", _r("force_onset"), "first contact: tactile force starts rising")
_LIFT_OFF = Event("lift_off", _r("motion_onset"), "the object starts moving")
_RAISED = Event("raised", _r("rise_end"), "the vertical rise is done")
_SET_DOWN = Event("set_down", _r("motion_end"), "the object is static again")
_LET_GO = Event("let_go", _r("force_offset"), "tactile force back to zero")


def _pick(name: str, middle: str, description: str) -> PhaseGrammar:
    mid = Phase(
        middle,
        state=(_r("contact"),),
        description={
            "transport": "the object is carried to its goal pose",
            "hold": "the object is held up, then lowered back",
        }.get(middle, "the object is held and moved"),
    )
    return PhaseGrammar(
        name,
        (_REACH, _LOAD, _LIFT, mid, _RELEASE, _RETURN),
        (_TOUCH, _LIFT_OFF, _RAISED, _SET_DOWN, _LET_GO),
        description,
    )


#: built-in grammars by name; ``"default"`` is a generic pick-and-place
GRAMMARS: dict[str, PhaseGrammar] = {
    "pick_and_place": _pick(
        "pick_and_place", "transport", "pick the object up, carry it, put it down elsewhere"
    ),
    "pick_and_lift": _pick(
        "pick_and_lift", "hold", "pick the object up, hold it, put it back where it was"
    ),
    "push_and_slide": PhaseGrammar(
        "push_and_slide",
        (
            _REACH,
            _LOAD,
            Phase(
                "slide",
                state=(_r("contact"), _r("object_moving")),
                description="the object slides on the table, pushed by the hand",
            ),
            _RELEASE,
            _RETURN,
        ),
        (
            _TOUCH,
            Event("slide_start", _r("motion_onset"), "the object starts sliding"),
            Event("stop", _r("motion_end"), "the object is static again"),
            _LET_GO,
        ),
        "push the object along the table without lifting it",
    ),
    "default": _pick(
        "default", "transport", "generic grasp, lift, move and put down of one object"
    ),
}


def get_grammar(grammar: str | PhaseGrammar | Mapping[str, Any] | None = None) -> PhaseGrammar:
    """Resolve a grammar given by name, dict or instance (None: ``"default"``).

    Raises
    ------
    InputError
        For an unknown name (field ``grammar``) or a bad dict.
    """
    if grammar is None:
        return GRAMMARS["default"]
    if isinstance(grammar, PhaseGrammar):
        return grammar
    if isinstance(grammar, str):
        if grammar not in GRAMMARS:
            raise InputError(
                f"unknown grammar {grammar!r}; built-in: {sorted(GRAMMARS)}", field="grammar"
            )
        return GRAMMARS[grammar]
    if isinstance(grammar, Mapping):
        return grammar_from_dict(grammar)
    raise InputError(
        f"grammar must be a name, dict or PhaseGrammar, got {type(grammar).__name__}",
        field="grammar",
    )


__all__ = [
    "GRAMMARS",
    "PREDICATES",
    "Event",
    "Phase",
    "PhaseGrammar",
    "Predicate",
    "Rule",
    "get_grammar",
    "grammar_from_dict",
]
