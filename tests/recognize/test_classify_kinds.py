"""A trial of another kind than the library's is refused, naming its file."""

from __future__ import annotations

import numpy as np
import pytest

from motionpatterns.errors import InputError
from motionpatterns.io.format import position_trial
from motionpatterns.recognize import MotionLibrary, classify
from motionpatterns.recognize.classify import check_query, evidence


def _reach(ndim: int, seed: int, source: str | None = None):
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, 200)
    cols = [10 * np.sin(np.pi * s) + rng.normal(0, 0.1, s.size), 20 * s, 5 * np.cos(np.pi * s)]
    return position_trial(
        2 * s, np.column_stack(cols[:ndim]), task="reach", trial_id=str(seed), source=source
    )


@pytest.fixture(scope="module")
def library_3d() -> MotionLibrary:
    # aligned in time: the trials' samples are read where they were taken, so the axes drawn
    # without noise stay without it (a registration interpolates between samples)
    return MotionLibrary(config={"align": {"reference": "time"}}, method="fast").fit(
        {"reach": [_reach(3, k) for k in range(3)]}, random_seed=0
    )


def test_2d_trial_against_3d_library(library_3d) -> None:
    trial = _reach(2, 9, source="flat.csv")
    for call in (check_query, classify, evidence):
        with pytest.raises(InputError) as e:
            call(library_3d, trial)
        assert str(e.value).startswith("flat.csv: field 'axis': a 2-D position-only trial;")
        assert "(reach) were learned from 3-D position-only trials" in str(e.value)


def test_multi_sensor_trial_against_position_library(library_3d, small_trials) -> None:
    trial = small_trials[0].copy()
    trial.attrs["source"] = "lift.nc"
    with pytest.raises(InputError, match=r"^lift\.nc: a multi-sensor trial; .* 3-D position-only"):
        classify(library_3d, trial)


def test_same_kind_passes(library_3d) -> None:
    check_query(library_3d, _reach(3, 7))


def test_an_axis_the_trials_agree_on_exactly_is_read_with_the_noise_floor(library_3d) -> None:
    # the second and third axes of these reaches carry no noise at all: their noise is
    # floored at a share of the motion's size, so the predictive stays regular
    (terms,), _ = library_3d.shape_terms("reach")
    assert terms.noise_sd[1] == terms.noise_sd[2]  # both at the floor
    assert terms.noise_sd[1] > 1e-3 * terms.noise_sd[0]  # was ~1e-14 of it
    c = classify(library_3d, _reach(3, 7))
    assert np.isfinite(c.final.values).all()
    assert c.final.sum() == pytest.approx(1.0)
