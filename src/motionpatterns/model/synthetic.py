"""Data simulated from the task model itself, with the true parameter values.

Used for parameter-recovery validation and benchmarks: the generative process is
the one of :mod:`motionpatterns.model.builder` with fixed hyperparameters.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.model import basis as _basis
from motionpatterns.model.data import BASIS, COUNTS_DIR, COUNTS_ORI, PHASE_BOUNDS, PHASE_EDGE


def simulate_tasks(
    seed: int = 0,
    n_tasks: int = 2,
    n_phases: int = 3,
    n_directions: int | None = 9,
    n_orientations: int | None = 3,
    n_trials: int = 10,
    n_time: int | None = 50,
    n_axes: int = 3,
    mean_count: float = 30.0,
    kappa0: float = 20.0,
    conc_log_mu: float = float(np.log(10.0)),
    conc_log_sd: float = 0.5,
    segments_per_phase: int = 1,
    continuity: str = "C1",
    trial_sd: float = 0.3,
    noise_sd: float = 0.1,
) -> tuple[dict[str, xr.Dataset], dict[str, xr.DataArray]]:
    """Simulate tasks' counts and trajectories from the model.

    Parameters
    ----------
    seed : int
    n_tasks, n_phases, n_trials : int
    n_directions, n_orientations : int or None
        Vocabulary sizes; ``None`` leaves the part out.
    n_time : int or None
        Samples per trial on the normalised time grid; ``None`` leaves the
        trajectory out.
    n_axes : int
    mean_count : float
        Mean number of classified steps per trial and phase.
    kappa0, conc_log_mu, conc_log_sd : float
        Fixed hyperparameters of the count parts.
    segments_per_phase : int
    continuity : {"C1", "C0"}
    trial_sd, noise_sd : float
        RMS trial deviation and noise standard deviation, in units of each
        task's coefficient scale.

    Returns
    -------
    data : dict of str to xarray.Dataset
        One dataset per task, as taken by :class:`~motionpatterns.model.TaskLibrary`.
    truth : dict of str to xarray.DataArray
        True values named and dimensioned like the posterior variables.
    """
    rng = np.random.default_rng(seed)
    tasks = [f"task{g}" for g in range(n_tasks)]
    phases = [f"phase{i}" for i in range(n_phases)]
    trials = [str(r) for r in range(n_trials)]
    data: dict[str, dict[str, xr.DataArray]] = {g: {} for g in tasks}
    truth: dict[str, xr.DataArray] = {}
    all_trials = [f"{g}/{r}" for g in tasks for r in trials]

    for kind, name, fdim, n_feat in (
        ("dir", COUNTS_DIR, dims.DIRECTION, n_directions),
        ("ori", COUNTS_ORI, dims.ORIENTATION, n_orientations),
    ):
        if n_feat is None:
            continue
        feats = [f"{kind}{k}" for k in range(n_feat)]
        base = rng.dirichlet(np.ones(n_feat), size=n_phases)
        theta = np.stack(
            [[rng.dirichlet(kappa0 * base[i]) for i in range(n_phases)] for _ in tasks]
        )
        conc = np.exp(rng.normal(conc_log_mu, conc_log_sd, size=(n_tasks, n_phases)))
        tp = {dims.TASK: tasks, dims.PHASE: phases}
        truth[f"base_{kind}"] = xr.DataArray(
            base, dims=(dims.PHASE, fdim), coords={dims.PHASE: phases, fdim: feats}
        )
        truth[f"theta_{kind}"] = xr.DataArray(
            theta, dims=(dims.TASK, dims.PHASE, fdim), coords={**tp, fdim: feats}
        )
        truth[f"conc_{kind}"] = xr.DataArray(conc, dims=(dims.TASK, dims.PHASE), coords=tp)
        for g, task in enumerate(tasks):
            counts = np.zeros((n_trials, n_phases, n_feat), dtype=np.int64)
            for r in range(n_trials):
                for i in range(n_phases):
                    n = int(rng.poisson(mean_count)) + 1
                    p = rng.dirichlet(np.maximum(conc[g, i] * theta[g, i], 1e-3))
                    counts[r, i] = rng.multinomial(n, p / p.sum())
            data[task][name] = xr.DataArray(
                counts,
                dims=(dims.TRIAL, dims.PHASE, fdim),
                coords={dims.TRIAL: trials, dims.PHASE: phases, fdim: feats},
            )

    if n_time is not None:
        axes = list(dims.AXES_3D[:n_axes]) if n_axes <= 3 else [f"a{j}" for j in range(n_axes)]
        t = np.linspace(0.0, 1.0, n_time)
        nb = _basis.n_basis(n_phases * segments_per_phase, continuity)
        task_coef = np.zeros((n_tasks, n_axes, nb))
        trial_coef = np.zeros((n_tasks * n_trials, n_axes, nb))
        trial_sds = np.zeros((n_tasks, n_axes))
        noise_sds = np.zeros((n_tasks, n_axes))
        for g, task in enumerate(tasks):
            bounds = np.concatenate([[0.0], np.cumsum(rng.dirichlet(np.full(n_phases, 5.0)))])
            bounds[-1] = 1.0
            edges = _basis.segment_edges(bounds, segments_per_phase)
            x = _basis.design(t, edges, continuity)
            coef_scale = rng.uniform(0.5, 2.0, size=n_axes)
            task_coef[g] = rng.normal(0.0, 1.0, size=(n_axes, nb)) * coef_scale[:, None]
            task_coef[g, :, 0] += rng.normal(0.0, 5.0, size=n_axes)
            trial_sds[g] = trial_sd * coef_scale * rng.uniform(0.5, 1.5, size=n_axes)
            noise_sds[g] = noise_sd * coef_scale * rng.uniform(0.5, 1.5, size=n_axes)
            pos = np.zeros((n_trials, n_time, n_axes))
            for r in range(n_trials):
                c = task_coef[g] + trial_sds[g][:, None] * rng.normal(size=(n_axes, nb))
                trial_coef[g * n_trials + r] = c
                pos[r] = x @ c.T + noise_sds[g] * rng.normal(size=(n_time, n_axes))
            data[task][dims.POSITION] = xr.DataArray(
                pos,
                dims=(dims.TRIAL, dims.NTIME, dims.AXIS),
                coords={dims.TRIAL: trials, dims.NTIME: t, dims.AXIS: axes},
            )
            data[task][PHASE_BOUNDS] = xr.DataArray(bounds, dims=(PHASE_EDGE,))
        ta = {dims.TASK: tasks, dims.AXIS: axes}
        truth["traj_task_coef"] = xr.DataArray(
            task_coef, dims=(dims.TASK, dims.AXIS, BASIS), coords=ta
        )
        truth["traj_trial_coef"] = xr.DataArray(
            trial_coef,
            dims=(dims.TRIAL, dims.AXIS, BASIS),
            coords={dims.TRIAL: all_trials, dims.AXIS: axes},
        )
        truth["traj_trial_sd"] = xr.DataArray(trial_sds, dims=(dims.TASK, dims.AXIS), coords=ta)
        truth["traj_noise_sd"] = xr.DataArray(noise_sds, dims=(dims.TASK, dims.AXIS), coords=ta)

    datasets = {g: xr.Dataset(v, attrs={"task": g}) for g, v in data.items()}
    return datasets, truth
