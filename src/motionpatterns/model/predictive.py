"""The posterior predictive of the training data, drawn with NumPy from the posterior.

For each posterior draw and each training trial ``r`` of task ``g``:

* **counts**, in each phase ``i`` with ``n_ri`` steps: ``p ~ Dirichlet(conc_gi *
  theta_gi)``, ``counts ~ Multinomial(n_ri, p)`` (the model's
  Dirichlet-multinomial, drawn as its two stages);
* **positions**, at the trial's observed times: ``X beta_r`` plus noise
  ``Normal(0, s_noise)`` or, with the Student-t likelihood,
  ``s_noise * StudentT(nu)``. ``beta_r`` is the draw of the trial's own
  coefficients where the posterior has them (``traj_trial_coef``: a NUTS fit),
  else ``beta_g + s_trial * N(0, I)`` (a closed-form posterior, which does not
  keep the trials' coefficients: the replicate of a new trial of the task).

Drawn from the posterior's quantities rather than by PyMC's forward sampling,
which would draw anew every variable whose sampler coordinates a trace lacks
(every closed-form posterior) and would give a task added with fixed shared
hyperparameters the library's sampled ones.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from motionpatterns import dims
from motionpatterns.model.data import COUNT_KINDS, OBS, PackedData


def _draws(post: xr.Dataset, name: str, *rest: str) -> NDArray[np.float64]:
    """(chain, draw, *rest) values of a posterior variable."""
    return np.asarray(post[name].transpose("chain", "draw", *rest).values, dtype=np.float64)


def replicate_counts(
    theta: NDArray, conc: NDArray, totals: NDArray, task_of_trial: NDArray, rng: np.random.Generator
) -> NDArray[np.int64]:
    """Dirichlet-multinomial replicates of every trial's counts.

    Parameters
    ----------
    theta : ndarray, (chain, draw, task, phase, feature)
    conc : ndarray, (chain, draw, task, phase)
    totals : ndarray of int, (trial, phase)
    task_of_trial : ndarray of int, (trial,)
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of int, (chain, draw, trial, phase, feature)
    """
    alpha = conc[:, :, task_of_trial, :, None] * theta[:, :, task_of_trial]
    g = rng.standard_gamma(np.maximum(alpha, 1e-300))
    total = g.sum(axis=-1, keepdims=True)
    # a draw whose Gamma variates all underflow: the row's theta itself
    p = np.where(total > 0, g / np.where(total > 0, total, 1.0), theta[:, :, task_of_trial])
    p = p / p.sum(axis=-1, keepdims=True)
    n = np.broadcast_to(totals, p.shape[:-1])
    return np.asarray(rng.multinomial(n, p), dtype=np.int64)


def replicate_positions(
    coef: NDArray,
    noise_sd: NDArray,
    design: NDArray,
    trial_of_obs: NDArray,
    task_of_obs: NDArray,
    nu: float | None,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Replicated positions of every observed sample.

    Parameters
    ----------
    coef : ndarray, (chain, draw, trial, axis, basis)
        Each trial's curve coefficients under each draw.
    noise_sd : ndarray, (chain, draw, task, axis)
    design : ndarray, (obs, basis)
        Each sample's basis row on its task's edges.
    trial_of_obs, task_of_obs : ndarray of int, (obs,)
    nu : float or None
        Degrees of freedom of Student-t noise; ``None``: normal noise.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, (chain, draw, obs, axis)
    """
    mean = np.einsum("ob,cdoab->cdoa", design, coef[:, :, trial_of_obs])
    shape = mean.shape
    eps = rng.standard_normal(shape) if nu is None else rng.standard_t(nu, size=shape)
    return np.asarray(mean + noise_sd[:, :, task_of_obs] * eps, dtype=np.float64)


def posterior_predictive(
    post: xr.Dataset,
    packed: PackedData,
    design: NDArray | None,
    nu: float | None,
    rng: np.random.Generator,
) -> xr.Dataset:
    """The ``posterior_predictive`` group: replicates of the training data under ``post``.

    Parameters
    ----------
    post : xarray.Dataset
        Posterior draws of the model's quantities (chain, draw, ...).
    packed : PackedData
        The training data.
    design : ndarray (obs, basis) or None
        The samples' basis rows (:meth:`TaskLibrary.local_design`); ``None``
        without a trajectory part.
    nu : float or None
        Student-t degrees of freedom of the position noise, ``None`` for normal.
    rng : numpy.random.Generator

    Returns
    -------
    xarray.Dataset
        The observed variables' names and dims, with ``chain`` and ``draw`` first.
    """
    sd = ("chain", "draw")
    coords = {"chain": post["chain"].values, "draw": post["draw"].values}
    out: dict[str, xr.DataArray] = {}
    for kind, (name, fdim) in COUNT_KINDS.items():
        if kind not in packed.counts or f"theta_{kind}" not in post:
            continue
        theta = _draws(post, f"theta_{kind}", dims.TASK, dims.PHASE, fdim)
        conc = _draws(post, f"conc_{kind}", dims.TASK, dims.PHASE)
        rep = replicate_counts(theta, conc, packed.totals(kind), packed.task_of_trial, rng)
        out[name] = xr.DataArray(
            rep,
            dims=(*sd, dims.TRIAL, dims.PHASE, fdim),
            coords={
                **coords,
                dims.TRIAL: packed.coords[dims.TRIAL],
                dims.PHASE: packed.coords[dims.PHASE],
                fdim: packed.coords[fdim],
            },
        )
    if packed.has_trajectory and design is not None and "traj_task_coef" in post:
        assert packed.trial_of_obs is not None and packed.y is not None
        basis = str(post["traj_task_coef"].dims[-1])
        cdims = (dims.AXIS, basis)
        if "traj_trial_coef" in post:
            coef = _draws(post, "traj_trial_coef", dims.TRIAL, *cdims)
        else:
            task = _draws(post, "traj_task_coef", dims.TASK, *cdims)[:, :, packed.task_of_trial]
            spread = _draws(post, "traj_trial_sd", dims.TASK, dims.AXIS)[:, :, packed.task_of_trial]
            coef = task + spread[..., None] * rng.standard_normal(task.shape)
        noise = _draws(post, "traj_noise_sd", dims.TASK, dims.AXIS)
        task_of_obs = packed.task_of_trial[packed.trial_of_obs]
        pos = replicate_positions(coef, noise, design, packed.trial_of_obs, task_of_obs, nu, rng)
        out[dims.POSITION] = xr.DataArray(
            pos,
            dims=(*sd, OBS, dims.AXIS),
            coords={**coords, OBS: np.arange(len(packed.y)), dims.AXIS: packed.coords[dims.AXIS]},
        )
    return xr.Dataset(out)
