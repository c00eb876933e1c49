"""The per-query arithmetic of the shape and count evidence equals its definitions."""

from __future__ import annotations

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings
from scipy import stats

from motionpatterns.model import basis
from motionpatterns.recognize import core, shape
from motionpatterns.recognize.shape import (
    ShapeTerms,
    point_loglik,
    shape_loglik,
    student_t_logpdf,
)


def _terms(rng, n_draw: int, n_axis: int, n_trial: int) -> ShapeTerms:
    edges = np.linspace(0.0, 1.0, 4)
    dev = rng.normal(scale=0.2, size=(n_trial, n_axis, basis.n_basis(3, "C1")))
    spread, nu = shape.trial_spread(dev)
    return ShapeTerms(
        np.array([0.0, 0.3, 0.7, 1.0]),
        edges,
        "C1",
        rng.normal(size=(n_draw, n_axis, basis.n_basis(3, "C1"))),
        spread,
        rng.uniform(0.05, 0.3, size=n_axis),
        nu,
    )


def _reference_point_loglik(terms, u, y, sensor_sd=None):
    loc, scale = terms.predictive(u)
    if sensor_sd is not None:
        scale = np.sqrt(scale**2 + np.maximum(sensor_sd**2 - terms.noise_sd**2, 0.0))
    return student_t_logpdf(y[None], loc, scale[None], terms.nu).sum(-1)


@pytest.mark.parametrize("n_axis", [1, 2, 3])
@pytest.mark.parametrize("n_trial", [2, 6])
@pytest.mark.parametrize("wider", [False, True])
def test_point_loglik_is_the_student_t_density_summed_over_axes(rng, n_axis, n_trial, wider):
    terms = _terms(rng, 40, n_axis, n_trial)
    u = np.sort(rng.uniform(-0.1, 1.1, size=33))  # outside [0, 1] too (clipped)
    y = rng.normal(size=(u.size, n_axis)) * 3
    sensor = np.full(n_axis, 0.5) if wider else None
    got = point_loglik(terms, u, y, sensor)
    want = _reference_point_loglik(terms, u, y, sensor)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # and the reference is scipy's Student-t
    loc, scale = terms.predictive(u)
    if not wider:
        sp = stats.t.logpdf(y[None], terms.nu, loc, scale[None]).sum(-1)
        np.testing.assert_allclose(want, sp, rtol=1e-10)


def test_shape_loglik_sums_each_phase_with_its_weight(rng):
    terms = _terms(rng, 30, 2, 5)
    u = np.sort(rng.uniform(0, 1, size=20))
    y = rng.normal(size=(20, 2))
    phase = terms.phase_of(u)
    step, lp = shape_loglik(terms, u, phase, y, weight=0.3, n_phases=4)
    want = np.zeros((30, 4))
    for p in range(20):
        want[:, phase[p]] += 0.3 * lp[:, p]
    np.testing.assert_allclose(step, want, rtol=1e-12, atol=1e-12)
    assert np.all(step[:, 3] == 0.0)  # a phase without points adds nothing


def test_the_predictive_of_impossible_points_is_minus_infinity():
    lp = np.array([[-np.inf, 0.0], [-np.inf, -1.0]])
    got = core.predictive_loglik(lp, axis=0)
    assert got[0] == -np.inf
    np.testing.assert_allclose(got[1], core.predictive_loglik(lp[:, 1]))


@settings(deadline=None, max_examples=100)
@given(st.lists(st.integers(0, 5), min_size=0, max_size=30), st.integers(0, 2**32 - 1))
def test_slot_sums_add_each_slots_weighted_points(slots, seed):
    r = np.random.default_rng(seed)
    slot = np.asarray(slots, dtype=int)
    lp = r.normal(size=(4, slot.size))
    w = r.uniform(size=slot.size)
    want = np.zeros((4, 6))
    for p, k in enumerate(slot):
        want[:, k] += w[p] * lp[:, p]
    np.testing.assert_allclose(shape.slot_sums(lp, slot, w, 6), want, rtol=1e-12, atol=1e-12)


@settings(deadline=None, max_examples=150)
@given(
    st.integers(1, 30),
    st.integers(1, 6),
    st.integers(2, 27),
    st.floats(0.0, 0.9),
    st.integers(0, 2**32 - 1),
)
def test_dirmult_terms_equal_the_dirichlet_multinomial(n_draw, n_phase, n_class, empty, seed):
    r = np.random.default_rng(seed)
    alpha = r.gamma(0.5, 2.0, size=(n_draw, n_phase, n_class)) + 1e-9
    x = r.poisson(3.0, size=(n_phase, n_class)).astype(float)
    x[r.uniform(size=x.shape) < empty] = 0.0  # classes and phases without counts
    x[r.integers(n_phase)] = 0.0
    got = core.DirMultTerms.of(alpha).logpmf(x)
    want = core.dirmult_logpmf(x[None], alpha)
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-9)
