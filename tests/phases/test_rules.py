"""The NumPy Savitzky-Golay filter of the segmentation rules against SciPy's."""

from __future__ import annotations

import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import savgol_filter

from motionpatterns.phases.rules import savgol, smooth


@st.composite
def signals(draw: st.DrawFn) -> tuple[np.ndarray, int, int, int, float]:
    order = draw(st.integers(0, 3))
    window = draw(st.integers(order // 2 + 1, 20)) * 2 + 1
    n = draw(st.integers(window, 80))
    shape = (n,) if draw(st.booleans()) else (n, draw(st.integers(1, 3)))
    x = draw(hnp.arrays(np.float64, shape, elements=st.floats(-1e3, 1e3)))
    return x, window, order, draw(st.integers(0, order)), draw(st.sampled_from([0.01, 1.0, 2.5]))


@settings(deadline=None, max_examples=300)
@given(case=signals())
def test_savgol_equals_scipys(case) -> None:
    x, window, order, deriv, delta = case
    expected = savgol_filter(x, window, order, deriv=deriv, delta=delta, axis=0, mode="interp")
    got = savgol(x, window, order, deriv=deriv, delta=delta)
    assert got.shape == x.shape
    scale = (1.0 + np.abs(x).max()) / delta**deriv
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * scale)


def test_smooth_of_a_parabola_and_its_derivatives_is_exact() -> None:
    t = np.arange(0.0, 2.0, 0.01)
    x = np.stack([3.0 * t**2 - t + 2.0, -(t**2)], axis=1)
    np.testing.assert_allclose(smooth(x, 0.01, 0.2), x, atol=1e-9)
    np.testing.assert_allclose(smooth(x, 0.01, 0.2, 1), np.stack([6 * t - 1, -2 * t], 1), atol=1e-7)
    np.testing.assert_allclose(smooth(x, 0.01, 0.2, 2)[:, 0], 6.0, atol=1e-5)


def test_an_even_or_too_long_window_is_refused() -> None:
    with pytest.raises(ValueError, match="odd"):
        savgol(np.zeros(10), 4, 2)
    with pytest.raises(ValueError, match="at most 10"):
        savgol(np.zeros(10), 11, 2)
