"""The online tracker equals the batch classification and is fast per update."""

from __future__ import annotations

import time

import numpy as np
import pytest

from motionpatterns.io import load_any
from motionpatterns.recognize.classify import classify, trial_counts
from motionpatterns.recognize.library import MotionLibrary
from motionpatterns.recognize.online import OnlineTracker


@pytest.fixture(scope="module")
def setup(embedded_dir):
    trials = load_any(embedded_dir)
    train = {}
    for t in trials:
        if not t.attrs["trial_id"].endswith("t07"):
            train.setdefault(t.attrs["task"], []).append(t)
    lib = MotionLibrary(trajectory=False, method="fast").fit(train, random_seed=0)
    test = [t for t in trials if t.attrs["trial_id"].endswith("t07")]
    return lib, test


def test_online_after_the_whole_trial_equals_batch(setup):
    lib, test = setup
    tracker = OnlineTracker(lib)
    for trial in test[::3]:
        online = tracker.run(trial_counts(lib, trial))
        batch = classify(lib, trial).beliefs.values
        np.testing.assert_allclose(online, batch, rtol=1e-10, atol=1e-12)
        assert np.allclose(online.sum(axis=1), 1.0)


def _synthetic_library(n_tasks: int, rng) -> MotionLibrary:
    """A fast-posterior library of many tasks from synthetic counts (6 phases, 27 classes)."""
    import xarray as xr

    from motionpatterns import dims
    from motionpatterns.model import TaskLibrary
    from motionpatterns.model.fast import fit_fast

    phases = [f"p{i}" for i in range(6)]
    data = {}
    for g in range(n_tasks):
        theta = rng.dirichlet(np.full(27, 0.3), size=6)
        counts = np.stack([[rng.multinomial(30, th) for th in theta] for _ in range(7)])
        data[f"task{g:02d}"] = xr.Dataset(
            {
                "counts_dir": xr.DataArray(
                    counts,
                    dims=(dims.TRIAL, dims.PHASE, dims.DIRECTION),
                    coords={
                        dims.TRIAL: [f"r{i}" for i in range(7)],
                        dims.PHASE: phases,
                        dims.DIRECTION: [f"c{i}" for i in range(27)],
                    },
                )
            }
        )
    lib = MotionLibrary(trajectory=False, method="fast")
    lib.model_ = TaskLibrary(name="synthetic")
    # as many draws as the tracker uses
    lib.model_._idata, lib.model_._packed = fit_fast(data, random_seed=0, config={"draws": 200})
    lib.task_phases_ = dict.fromkeys(data, phases)
    lib.phases_ = phases
    return lib


def test_update_latency_with_30_tasks(rng):
    lib = _synthetic_library(30, rng)
    tracker = OnlineTracker(lib, max_draws=200)
    x = np.zeros(27)
    x[[1, 4, 9]] = [12, 5, 3]
    step = {t: {"dir": x} for t in lib.tasks}
    times = []
    for _ in range(60):
        tracker.reset()
        t0 = time.perf_counter()
        tracker.update(step)
        times.append(time.perf_counter() - t0)
    assert np.allclose(tracker.beliefs.sum(), 1.0)
    # the fastest of 50 updates: the cost of the arithmetic, not of other work on the
    # machine (about 1 ms with 200 draws on an idle core, 2.2 ms measured in CI beside a
    # worker compiling C); the bound catches a per-task Python or xarray path (50-100 ms)
    assert np.min(times[10:]) < 5e-3
