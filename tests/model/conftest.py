"""Fixtures of the model tests: a compile cache inside the project."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

_CACHE = Path(__file__).resolve().parents[2] / ".cache"

# PyTensor reads its flags when first imported, so they are set at collection time.
if "base_compiledir" not in os.environ.get("PYTENSOR_FLAGS", ""):
    _flags = os.environ.get("PYTENSOR_FLAGS", "")
    os.environ["PYTENSOR_FLAGS"] = ",".join(
        f for f in (_flags, f"base_compiledir={_CACHE / 'pytensor'}") if f
    )


@pytest.fixture(scope="module", autouse=True)
def compile_cache() -> Path:
    """The PyTensor compile folder (set from the project's ``.cache`` if unset)."""
    import pytensor

    path = Path(pytensor.config.base_compiledir)
    path.mkdir(parents=True, exist_ok=True)
    return path


#: sampler of the tests: one compilation, then the cached compiled model per seed
SAMPLER = "nutpie"
SEEDS = (0, 1, 2)
#: every draw kept: these fits check recovery, where thinning would only lose information
SMALL = {"draws": 300, "thin": 1, "tune": 300, "chains": 2, "check_convergence": False}


@pytest.fixture(scope="session")
def recovery_fits():
    """Fits of data simulated from the model (2 tasks x 3 phases x 9 directions x 10 trials).

    Returns a list of ``(library, truth)`` for each seed of :data:`SEEDS`.
    """
    from motionpatterns.model import TaskLibrary
    from motionpatterns.model.synthetic import simulate_tasks

    fits = []
    for seed in SEEDS:
        data, truth = simulate_tasks(seed=seed, n_time=40)
        lib = TaskLibrary(sampler_config={"sampler": SAMPLER, **SMALL}, name=f"sim{seed}")
        lib.fit(data, random_seed=seed)
        fits.append((lib, truth))
    return fits


@pytest.fixture(scope="session")
def small_model_file(tmp_path_factory) -> Path:
    """A small saved model: the closed-form posterior (8 draws) of simulated tasks."""
    from motionpatterns.model import TaskLibrary
    from motionpatterns.model.fast import fit_fast
    from motionpatterns.model.synthetic import simulate_tasks

    data, _ = simulate_tasks(seed=0, n_trials=3, n_time=10)
    idata, packed = fit_fast(data, random_seed=0, config={"draws": 8})
    model = TaskLibrary(name="small")
    model._idata, model._packed = idata, packed
    return model.save(tmp_path_factory.mktemp("small") / "small.nc")
