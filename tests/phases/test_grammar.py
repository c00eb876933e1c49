"""Phase grammars: allowed orders, dict round trip, validation errors."""

from __future__ import annotations

import copy
import json

import pytest

from motionpatterns.errors import InputError
from motionpatterns.phases.grammar import GRAMMARS, PREDICATES, get_grammar, grammar_from_dict
from motionpatterns.phases.rules import DEFAULT_CONFIG, EVENT_DETECTORS

PP = ["reach", "load", "lift", "transport", "release", "return"]


def test_builtin_phase_sequences():
    assert GRAMMARS["pick_and_place"].phase_names == tuple(PP)
    assert GRAMMARS["pick_and_lift"].phase_names == (
        "reach", "load", "lift", "hold", "release", "return"
    )  # fmt: skip
    assert GRAMMARS["push_and_slide"].phase_names == ("reach", "load", "slide", "release", "return")
    assert GRAMMARS["pick_and_place"].event_names == (
        "touch", "lift_off", "raised", "set_down", "let_go"
    )  # fmt: skip
    for g in GRAMMARS.values():
        assert g.optional[-1] and not any(g.optional[:-1])


def test_every_event_predicate_has_a_detector():
    events = {n for n, p in PREDICATES.items() if p.kind == "event"}
    assert events == set(EVENT_DETECTORS)


@pytest.mark.parametrize(
    "seq",
    [
        PP,
        PP[:-1],  # optional return left out
        [p for p in PP for _ in range(3)],  # per-sample labels
        [0, 0, 1, 2, 3, 4, 5, 5],
    ],
)
def test_allowed(seq):
    assert GRAMMARS["pick_and_place"].allowed(seq)


@pytest.mark.parametrize(
    "seq",
    [
        ["reach", "lift", "load", "transport", "release", "return"],  # out of order
        ["reach", "load", "lift", "release", "return"],  # required phase missing
        ["reach", "load", "reach", "load", "lift", "transport", "release"],  # repeat
        [*PP, "reach"],
        ["reach", "load", "lift", "hold", "release"],  # phase of another task
        [0, 1, 2, 3, 4, 6],  # code out of range
        [],
    ],
)
def test_forbidden(seq):
    assert not GRAMMARS["pick_and_place"].allowed(seq)


@pytest.mark.parametrize("name", sorted(GRAMMARS))
def test_dict_round_trip(name):
    g = GRAMMARS[name]
    d = json.loads(json.dumps(g.to_dict()))
    assert grammar_from_dict(d) == g
    assert get_grammar(d) == g


def test_params_override_config():
    d = GRAMMARS["pick_and_place"].to_dict()
    d["events"][0]["params"] = {"force_on_N": 0.8}
    g = grammar_from_dict(d)
    assert g.events[0].rule.config(DEFAULT_CONFIG)["force_on_N"] == 0.8
    assert grammar_from_dict(json.loads(json.dumps(g.to_dict()))) == g


def _bad(mutate):
    d = copy.deepcopy(GRAMMARS["pick_and_place"].to_dict())
    mutate(d)
    return d


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.pop("name"), "name"),
        (lambda d: d.pop("phases"), "phases"),
        (lambda d: d["events"].pop(), "events"),
        (lambda d: d["events"][2].update(predicate="teleport"), "events[2].predicate"),
        (lambda d: d["events"][1].pop("predicate"), "events[1].predicate"),
        (lambda d: d["events"][1].update(predicate="contact"), "events[1].predicate"),
        (lambda d: d["events"][0].update(params={"force_on_N": "high"}), "events[0].params"),
        (lambda d: d["phases"][1].update(name="reach"), "phases[1].name"),
        (lambda d: d["phases"][3].update(optional="yes"), "phases[3].optional"),
        (lambda d: d["phases"][0].update(colour="red"), "phases[0].colour"),
        (lambda d: d["phases"][0]["state"][0].update(predicate="force_onset"),
         "phases[0].state[0].predicate"),
        (lambda d: d.update(phases="reach"), "phases"),
        (lambda d: d["phases"].__setitem__(2, "lift"), "phases[2]"),
    ],
)  # fmt: skip
def test_bad_dict_names_the_field(mutate, field):
    with pytest.raises(InputError) as e:
        grammar_from_dict(_bad(mutate))
    assert e.value.field == field
    assert field in str(e.value)


def test_all_optional_is_rejected():
    def mutate(d):
        for p in d["phases"]:
            p["optional"] = True

    with pytest.raises(InputError, match="required"):
        grammar_from_dict(_bad(mutate))


def test_unknown_grammar_name():
    with pytest.raises(InputError, match="unknown grammar"):
        get_grammar("juggle")
    with pytest.raises(InputError):
        grammar_from_dict(["reach"])
