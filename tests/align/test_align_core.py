"""NumPy layer of the DTW alignment."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from tslearn.metrics import dtw_path, itakura_mask, sakoe_chiba_mask

from motionpatterns.align import core
from motionpatterns.errors import InputError

series = st.integers(1, 25).flatmap(
    lambda n: st.integers(1, 3).flatmap(
        lambda d: hnp.arrays(
            np.float64, (n, d), elements=st.floats(-100, 100, allow_nan=False, width=64)
        )
    )
)


@settings(max_examples=40, deadline=None)
@given(series)
def test_self_dtw_is_identity(x):
    path, dist = core.warping_path(x, x)
    n = x.shape[0]
    np.testing.assert_array_equal(path, np.column_stack([np.arange(n), np.arange(n)]))
    assert dist == 0.0


@settings(max_examples=20, deadline=None)
@given(series)
def test_self_derivative_dtw_is_identity(x):
    path, dist = core.warping_path(x, x, derivative=True, band="sakoe_chiba", radius=2)
    assert dist == 0.0
    np.testing.assert_array_equal(path[:, 0], path[:, 1])


def test_matches_tslearn():
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(40, 3)).cumsum(0), rng.normal(size=(55, 3)).cumsum(0)
    path, dist = core.warping_path(x, y)
    ref_path, ref_dist = dtw_path(x, y)
    np.testing.assert_array_equal(path, np.array(ref_path))
    assert dist == pytest.approx(ref_dist, rel=1e-12)
    assert path.dtype.kind == "i" and path.shape[1] == 2


@pytest.mark.parametrize("n,m", [(60, 60), (50, 70), (80, 55)])
def test_sakoe_chiba_band_is_respected(n, m, curve):
    x = curve(np.linspace(0, 1, n) ** 2.5)
    y = curve(np.linspace(0, 1, m))
    free, _ = core.warping_path(x, y)
    path, _ = core.warping_path(x, y, band="sakoe_chiba", radius=3)
    mask = sakoe_chiba_mask(n, m, radius=3)
    assert mask[path[:, 0], path[:, 1]].all()
    if n == m:
        assert np.abs(path[:, 0] - path[:, 1]).max() <= 3
        assert np.abs(free[:, 0] - free[:, 1]).max() > 3  # the band did change the path


def test_itakura_band_is_respected(curve):
    x = curve(np.linspace(0, 1, 60) ** 2.5)
    y = curve(np.linspace(0, 1, 60))
    path, _ = core.warping_path(x, y, band="itakura", slope=1.5)
    assert itakura_mask(60, 60, max_slope=1.5)[path[:, 0], path[:, 1]].all()
    with pytest.raises(InputError, match="unfeasible"):
        core.warping_path(x[:10], y, band="itakura", slope=1.5)


def test_band_options_checked():
    x = np.zeros((5, 1))
    with pytest.raises(InputError, match="radius"):
        core.warping_path(x, x, radius=2)
    with pytest.raises(InputError, match="unknown band"):
        core.warping_path(x, x, band="diagonal")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="NaN"):
        core.warping_path(np.full((3, 1), np.nan), x)
    with pytest.raises(InputError, match="channels"):
        core.warping_path(np.zeros((3, 2)), x)
    assert core.dtw_options("sakoe_chiba", None, 2.0, 95, 40)["sakoe_chiba_radius"] == 10


def test_derivative_estimate():
    x = np.arange(10.0)[:, None] ** 2
    d = core.derivative_estimate(x)
    np.testing.assert_allclose(d[1:-1, 0], 2.0 * np.arange(1, 9) - 0.5, 1e-12)
    assert d[0, 0] == d[1, 0] and d[-1, 0] == d[-2, 0]
    np.testing.assert_array_equal(core.derivative_estimate(x + 7.0), d)


def test_normalise_pools_trials():
    rng = np.random.default_rng(0)
    xs = [rng.normal([1.0, 100.0], [2.0, 50.0], size=(n, 2)) for n in (30, 50)]
    out, mean, std = core.normalise(xs, return_stats=True)
    pooled = np.concatenate(out)
    np.testing.assert_allclose(pooled.mean(0), 0.0, atol=1e-12)
    np.testing.assert_allclose(pooled.std(0), 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.concatenate(xs), pooled * std + mean, rtol=1e-12)
    const = core.normalise([np.ones((4, 1)), 3 * np.ones((4, 1))])
    np.testing.assert_allclose(np.concatenate(const).ravel(), [-1] * 4 + [1] * 4)


def test_medoid_index(curve):
    base = curve(np.linspace(0, 1, 50))
    xs = [base + c for c in (-1.0, -0.5, 0.0, 0.5, 3.0)]
    assert core.medoid_index(xs) == 2
    # subsample of evenly spaced candidates
    np.testing.assert_array_equal(core.candidate_indices(10, 4), [0, 3, 6, 9])
    assert core.medoid_index(xs, max_candidates=2) in (0, 4)


def test_dba_reference_of_copies_is_the_series(curve):
    x = curve(np.linspace(0, 1, 40))
    bary = core.dba_reference([x, x, x], max_iter=5)
    np.testing.assert_allclose(bary, x, atol=1e-10)
    bary = core.dba_reference([x, x[::2]], size=30, band="sakoe_chiba", radius=8)
    assert bary.shape == (30, 3)


def test_warp_and_grid_functions():
    path = np.array([[0, 0], [1, 0], [2, 1], [3, 1], [4, 2]])
    np.testing.assert_allclose(core.warp_index(path, 3), [0.5, 2.5, 4.0])
    np.testing.assert_allclose(core.warp_time(path, np.arange(5) * 0.1, 3), [0.05, 0.25, 0.4])
    vals = np.array([[0.0, 1.0], [2.0, np.nan], [4.0, 1.0], [6.0, 3.0], [8.0, 5.0]])
    np.testing.assert_allclose(core.warp(vals, path, 3), [[1.0, 1.0], [5.0, 2.0], [8.0, 5.0]])
    flags = np.array([False, True, False, False, True])
    np.testing.assert_array_equal(core.warp(flags, path, 3), [True, False, True])
    codes = np.array([3, 1, 1, 2, 2])
    # ties go to the sample nearest the mean matched index (halves upward)
    np.testing.assert_array_equal(core.warp(codes, path, 3), [1, 2, 2])
    path3 = np.array([[0, 0], [1, 0], [2, 0], [3, 1]])
    np.testing.assert_array_equal(core.warp(np.array([5, 5, 7, 1]), path3, 2), [5, 1])
    np.testing.assert_array_equal(core.warp(np.array(list("abcde")), path, 3), ["b", "d", "e"])
    back = core.unwarp(np.array([10.0, 20.0, 30.0]), path, 5)
    np.testing.assert_allclose(back, [10, 10, 20, 20, 30])
    with pytest.raises(InputError, match="path"):
        core.warp(vals, path, 4)


def test_warp_recovers_known_warp(curve):
    n = m = 200
    ref = curve(np.linspace(0, 1, m))
    u = np.linspace(0, 1, n)
    trial = curve(u**1.5)
    path, _ = core.warping_path(trial, ref)
    idx = core.warp_index(path, m)
    expected = (n - 1) * np.linspace(0, 1, m) ** (1 / 1.5)
    assert np.sqrt(np.mean((idx - expected) ** 2)) < 2.0
    # warping the trial onto the reference reproduces the reference
    np.testing.assert_allclose(core.warp(trial, path, m), ref, atol=0.15)


def test_paths_to_reference_threads_match_serial(curve):
    xs = [curve(np.linspace(0, 1, n) ** p) for n, p in ((30, 1.0), (40, 1.3), (35, 0.8))]
    p1, d1 = core.paths_to_reference(xs, xs[0])
    p2, d2 = core.paths_to_reference(xs, xs[0], n_jobs=2)
    for a, b in zip(p1, p2, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(d1, d2)


def test_resample():
    x = np.arange(5.0)[:, None]
    np.testing.assert_allclose(core.resample(x, 9)[:, 0], np.arange(9) / 2)
    assert core.resample(x, 5) is not x


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(0.05, 1.0), min_size=2, max_size=5),
    st.lists(st.floats(0.05, 1.0), min_size=2, max_size=5),
)
def test_phase_registration_puts_each_phase_start_on_its_bound(widths, target):
    n = min(len(widths), len(target))
    t = np.linspace(1.0, 1.0 + sum(widths[:n]), 200)
    starts = 1.0 + np.concatenate([[0.0], np.cumsum(widths[: n - 1])])
    ends = np.append(starts[1:], t[-1])
    bounds = np.concatenate([[0.0], np.cumsum(target[:n])]) / sum(target[:n])
    m = 401
    at = core.phase_registration(t, starts, bounds, m)
    u = np.linspace(0.0, 1.0, m)
    # normalised time u in phase i is the instant at the same share of the trial's phase i
    i = np.clip(np.searchsorted(bounds, u, side="right") - 1, 0, n - 1)
    share = (u - bounds[i]) / (bounds[i + 1] - bounds[i])
    np.testing.assert_allclose(at, starts[i] + share * (ends[i] - starts[i]), atol=1e-9)
    assert at[0] == t[0] and at[-1] == t[-1] and np.all(np.diff(at) >= 0)


def test_mean_phase_bounds_stay_increasing_where_a_phase_collapses():
    times = [np.linspace(0.0, 2.0, 11), np.linspace(5.0, 6.0, 11)]
    starts = [np.array([0.0, 0.5, 1.0]), np.array([5.0, 5.5, 5.5])]
    bounds = core.mean_phase_bounds(times, starts)
    np.testing.assert_allclose(bounds, [0.0, 0.375, 0.5, 1.0])
    collapsed = core.mean_phase_bounds(times[:1], [np.array([0.0, 1.0, 1.0])])
    assert np.all(np.diff(collapsed) > 0)
