"""A small synthetic multi-sensor trial builder for the phase tests."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from motionpatterns import dims

DURATIONS = {
    "pick_and_place": {
        "reach": 1.0,
        "load": 0.35,
        "lift": 0.55,
        "transport": 1.3,
        "release": 0.4,
        "return": 1.0,
    },
    "pick_and_lift": {
        "reach": 1.0,
        "load": 0.35,
        "lift": 0.55,
        "hold": 1.6,
        "release": 0.4,
        "return": 1.0,
    },
    "push_and_slide": {"reach": 1.0, "load": 0.35, "slide": 1.1, "release": 0.4, "return": 1.0},
}


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile from 0 to 1 over u in [0, 1] (clipped outside)."""
    u = np.clip(u, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def build_trial(
    task: str = "pick_and_place",
    seed: int = 0,
    rate_hz: float = 120.0,
    jitter: float = 0.15,
    force_noise: float = 0.02,
    pos_noise: float = 0.004,
) -> xr.Dataset:
    """A trial with finger, tactile and object sensors and its true phases."""
    rng = np.random.default_rng(seed)
    d = {k: v * (1 + jitter * rng.uniform(-1, 1)) for k, v in DURATIONS[task].items()}
    names = list(d)
    edges = np.concatenate([[0.0], np.cumsum(list(d.values()))])
    t = np.arange(0.0, edges[-1], 1 / rate_hz)
    n = t.size
    start = dict(zip(names, edges[:-1], strict=True))
    end = dict(zip(names, edges[1:], strict=True))

    def ramp(name: str) -> np.ndarray:
        return min_jerk((t - start[name]) / (end[name] - start[name]))

    grip = 4.0 + rng.uniform(-0.5, 0.5)
    force = grip * ramp("load") * (1 - ramp("release"))
    obj = np.zeros((n, 3))
    obj0 = np.array([0.0, 10.0, 0.0])
    if task == "pick_and_place":
        h = 4.0
        obj[:, 2] = h * ramp("lift") - h * min_jerk(
            (t - start["transport"] - 0.6 * d["transport"]) / (0.4 * d["transport"])
        )
        obj[:, 0] = -10.0 * ramp("transport")
    elif task == "pick_and_lift":
        h = 7.0
        lower0 = start["hold"] + 0.55 * d["hold"]
        obj[:, 2] = h * ramp("lift") - h * min_jerk((t - lower0) / (end["hold"] - lower0))
    else:
        obj[:, 0] = 6.0 * ramp("slide")
        obj[:, 1] = 6.0 * ramp("slide")
    obj += obj0
    hand0 = np.array([0.0, -8.0, 3.0])
    grasp = obj0 + np.array([0.0, 0.0, 1.0])
    hand = hand0 + (grasp - hand0) * ramp("reach")[:, None]
    held = (t >= start["load"]) & (t < end["release"])
    hand[held] = obj[held] + np.array([0.0, 0.0, 1.0])
    after = t >= end["release"]
    final = obj[-1] + np.array([0.0, 0.0, 1.0])
    hand[after] = final + (hand0 - final) * ramp("return")[after, None]
    offsets = np.array([[-0.8, 0, 0], [0.8, 0.3, 0], [0.8, -0.3, 0], [0.7, -0.8, 0]])
    fingers = hand[:, None, :] + offsets[None] + pos_noise * rng.standard_normal((n, 4, 3))
    share = np.array([0.35, 0.25, 0.2, 0.1, 0.05, 0.05])
    tactile = np.clip(
        force[:, None] * share[None] + force_noise * rng.standard_normal((n, 6)), 0, None
    )
    code = np.searchsorted(edges[1:], t, side="right").clip(0, len(names) - 1).astype(np.int16)
    ds = xr.Dataset(
        {
            dims.FINGER_POSITION: ((dims.TIME, dims.FINGER, dims.AXIS), fingers, {"units": "in"}),
            dims.TACTILE_FORCE: ((dims.TIME, dims.REGION), tactile, {"units": "N"}),
            dims.OBJECT_POSITION: (
                (dims.TIME, dims.AXIS),
                obj + pos_noise * rng.standard_normal((n, 3)),
                {"units": "in"},
            ),
            dims.PHASE_TRUE: (
                (dims.TIME,),
                code,
                {"flag_values": np.arange(len(names)), "flag_meanings": " ".join(names)},
            ),
            dims.PHASE_START_TRUE: ((dims.PHASE,), edges[:-1], {"units": "s"}),
            dims.PHASE_END_TRUE: ((dims.PHASE,), edges[1:], {"units": "s"}),
        },
        coords={
            dims.TIME: t,
            dims.FINGER: list(dims.FINGERS),
            dims.AXIS: list(dims.AXES_3D),
            dims.REGION: list(dims.REGIONS),
            dims.PHASE: names,
        },
        attrs={"task": task, "subject": "s1", "trial_id": str(seed), "format_version": "1"},
    )
    return ds


@pytest.fixture
def make_trial():
    """The synthetic trial builder :func:`build_trial`."""
    return build_trial
