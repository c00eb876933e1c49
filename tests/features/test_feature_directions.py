"""Movement-direction classes: vocabulary, geometry, dead zone, invariances."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from motionpatterns.errors import InputError
from motionpatterns.features import core
from motionpatterns.features.core import (
    DIRECTIONS,
    DIRECTIONS_2D,
    MISSING,
    classify_steps,
    decode_direction,
    direction_vocabulary,
    encode_direction,
    path_directions,
    resample_arclength,
)

SYSTEMS = ("cylindrical", "spherical")
CODE = {name: i for i, name in enumerate(DIRECTIONS)}
CODE_2D = {name: i for i, name in enumerate(DIRECTIONS_2D)}


def names(codes: np.ndarray, ndim: int = 3) -> set[str]:
    return {direction_vocabulary(ndim)[c] for c in codes}


# -- vocabulary -------------------------------------------------------------------


def test_vocabulary_is_fixed_and_complete() -> None:
    assert len(DIRECTIONS) == len(set(DIRECTIONS)) == 27
    assert len(DIRECTIONS_2D) == len(set(DIRECTIONS_2D)) == 9
    assert DIRECTIONS[0] == DIRECTIONS_2D[0] == "still"
    assert DIRECTIONS[:3] == ("still", "up", "down")
    for name in ("up", "left", "up-left", "further-up-left", "closer-down-right", "further"):
        assert name in DIRECTIONS
    assert all(" " not in n for n in DIRECTIONS)
    # a 2-D code c is the 3-D code 3c of the same motion
    assert all(DIRECTIONS[3 * c] == DIRECTIONS_2D[c] for c in range(9))
    assert direction_vocabulary(3, "spherical") == DIRECTIONS
    assert direction_vocabulary(2, "cylindrical") == DIRECTIONS_2D
    with pytest.raises(InputError):
        direction_vocabulary(4)
    with pytest.raises(InputError):
        direction_vocabulary(3, "polar")


def test_names_match_components() -> None:
    r, lat, v = decode_direction(np.arange(27))
    for code, (a, b, c) in enumerate(zip(r, lat, v, strict=True)):
        name = DIRECTIONS[code]
        assert ("further" in name) == (a == 1) and ("closer" in name) == (a == -1)
        assert ("left" in name) == (b == 1) and ("right" in name) == (b == -1)
        assert ("up" in name) == (c == 1) and ("down" in name) == (c == -1)


trits = st.integers(-1, 1)


@given(st.lists(st.tuples(trits, trits, trits), min_size=0, max_size=30))
def test_encode_decode_round_trip_3d(comps: list[tuple[int, int, int]]) -> None:
    a = np.array(comps, dtype=int).reshape(-1, 3)
    codes = encode_direction(a[:, 0], a[:, 1], a[:, 2])
    assert codes.dtype == np.int8
    assert ((codes >= 0) & (codes < 27)).all()
    back = np.stack(decode_direction(codes), axis=-1)
    np.testing.assert_array_equal(back, a)


@given(st.lists(st.tuples(trits, trits), min_size=0, max_size=30))
def test_encode_decode_round_trip_2d(comps: list[tuple[int, int]]) -> None:
    a = np.array(comps, dtype=int).reshape(-1, 2)
    codes = encode_direction(a[:, 0], a[:, 1])
    r, lat, v = decode_direction(codes, ndim=2)
    np.testing.assert_array_equal(np.stack([r, lat], axis=-1), a)
    assert not v.any()


@given(st.integers(0, 26))
def test_decode_encode_round_trip(code: int) -> None:
    assert encode_direction(*decode_direction(code)) == code


def test_encode_rejects_other_values() -> None:
    with pytest.raises(InputError):
        encode_direction([2], [0], [0])
    with pytest.raises(InputError):
        decode_direction([27])


# -- geometry -----------------------------------------------------------------------


@pytest.mark.parametrize("system", SYSTEMS)
@pytest.mark.parametrize(("sign", "expected"), [(1, "up"), (-1, "down")])
def test_vertical_line(system: str, sign: int, expected: str) -> None:
    # at the height of the origin, 20 in away, 2 in long
    z = np.linspace(-1.0, 1.0, 201) * sign
    p = np.column_stack([np.full_like(z, 12.0), np.full_like(z, 16.0), z])
    res = path_directions(p, system=system, step=0.25, origin="tracker")
    assert res.codes.size == 8
    assert names(res.codes) == {expected}


@pytest.mark.parametrize(("sign", "expected"), [(1, "up"), (-1, "down")])
def test_vertical_line_high_above_origin(sign: int, expected: str) -> None:
    z = 10.0 + 2.0 * sign * np.linspace(0.0, 1.0, 201)
    p = np.column_stack([np.full_like(z, 10.0), np.zeros_like(z), z])
    cyl = path_directions(p, system="cylindrical", step=0.25, origin="tracker")
    assert names(cyl.codes) == {expected}
    # seen from the origin at 45 degrees elevation the hand also moves away / closer
    sph = path_directions(p, system="spherical", step=0.25, origin="tracker")
    _, lateral, vertical = decode_direction(sph.codes)
    assert (vertical == sign).all() and (lateral == 0).all()
    assert names(sph.codes) == {("further-" if sign > 0 else "closer-") + expected}


@pytest.mark.parametrize("system", SYSTEMS)
@pytest.mark.parametrize(("turn", "expected"), [(1, "left"), (-1, "right")])
def test_horizontal_circle_about_origin(system: str, turn: int, expected: str) -> None:
    theta = turn * np.linspace(0.0, 1.8 * np.pi, 500)
    p = np.column_stack([10.0 * np.cos(theta), 10.0 * np.sin(theta), np.zeros_like(theta)])
    res = path_directions(p, system=system, step=0.25, origin="tracker")
    assert res.codes.size > 200
    assert names(res.codes) == {expected}
    np.testing.assert_allclose(np.hypot(*res.points[:, :2].T), 10.0, rtol=1e-3)


def test_circle_about_a_given_origin() -> None:
    centre = np.array([3.0, -7.0, 5.0])
    theta = np.linspace(0.0, np.pi, 300)
    p = centre + np.column_stack([4 * np.cos(theta), 4 * np.sin(theta), np.zeros_like(theta)])
    assert names(path_directions(p, step=0.25, origin=centre).codes) == {"left"}
    p2 = p[:, :2]
    assert names(path_directions(p2, step=0.25, origin=centre[:2]).codes, 2) == {"left"}


@pytest.mark.parametrize("system", SYSTEMS)
def test_radial_motion(system: str) -> None:
    s = np.linspace(5.0, 15.0, 300)
    d = np.array([0.6, 0.8, 0.0])
    away = s[:, None] * d
    assert names(path_directions(away, system=system, step=0.25, origin="tracker").codes) == {
        "further"
    }
    toward = away[::-1]
    assert names(path_directions(toward, system=system, step=0.25, origin="tracker").codes) == {
        "closer"
    }


def test_radial_ray_with_elevation_differs_between_systems() -> None:
    s = np.linspace(5.0, 15.0, 300)
    ray = s[:, None] * np.array([0.6, 0.0, 0.8])
    assert names(path_directions(ray, system="spherical", step=0.25, origin="tracker").codes) == {
        "further"
    }
    assert names(path_directions(ray, system="cylindrical", step=0.25, origin="tracker").codes) == {
        "further-up"
    }


def test_still_trajectory_with_noise_is_still(rng: np.random.Generator) -> None:
    n = 480  # 2 s at 240 Hz
    p = np.array([8.0, 3.0, 2.0]) + rng.normal(scale=0.003, size=(n, 3))
    res = path_directions(p, step=0.25, origin="tracker", time=np.arange(n) / 240.0)
    # the samples are thinned to a few noise levels apart: the noise adds no path length
    assert res.codes.size == 0
    # nor does noise ten times larger (an eighth of the step)
    loud = np.array([8.0, 3.0, 2.0]) + rng.normal(scale=0.03, size=(n, 3))
    res = path_directions(loud, step=0.25, origin="tracker", time=np.arange(n) / 240.0)
    assert names(res.codes) <= {"still"}


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 3), st.floats(-np.pi, np.pi), st.floats(0.01, 2.0))
def test_noise_level_is_that_of_white_noise_and_does_not_turn(
    ndim: int, angle: float, sigma: float
) -> None:
    """White noise of sd ``sigma`` per axis: level ``sigma sqrt(ndim)``, the same turned."""
    rng = np.random.default_rng(ndim)
    s = np.linspace(0.0, 1.0, 4000)[:, None]
    p = np.hstack([np.sin(3 * s), s**2, np.cos(s)])[:, :ndim] + rng.normal(0, sigma, (4000, ndim))
    level = core.noise_level(p)
    assert level == pytest.approx(sigma * np.sqrt(ndim), rel=0.06)
    if ndim > 1:
        c, si = np.cos(angle), np.sin(angle)
        turn = np.eye(ndim)
        turn[:2, :2] = [[c, -si], [si, c]]
        assert core.noise_level(p @ turn.T) == pytest.approx(level, rel=1e-9)


def test_path_length_is_not_lengthened_by_noise(rng: np.random.Generator) -> None:
    """A clean path's length is the sum of its steps (to a step); noise adds almost nothing."""
    t = np.linspace(0.0, 4.0, 2000)
    u = 0.5 - 0.5 * np.cos(np.pi * t / 4.0)  # slow at both ends: dense samples there
    p = np.c_[40.0 * np.cos(np.pi * u), 40.0 * np.sin(np.pi * u)]
    plain = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    step = np.linalg.norm(np.diff(p, axis=0), axis=1).max()
    np.testing.assert_allclose(core.path_length(p), plain, atol=step)
    assert core.path_length(p)[-1] == pytest.approx(plain[-1], rel=1e-5)
    noisy = p + rng.normal(0.0, 0.3, p.shape)
    steps = np.linalg.norm(np.diff(noisy, axis=0), axis=1).sum()
    assert steps > 1.5 * plain[-1]  # the plain sum would count the noise
    assert core.path_length(noisy, t)[-1] == pytest.approx(plain[-1], rel=0.03)
    assert np.all(np.diff(core.path_length(noisy, t)) >= 0)


