"""The Numba log density's posterior against PyMC's NUTS on the PyTensor graph.

:mod:`motionpatterns.model.density` is what nutpie samples (``TaskLibrary.fit`` with
``sampler="nutpie"``); ``test_density.py`` checks its log density and gradient
pointwise. Here the whole posterior of a small model is compared with one that never
runs that kernel.

The reference is ``pm.sample``, PyMC's own NUTS on the PyTensor graph of
``TaskLibrary._build``. ``nutpie.compile_pymc_model`` of this model took 143 s to
compile (82 s with PyTensor's cache warm) on a 2-core machine; ``pm.sample`` starts in
about 6 s. From a unit mass matrix it spent 56,000 of its 77,000 leapfrog steps tuning
(33 s), so it starts from the kernel's posterior variances instead: 13,000 steps, about
12 s. That estimate weighs as 10 draws and is dropped at the first window switch
(iteration 101 of 300 tuning iterations), and NUTS is exact for any mass matrix: it
speeds up tuning and cannot move the reference's posterior. One process samples both
chains (two were slower). The test takes about 25 s with warm caches and about 105 s
with empty PyTensor and Numba caches.
"""

from __future__ import annotations

from typing import Any

import arviz as az
import numpy as np
import pymc as pm
import pytest
import xarray as xr
from pymc.step_methods.hmc.quadpotential import QuadPotentialDiagAdapt

from motionpatterns.model import TaskLibrary
from motionpatterns.model.data import PackedData
from motionpatterns.model.deterministics import model_quantities
from motionpatterns.model.synthetic import simulate_tasks

#: 2 tasks x 2 phases x 3 directions x 4 trials and one trajectory axis of 10 samples; every
#: branch of the "auto" parameterisations occurs (centred and non-centred theta, conc and trials)
SIMULATION: dict[str, Any] = {
    "n_tasks": 2,
    "n_phases": 2,
    "n_directions": 3,
    "n_orientations": None,
    "n_trials": 4,
    "n_time": 10,
    "n_axes": 1,
    "noise_sd": 0.5,
}
DATA_SEED = 3
KERNEL = {"draws": 2000, "tune": 500, "chains": 2, "check_convergence": False}
REFERENCE = {"draws": 500, "tune": 300, "chains": 2}
#: agreement within this many Monte-Carlo standard errors of the difference: 80 entries,
#: a mean and an sd each; the largest of the 160 z-scores was 2.7 with these seeds, and
#: the reference's errors (about twice the kernel's) dominate
Z_MAX = 5.0


def _library(seed: int = DATA_SEED) -> tuple[TaskLibrary, PackedData, dict[str, xr.Dataset]]:
    data, _ = simulate_tasks(seed=seed, **SIMULATION)
    lib = TaskLibrary(sampler_config=KERNEL, name="reference")
    return lib, lib._pack(data), data


def _sampler_draws(idata: az.InferenceData) -> xr.Dataset:
    """Every variable the sampler drew: the model quantities and the sampler's coordinates."""
    groups = [idata[g] for g in ("posterior", "unconstrained_posterior") if g in idata.groups()]
    return xr.merge(groups, compat="override")


def _reference(
    lib: TaskLibrary, packed: PackedData, kernel: az.InferenceData, seed: int
) -> xr.Dataset:
    """The posterior of the model quantities from ``pm.sample`` on the PyMC model."""
    model = lib._build(packed, None)
    draws = _sampler_draws(kernel)
    columns = []
    for value in model.value_vars:
        name = value.name
        x = draws[name.removesuffix("_log__")].values
        x = np.log(x) if name.endswith("_log__") else x
        columns.append(x.reshape(x.shape[0] * x.shape[1], -1))
    flat = np.concatenate(columns, axis=1)
    with model:
        potential = QuadPotentialDiagAdapt(flat.shape[1], flat.mean(0), flat.var(0), 10)
        trace = pm.sample(
            **REFERENCE,
            cores=1,
            step=pm.NUTS(potential=potential, target_accept=0.9),
            random_seed=seed,
            progressbar=False,
            compute_convergence_checks=False,
            # only the free variables: the trace then compiles no function of the
            # deterministics (their C code took most of a cold start); the model
            # quantities are derived from the free variables as a fit derives them
            var_names=[rv.name for rv in model.free_RVs],
        )
    assert int(trace.sample_stats.diverging.sum()) == 0
    return lib._derive(trace.posterior, packed)


def _moments(post: xr.Dataset) -> list[xr.Dataset]:
    """Posterior mean and sd with their Monte-Carlo standard errors.

    The sd's error is the mean's error of the squared deviations by the delta method
    (``az.mcse(method="sd")`` fails on NumPy 2 where Numba is installed).
    """
    mean, sd = post.mean(("chain", "draw")), post.std(("chain", "draw"))
    var_mcse = az.mcse((post - mean) ** 2, method="mean")
    return [mean, az.mcse(post, method="mean"), sd, var_mcse / (2.0 * sd)]


def _disagreements(a: xr.Dataset, b: xr.Dataset, names: list[str]) -> list[str]:
    """Entries whose posterior mean or sd differ by more than ``Z_MAX`` Monte-Carlo errors."""
    moments_a, moments_b = _moments(a[names]), _moments(b[names])
    out = []
    for name in names:
        mean_a, mcse_a, sd_a, sd_mcse_a = (np.ravel(m[name].values) for m in moments_a)
        mean_b, mcse_b, sd_b, sd_mcse_b = (np.ravel(m[name].values) for m in moments_b)
        floor = 1e-3 * np.maximum(sd_a, sd_b) + 1e-12
        for what, diff, tol in (
            ("mean", np.abs(mean_a - mean_b), Z_MAX * np.hypot(mcse_a, mcse_b) + floor),
            ("sd", np.abs(sd_a - sd_b), Z_MAX * np.hypot(sd_mcse_a, sd_mcse_b) + floor),
        ):
            for k in np.flatnonzero(diff > tol):
                out.append(f"{name}[{k}] {what}: {diff[k]:.4g} > {tol[k]:.4g}")
    return out


@pytest.mark.slow
def test_kernel_posterior_equals_pymc_nuts_posterior() -> None:
    lib, packed, data = _library()
    kernel = lib.fit(data, random_seed=11)
    names = model_quantities(kernel.posterior)
    assert {"theta_dir", "conc_dir", "kappa0_dir", "base_dir", "conc_mu_dir"} <= set(names)
    assert {"traj_task_coef", "traj_trial_sd", "traj_noise_sd"} <= set(names)
    reference = _reference(lib, packed, kernel, seed=12)
    for post in (kernel.posterior, reference):
        assert float(az.rhat(post[names]).to_array().max()) < 1.05
        assert float(az.ess(post[names]).to_array().min()) > 100
    bad = _disagreements(kernel.posterior, reference, names)
    assert not bad, "\n".join(bad)
