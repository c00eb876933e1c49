"""Hand orientation from the index, middle and ring fingertips."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from motionpatterns.errors import InputError
from motionpatterns.features.core import MISSING, ORIENTATIONS, hand_normal, orientation_codes
from motionpatterns.features.dataset import flag_meanings, sample_orientations


def test_vocabulary() -> None:
    assert ORIENTATIONS == ("top", "intermediate", "side")


def test_plane_rotated_from_horizontal_to_vertical(plane: Callable[..., dict]) -> None:
    tilt = np.array([0.0, 10.0, 25.0, 35.0, 45.0, 55.0, 65.0, 80.0, 90.0, 120.0, 170.0])
    tips = plane(np.array([5.0, 2.0, 3.0]), tilt)
    codes = orientation_codes(tips["index"], tips["middle"], tips["ring"])
    got = [ORIENTATIONS[c] for c in codes]
    assert got == ["top"] * 3 + ["intermediate"] * 3 + ["side"] * 3 + ["side", "top"]


def test_thresholds_are_configurable(plane: Callable[..., dict]) -> None:
    tips = plane(np.zeros(3), np.array([35.0, 50.0, 75.0]))
    codes = orientation_codes(tips["index"], tips["middle"], tips["ring"], top_deg=40, side_deg=70)
    assert [ORIENTATIONS[c] for c in codes] == ["top", "intermediate", "side"]
    with pytest.raises(InputError):
        orientation_codes(tips["index"], tips["middle"], tips["ring"], top_deg=70, side_deg=40)


def test_degenerate_planes_are_missing() -> None:
    i = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [1.0, 1.0, 1.0]])
    m = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    r = np.array([[2.0, 0.0, 0.0], [2.0, 2.0, 2.0], [0.0, 1.0, 0.0], [1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(orientation_codes(i, m, r), [MISSING] * 4)
    assert np.isnan(hand_normal(i, m, r)).all()


@settings(max_examples=50, deadline=None)
@given(
    tips=arrays(np.float64, (3, 3), elements=st.floats(-20.0, 20.0)),
    shift=arrays(np.float64, (3,), elements=st.floats(-50.0, 50.0)),
)
def test_normal_is_unit_and_orientation_ignores_its_sign_and_translation(
    tips: np.ndarray, shift: np.ndarray
) -> None:
    i, m, r = tips
    a, b = m - i, r - i
    longest = max(a @ a, b @ b, (r - m) @ (r - m))
    assume(np.linalg.norm(np.cross(a, b)) > 1e-2 * longest)  # clearly not collinear
    # and not so small that the shift rounds it away (a plane of 1e-55 moved by 1)
    assume(np.sqrt(longest) > 1e-6 * (1.0 + np.abs(tips).max() + np.abs(shift).max()))
    n = hand_normal(i, m, r)
    np.testing.assert_allclose(np.linalg.norm(n), 1.0)
    np.testing.assert_allclose(n @ (m - i), 0.0, atol=1e-9 * (1 + np.abs(m - i).max()))
    c = np.abs(n[2])
    near = min(abs(c - np.cos(np.pi / 6)), abs(c - np.cos(np.pi / 3)))
    if near > 1e-6:
        assert orientation_codes(i, m, r) == orientation_codes(r, m, i)  # normal flipped
        assert orientation_codes(i, m, r) == orientation_codes(i + shift, m + shift, r + shift)


def test_sample_orientations_on_a_trial(make_trial: Callable[..., object]) -> None:
    t = np.linspace(0.0, 1.0, 91)
    centre = np.column_stack([10 + t, 0 * t, 2 + 0 * t])
    ds = make_trial(t, centre, tilt_deg=90.0 * t)
    da = sample_orientations(ds["finger_position"])
    assert da.dims == ("time",) and da.dtype == np.int8
    assert flag_meanings(da) == ORIENTATIONS
    names = [ORIENTATIONS[c] for c in da.values]
    assert names[0] == "top" and names[-1] == "side"
    assert names.index("intermediate") < names.index("side")
    assert "intermediate" in names