def test_dead_zone_in_length_units() -> None:
    pts = np.array([[10.0, 0.0, 0.0], [10.1, 0.0, 0.05]])
    assert DIRECTIONS[classify_steps(pts, dead_zone=0.0)[0]] == "further-up"
    assert DIRECTIONS[classify_steps(pts, dead_zone=0.06)[0]] == "further"
    assert DIRECTIONS[classify_steps(pts, dead_zone=0.2)[0]] == "still"
    # lateral is an arc length: a tiny angle far away is a long arc
    pts = np.array([[100.0, 0.0, 0.0], [100.0 * np.cos(0.01), 100.0 * np.sin(0.01), 0.0]])
    assert DIRECTIONS[classify_steps(pts, dead_zone=0.5)[0]] == "left"


def test_nan_points_are_missing() -> None:
    pts = np.array([[1.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [2.0, 0.0, 0.0]])
    np.testing.assert_array_equal(classify_steps(pts, dead_zone=0.1), [MISSING, MISSING])


def test_batched_points() -> None:
    theta = np.linspace(0.0, 1.0, 20)
    ccw = np.column_stack([np.cos(theta), np.sin(theta), 0 * theta])
    batch = np.stack([ccw, ccw[::-1]])
    codes = classify_steps(batch, np.zeros((2, 3)), dead_zone=0.01)
    assert codes.shape == (2, 19)
    assert names(codes[0]) == {"left"} and names(codes[1]) == {"right"}


# -- origin and translation ----------------------------------------------------------------


def test_origin_modes() -> None:
    p = np.array([[0.0, 0.0], [np.nan, 1.0], [2.0, 0.0], [2.0, 2.0]])
    np.testing.assert_array_equal(core.resolve_origin("tracker", p), [0, 0])
    np.testing.assert_array_equal(core.resolve_origin("start", p), [0, 0])
    np.testing.assert_array_equal(core.resolve_origin("end", p), [2, 2])
    np.testing.assert_allclose(core.resolve_origin("centroid", p), [1.5, 0.5])
    np.testing.assert_array_equal(core.resolve_origin([1.0, 2.0], p), [1, 2])
    with pytest.raises(InputError):
        core.resolve_origin("middle", p)
    with pytest.raises(InputError):
        core.resolve_origin([1.0, 2.0, 3.0], p)


# dyadic coordinates: subtracting the origin is exact, before and after translation
dyadic = st.integers(-400, 400).map(lambda k: k / 8.0)


@settings(max_examples=60, deadline=None)
@given(
    points=st.integers(2, 25).flatmap(lambda n: arrays(np.float64, (n, 3), elements=dyadic)),
    origin=arrays(np.float64, (3,), elements=dyadic),
    shift=arrays(np.float64, (3,), elements=st.integers(-800, 800).map(lambda k: k / 8.0)),
    system=st.sampled_from(SYSTEMS),
)
def test_translating_points_and_origin_keeps_classes(
    points: np.ndarray, origin: np.ndarray, shift: np.ndarray, system: str
) -> None:
    a = classify_steps(points, origin, system, dead_zone=0.3)
    b = classify_steps(points + shift, origin + shift, system, dead_zone=0.3)
    np.testing.assert_array_equal(a, b)


def _margin(points: np.ndarray, step: float, origin: np.ndarray, system: str) -> float:
    """Distance of the classification from its thresholds.

    The dead zone, the number of steps and the vertical axis through the origin
    (where left and right meet).
    """
    pts, _ = resample_arclength(points, step)
    comps = core.step_components(pts, origin, system)
    dz = core.DEAD_ZONE_FRACTION * step
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1).sum() / step
    m = abs(seg - round(seg))
    if not comps.size:
        return m
    mid = 0.5 * (pts[1:] + pts[:-1]) - origin
    axis = float(np.min(np.hypot(mid[:, 0], mid[:, 1])))
    return min(m, axis, float(np.min(np.abs(np.abs(comps) - dz))))


