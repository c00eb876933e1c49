"""Parameter recovery: 94% HDIs of data simulated from the model cover the truth."""

from __future__ import annotations

import arviz as az
import numpy as np
import pytest
import xarray as xr

pytestmark = pytest.mark.slow


def _coverage(fits, names: list[str]) -> tuple[float, int]:
    hits, total = 0, 0
    for lib, truth in fits:
        for name in names:
            hdi = az.hdi(lib.posterior[[name]], hdi_prob=0.94)[name]
            low = hdi.sel(hdi="lower", drop=True)
            high = hdi.sel(hdi="higher", drop=True)
            low, high, true = xr.align(low, high, truth[name], join="inner")
            inside = (low <= true) & (true <= high)
            hits += int(inside.sum())
            total += int(inside.size)
    return hits / total, total


@pytest.mark.parametrize(
    "names",
    [
        pytest.param(["theta_dir", "conc_dir"], id="direction"),
        pytest.param(["theta_ori", "conc_ori"], id="orientation"),
        pytest.param(
            ["traj_task_coef", "traj_trial_coef", "traj_trial_sd", "traj_noise_sd"],
            id="trajectory",
        ),
    ],
)
def test_hdi_coverage(recovery_fits, names: list[str]) -> None:
    cover, total = _coverage(recovery_fits, names)
    assert total > 50
    print(f"coverage {names[0]}: {cover:.3f} of {total}")
    assert 0.85 <= cover <= 0.99, f"coverage {cover:.3f} of {total} parameters"


def test_generalized_trajectory_close_to_truth(recovery_fits) -> None:
    from motionpatterns.model import basis

    lib, truth = recovery_fits[0]
    curve = lib.generalized_trajectory(ntime=21).mean(("chain", "draw"))
    for g, task in enumerate(lib.tasks):
        edges = basis.segment_edges(lib.packed.phase_bounds[g], 1)
        true = basis.design(np.linspace(0, 1, 21), edges) @ truth["traj_task_coef"].values[g].T
        spread = truth["traj_trial_sd"].values[g] * 3 + 0.1
        assert np.all(np.abs(curve.sel(task=task).values - true) < spread)
