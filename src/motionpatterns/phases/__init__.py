"""Action phases: declarative grammars, rule-based segmentation, kinematic fallback."""

from __future__ import annotations

from motionpatterns.phases.grammar import (
    GRAMMARS,
    PREDICATES,
    Event,
    Phase,
    PhaseGrammar,
    Rule,
    get_grammar,
    grammar_from_dict,
)
from motionpatterns.phases.rules import DEFAULT_CONFIG
from motionpatterns.phases.segment import segment, segment_kinematic

__all__ = [
    "DEFAULT_CONFIG",
    "GRAMMARS",
    "PREDICATES",
    "Event",
    "Phase",
    "PhaseGrammar",
    "Rule",
    "get_grammar",
    "grammar_from_dict",
    "segment",
    "segment_kinematic",
]