_SUB_ULP_WALK = np.full((20, 3), 2.2e-16)
_SUB_ULP_WALK[3, 1] = 0.0625
_SUB_ULP_WALK[-1, 1] = -1.0


@settings(max_examples=60, deadline=None)
@given(
    walk=st.integers(3, 30).flatmap(
        lambda n: arrays(np.float64, (n, 3), elements=st.floats(-1.0, 1.0))
    ),
    shift=arrays(np.float64, (3,), elements=st.floats(-50.0, 50.0)),
    mode=st.sampled_from(("start", "end", "centroid")),
    system=st.sampled_from(SYSTEMS),
)
# steps below the rounding of the coordinates: at 5 some survive, at 8 none, and the noise
# level estimated from the survivors alone once swallowed the real 0.0625 step
@example(walk=_SUB_ULP_WALK, shift=np.full(3, 3.0), mode="start", system="cylindrical")
def test_translation_invariance_of_path_directions(
    walk: np.ndarray, shift: np.ndarray, mode: str, system: str
) -> None:
    points = np.cumsum(walk, axis=0) + np.array([5.0, 5.0, 5.0])
    step = 0.3
    assume(_margin(points, step, core.resolve_origin(mode, points), system) > 1e-6)
    a = path_directions(points, system=system, step=step, origin=mode)
    b = path_directions(points + shift, system=system, step=step, origin=mode)
    np.testing.assert_array_equal(a.codes, b.codes)
    np.testing.assert_allclose(b.points - shift, a.points, atol=1e-9)


