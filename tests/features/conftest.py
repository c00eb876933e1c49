"""Synthetic trials and feature Datasets for the feature tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import xarray as xr

from motionpatterns import dims
from motionpatterns.features import core
from motionpatterns.features.dataset import POINT_NTIME, POINT_POSITION, POINT_TIME, categorical
from motionpatterns.io.format import FORMAT_VERSION

PHASES = ("reach", "load", "lift", "transport", "release")


def fingertip_plane(
    centre: np.ndarray, tilt_deg: np.ndarray, spread: float = 1.0
) -> dict[str, np.ndarray]:
    """Thumb, index, middle and ring tips (n, 3): a plane through ``centre``, tilted about x."""
    a = np.deg2rad(np.asarray(tilt_deg, dtype=float))
    along = np.stack([np.ones_like(a), np.zeros_like(a), np.zeros_like(a)], axis=-1)
    across = np.stack([np.zeros_like(a), np.cos(a), np.sin(a)], axis=-1)
    c = np.asarray(centre, dtype=float)
    return {
        "thumb": c - spread * across,
        "index": c - spread * along,
        "middle": c + spread * across,
        "ring": c + spread * along,
    }


def multi_sensor_trial(
    time: np.ndarray,
    centre: np.ndarray,
    tilt_deg: np.ndarray | float = 0.0,
    *,
    trial_id: str = "0",
    phase: np.ndarray | None = None,
) -> xr.Dataset:
    """A trial with fingertip positions only (inches); the hand follows ``centre``."""
    tilt = np.broadcast_to(np.asarray(tilt_deg, dtype=float), time.shape)
    tips = fingertip_plane(centre, tilt)
    # shift so that the grasp centre (thumb, index, middle mean) is ``centre``
    grasp = (tips["thumb"] + tips["index"] + tips["middle"]) / 3.0
    fp = np.stack([tips[f] - grasp + centre for f in dims.FINGERS], axis=1)
    ds = xr.Dataset(
        {
            dims.FINGER_POSITION: (
                (dims.TIME, dims.FINGER, dims.AXIS),
                fp,
                {"units": "in"},
            )
        },
        coords={
            dims.TIME: (dims.TIME, time, {"units": "s"}),
            dims.FINGER: list(dims.FINGERS),
            dims.AXIS: list(dims.AXES_3D),
        },
        attrs={
            "task": "pick_place",
            "subject": "s1",
            "trial_id": trial_id,
            "format_version": FORMAT_VERSION,
        },
    )
    if phase is not None:
        ds[dims.PHASE_TRUE] = xr.DataArray(
            phase.astype(np.int8),
            dims=(dims.TIME,),
            attrs={"flag_values": np.arange(len(PHASES)), "flag_meanings": " ".join(PHASES)},
        )
    return ds


def features_from_codes(
    direction: np.ndarray, phase: np.ndarray, *, trial_id: str = "0", ndim: int = 3
) -> xr.Dataset:
    """A feature Dataset like ``trial_features`` output built from codes directly."""
    n = len(direction)
    pos = np.column_stack([np.arange(n, dtype=float)] * ndim)
    t = np.arange(1, n + 1, dtype=float) / 10.0
    coords = {
        dims.STEP: np.arange(n),
        dims.AXIS: list(dims.AXES_3D[:ndim]),
        POINT_POSITION: ((dims.STEP, dims.AXIS), pos),
        POINT_TIME: (dims.STEP, t),
        POINT_NTIME: (dims.STEP, t / t[-1] if n else t),
    }
    vocab = core.direction_vocabulary(ndim)
    ds = xr.Dataset(
        {
            dims.DIRECTION: categorical(direction, vocab, dim=dims.STEP, name=dims.DIRECTION),
            dims.PHASE: categorical(phase, PHASES, dim=dims.STEP, name=dims.PHASE),
        },
        coords=coords,
    )
    ds.attrs["trial_id"] = trial_id
    return ds


@pytest.fixture
def make_trial() -> Callable[..., xr.Dataset]:
    """Builder of multi-sensor trials, see :func:`multi_sensor_trial`."""
    return multi_sensor_trial


@pytest.fixture
def make_features() -> Callable[..., xr.Dataset]:
    """Builder of feature Datasets from codes, see :func:`features_from_codes`."""
    return features_from_codes


@pytest.fixture
def plane() -> Callable[..., dict[str, np.ndarray]]:
    """Builder of fingertip planes, see :func:`fingertip_plane`."""
    return fingertip_plane
