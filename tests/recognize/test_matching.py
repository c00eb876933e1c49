"""1:1 matching against a task prototype: invariance, same/other task, bad input."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motionpatterns.errors import InputError
from motionpatterns.io import load_any
from motionpatterns.io.format import hand_position, position_trial
from motionpatterns.recognize.matching import (
    PAIR_COLUMNS,
    MatchResult,
    Prototype,
    match,
    matching_config,
    prototype_from_trials,
)

TRAIN = ("t01", "t02")
POSITION_CONFIG = {"segment": {"n_phases": 3}}


@pytest.fixture(scope="module")
def embedded(embedded_dir) -> dict[str, object]:
    return {str(t.attrs["trial_id"]): t for t in load_any(embedded_dir)}


def _training(embedded, task: str) -> list:
    return [t for k, t in embedded.items() if t.attrs["task"] == task and k.endswith(TRAIN)]


@pytest.fixture(scope="module")
def lift_prototype(embedded) -> Prototype:
    return prototype_from_trials(_training(embedded, "pick_and_lift"))


def _as_position(ds, offset=0.0, scale=1.0):
    pos = np.asarray(hand_position(ds).transpose("time", "axis").values, dtype=float)
    return position_trial(
        ds["time"].values,
        pos * scale + offset,
        task=str(ds.attrs["task"]),
        trial_id=str(ds.attrs["trial_id"]),
    )


@pytest.fixture(scope="module")
def position_setup(embedded):
    train = [_as_position(t) for t in _training(embedded, "pick_and_place")]
    proto = prototype_from_trials(train, POSITION_CONFIG)
    query = embedded["pick_and_place-s2-t05"]
    return proto, query, match(proto, _as_position(query))


def test_matching_config_forces_invariant_features():
    cfg = matching_config({"features": {"step": 0.5, "system": "spherical"}}, "pick_and_lift")
    assert cfg["features"]["origin"] == "centroid"
    assert cfg["features"]["step"] is None
    assert cfg["features"]["fraction"] == pytest.approx(1 / 200)
    assert cfg["features"]["system"] == "spherical"
    assert cfg["segment"]["grammar"] == "pick_and_lift"
    assert matching_config({"features": {"fraction": 0.01}})["features"]["fraction"] == 0.01
    assert matching_config(None, "my_task")["segment"]["grammar"] == "default"


def test_prototype_points_are_relevant_and_normalised(lift_prototype):
    p = lift_prototype
    assert p.task == "pick_and_lift" and p.n_trials == 6
    assert p.n_points > 0 and p.orientation is not None
    assert set(p.phase) <= set(p.phases)
    assert {(a, b) for a, b in zip(p.phase, p.direction, strict=True)} <= p.relevant_classes
    assert np.all((p.support >= 0.5) & (p.support <= 1.0))
    # each trial's points have centroid 0 and mean distance 1, so the means stay near them
    assert np.linalg.norm(p.position.mean(axis=0)) < 0.5
    assert 0.3 < np.linalg.norm(p.position, axis=1).mean() < 1.5
    df = p.points()
    assert list(df.columns[:3]) == ["phase", "direction", "orientation"]
    assert len(df) == p.n_points


def test_pooled_prototype_has_more_points(embedded, lift_prototype):
    pooled = prototype_from_trials(_training(embedded, "pick_and_lift"), n_bins=None)
    assert pooled.n_points > lift_prototype.n_points


def test_held_out_same_task_matches(embedded, lift_prototype):
    for key in ("pick_and_lift-s1-t05", "pick_and_lift-s2-t06", "pick_and_lift-s3-t07"):
        r = match(lift_prototype, embedded[key])
        assert r.matched, (key, r.probability)
        assert 0.0 <= r.probability <= 1.0
        assert len(r.pairs) > 0


def test_other_tasks_do_not_match(embedded, lift_prototype):
    for key in ("pick_and_place-s1-t05", "push_and_slide-s2-t06", "push_and_slide-s3-t07"):
        r = match(lift_prototype, embedded[key])
        assert not r.matched, (key, r.probability)


def test_result_fields_and_dict(embedded, lift_prototype):
    r = match(lift_prototype, embedded["pick_and_lift-s2-t05"])
    assert isinstance(r, MatchResult)
    assert list(r.pairs.columns) == list(PAIR_COLUMNS)
    assert set(r.phase_scores) == set(lift_prototype.phases)
    # active matches: within e of the best P_ij of their prototype point
    best = r.pairs.groupby("prototype")["p"].transform("max")
    assert np.all(r.pairs["p"] > best - r.parameters["e"])
    assert np.all(r.pairs["d_hor"].isin([0.0, 1.0]))
    np.testing.assert_allclose(
        r.pairs["p"],
        np.exp(
            -r.parameters["alpha"] * r.pairs["d_curv"] - r.parameters["beta"] * r.pairs["d_hor"]
        ),
    )
    d = json.loads(json.dumps(r.to_dict()))
    assert d["matched"] == r.matched and d["probability"] == pytest.approx(r.probability)
    assert len(d["pairs"]) == len(r.pairs)


def test_probability_falls_with_alpha(embedded, lift_prototype):
    q = embedded["pick_and_lift-s3-t05"]
    ps = [match(lift_prototype, q, alpha=a).probability for a in (0.0, 0.5, 2.0, 8.0)]
    assert ps[0] <= 1.0 and all(a >= b for a, b in itertools.pairwise(ps))


def test_position_only_has_no_orientation(position_setup):
    proto, _, r = position_setup
    assert proto.orientation is None
    assert proto.phases == ("phase_1", "phase_2", "phase_3")
    assert r.matched
    assert np.all(r.pairs["d_hor"] == 0.0)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    offset=st.lists(st.floats(-100.0, 100.0), min_size=3, max_size=3),
    scale=st.floats(0.05, 20.0),
)
def test_translation_and_scale_invariance(position_setup, offset, scale):
    proto, query, ref = position_setup
    r = match(proto, _as_position(query, offset=np.array(offset), scale=scale))
    assert abs(r.probability - ref.probability) < 1e-9
    assert r.matched == ref.matched
    cols = ["prototype", "query"]
    pd.testing.assert_frame_equal(r.pairs[cols], ref.pairs[cols])
    np.testing.assert_allclose(r.pairs["p"], ref.pairs["p"], atol=1e-9)


def test_empty_prototype_is_an_error(lift_prototype):
    p = lift_prototype
    with pytest.raises(InputError):
        Prototype(
            task="x",
            config=p.config,
            phases=p.phases,
            axes=p.axes,
            position=np.empty((0, 3)),
            ntime=np.empty(0),
            phase=np.empty(0, dtype=str),
            direction=np.empty(0, dtype=str),
            orientation=None,
            support=np.empty(0),
            relevance=p.relevance,
        )
    with pytest.raises(InputError):
        prototype_from_trials([])
    with pytest.raises(InputError):
        match(None, None)  # type: ignore[arg-type]


def test_trial_without_points_is_an_error(position_setup):
    proto = position_setup[0]
    still = position_trial(np.arange(50) / 100.0, np.ones((50, 3)), task="pick_and_place")
    with pytest.raises(InputError):
        match(proto, still)
    with pytest.raises(InputError):
        prototype_from_trials([still], POSITION_CONFIG)


def test_bad_parameters(position_setup):
    proto, query, _ = position_setup
    with pytest.raises(InputError):
        match(proto, _as_position(query), alpha=-1.0)
    with pytest.raises(InputError):
        match(proto, _as_position(query), threshold=2.0)


def test_prototype_round_trips_through_json(embedded, lift_prototype, position_setup):
    for proto in (lift_prototype, position_setup[0]):
        back = Prototype.from_dict(json.loads(json.dumps(proto.to_dict(), sort_keys=True)))
        assert back.relevant_classes == proto.relevant_classes
        assert list(back.relevance.columns) == list(proto.relevance.columns)
        pd.testing.assert_frame_equal(back.points(), proto.points())
        assert (back.task, back.phases, back.axes, back.n_trials) == (
            proto.task,
            proto.phases,
            proto.axes,
            proto.n_trials,
        )
    q = embedded["pick_and_lift-s3-t05"]
    back = Prototype.from_dict(lift_prototype.to_dict())
    assert match(back, q).probability == match(lift_prototype, q).probability


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d.pop("ntime"), "prototype"),
        (lambda d: d.update(format=99), "prototype.format"),
        (lambda d: d.update(ntime=d["ntime"][:-1]), "ntime"),
        (lambda d: d["position"][0].__setitem__(0, float("nan")), "prototype.position"),
        (lambda d: d.update(position=[[1.0]] * len(d["ntime"])), "position"),
        (lambda d: d.update(direction=[1] * len(d["ntime"])), "prototype.direction"),
        (lambda d: d["relevance"].pop("relevant"), "prototype.relevance"),
        (lambda d: d.update(config={"nonsense": {}}), "nonsense"),
        (lambda d: d.update(n_trials=-1), "prototype.n_trials"),
    ],
)
def test_malformed_prototype_data_is_refused(lift_prototype, edit, field):
    d = json.loads(json.dumps(lift_prototype.to_dict()))
    edit(d)
    with pytest.raises(InputError) as e:
        Prototype.from_dict(d)
    assert e.value.field == field