# -- resampling and rate independence --------------------------------------------------------


def test_resample_arclength_steps() -> None:
    p = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    pts, t = resample_arclength(p, 0.5, time=[0.0, 1.0, 3.0])
    np.testing.assert_allclose(pts, [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]])
    np.testing.assert_allclose(t, [0.0, 0.5, 1.0, 2.0, 3.0])
    pts, _ = resample_arclength(p, fraction=0.25)
    assert pts.shape == (5, 2)
    pts, _ = resample_arclength(p, n_steps=4)
    assert pts.shape == (5, 2)
    pts, _ = resample_arclength(p, 0.3)
    assert pts.shape == (7, 2)  # 6 steps of 0.3, the last 0.2 dropped
    # a pause (repeated samples) gives the time of first arrival
    pts, t = resample_arclength([[0, 0], [1, 0], [1, 0], [2, 0]], 1.0, time=[0, 1, 5, 6])
    np.testing.assert_allclose(t, [0, 1, 6])
    with pytest.raises(InputError):
        resample_arclength(p, 0.5, fraction=0.1)
    with pytest.raises(InputError):
        resample_arclength(p)


def test_resample_short_or_empty_paths() -> None:
    pts, t = resample_arclength([[1.0, 2.0, 3.0]] * 4, 0.25)
    assert pts.shape == (1, 3) and t.shape == (1,)
    pts, t = resample_arclength(np.full((3, 2), np.nan), 0.25)
    assert pts.shape == (0, 2) and t.shape == (0,)
    res = path_directions([[1.0, 2.0, 3.0]] * 4, step=0.25)
    assert res.codes.shape == (0,)


def test_scale_free_step_gives_the_same_classes_in_any_unit() -> None:
    s = np.linspace(0.0, 1.0, 400)
    p = np.column_stack([np.cos(3 * s), np.sin(2 * s), s**2])
    a = path_directions(p, fraction=1 / 200, origin="end")
    b = path_directions(p * 25.4, fraction=1 / 200, origin="end")
    assert a.codes.size == 200
    np.testing.assert_array_equal(a.codes, b.codes)


def reach(t: np.ndarray) -> np.ndarray:
    """A reach-and-lift path in inches: a horizontal arc, then a rise, minimum-jerk timing."""
    u = t / t[-1]
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    theta = 1.2 * np.clip(2 * s, 0, 1)
    z = 4.0 * np.clip(2 * s - 1, 0, 1)
    r = 12.0 + 3.0 * np.sin(np.pi * s)
    return np.column_stack([r * np.cos(theta), r * np.sin(theta), z])


@pytest.mark.parametrize("system", SYSTEMS)
def test_counts_do_not_depend_on_the_sampling_rate(system: str) -> None:
    runs = []
    for rate in (100.0, 240.0):
        t = np.arange(0.0, 2.0 + 1e-9, 1.0 / rate)
        runs.append(path_directions(reach(t), system=system, step=0.25, origin="tracker"))
    a, b = runs
    assert abs(a.codes.size - b.codes.size) <= 1
    n = min(a.codes.size, b.codes.size)
    assert np.mean(a.codes[:n] == b.codes[:n]) >= 0.97
    ca = np.bincount(a.codes, minlength=27)
    cb = np.bincount(b.codes, minlength=27)
    assert np.abs(ca - cb).sum() <= 3
    # per-sample classes, by contrast, are dominated by the rate
    per_sample = [
        classify_steps(reach(np.arange(0, 2.0001, 1 / r)), dead_zone=0.01) for r in (100, 240)
    ]
    assert per_sample[1].size > 2 * per_sample[0].size


def test_two_dimensional_paths() -> None:
    s = np.linspace(0.0, 1.0, 100)
    line = np.column_stack([10 - 8 * s, 3 - 2 * s])  # straight to its end point
    res = path_directions(line, origin="end")
    assert res.codes.size == 200  # default: scale-free, 1/200 of the length
    assert names(res.codes, 2) == {"closer"}
    assert ((res.codes >= 0) & (res.codes < 9)).all()


def _thin_reference(p: np.ndarray, spacing: float) -> np.ndarray:
    """The walk of ``thin_path`` written out in Python."""
    keep, last = [0], p[0]
    for i in range(1, p.shape[0] - 1):
        dv = p[i] - last
        if float(dv @ dv) >= spacing * spacing:
            keep.append(i)
            last = p[i]
    return np.asarray([*keep, p.shape[0] - 1])


@settings(deadline=None, max_examples=150)
@given(
    arrays(
        np.float64,
        st.tuples(st.integers(3, 60), st.integers(1, 3)),
        elements=st.floats(-5, 5) | st.just(np.nan),
    ),
    st.floats(0.01, 4.0),
)
def test_thin_path_keeps_the_samples_of_the_walk(p, spacing):
    np.testing.assert_array_equal(core.thin_path(p, spacing), _thin_reference(p, spacing))


def test_thin_path_keeps_every_sample_without_a_spacing():
    p = np.arange(12.0).reshape(6, 2)
    np.testing.assert_array_equal(core.thin_path(p, 0.0), np.arange(6))
    np.testing.assert_array_equal(core.thin_path(p, 100.0), [0, 5])
