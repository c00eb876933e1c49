"""The posterior of the model's quantities, derived from the sampler's draws.

The sampler moves through its own coordinates (:data:`SAMPLER_SUFFIXES`:
``*_raw``, ``*_raw_exp``, ``*_z``); :func:`derive` turns them, with the
quantities it samples directly, into the generative model's quantities
(``theta_*``, ``base_*``, ``conc_*``, ``traj_*``) with NumPy. A fit makes its
posterior this way and a model file's posterior is read back this way, from
the same float32 draws (:func:`storage_precision`), so the two agree bit for
bit.
"""

from __future__ import annotations

import json
from collections.abc import Hashable, Mapping
from typing import Any

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.model import basis as _basis
from motionpatterns.model.data import BASIS, COUNT_KINDS, OBS, POWER, PackedData, free_quantities
from motionpatterns.model.distributions import log_gamma_from_raw, normal_from_raw, softmax
from motionpatterns.model.parameterisation import (
    conc_noncentered,
    edges,
    model_coords,
    theta_noncentered,
    trial_noncentered,
)

#: the group of :attr:`TaskLibrary.idata` holding the sampler's coordinates
SAMPLER_GROUP = dims.SAMPLER_GROUP
#: names of the sampler's coordinates end in one of these: the standardised or
#: Gamma-factor forms of the model's quantities, which :meth:`TaskLibrary.fit`
#: turns into the posterior
SAMPLER_SUFFIXES = ("_raw", "_raw_exp", "_z")


def is_sampler_coordinate(name: Hashable) -> bool:
    """Whether a variable of the sampler's output is one of its coordinates (not a quantity)."""
    return str(name).endswith(SAMPLER_SUFFIXES)


def storage_precision(ds: xr.Dataset) -> xr.Dataset:
    """The floating-point variables of ``ds`` rounded to float32 (held as float64).

    A NUTS fit keeps its draws at the precision its model file stores, so that
    what is derived from them is the same, bit for bit, in memory and after a
    load. The rounding (relative 6e-8) is far below the draws' Monte-Carlo error.
    """
    return ds.map(
        lambda v: v.astype(np.float32).astype(np.float64) if v.dtype.kind == "f" else v,
        keep_attrs=True,
    )


def stored_draws(quantities: xr.Dataset, coordinates: xr.Dataset) -> xr.Dataset:
    """What a NUTS fit keeps, as :func:`derive` reads it: its free draws in float64.

    The sampler's ``coordinates`` and the :data:`FREE_QUANTITIES` of
    ``quantities`` (a posterior, whose attributes are kept).
    """
    free = xr.merge(
        [free_quantities(quantities).astype(np.float64), coordinates.astype(np.float64)]
    )
    return free.assign_attrs(quantities.attrs)


def model_quantities(posterior: xr.Dataset) -> list[str]:
    """The posterior's variables that the convergence checks cover.

    Every quantity of the generative model (``theta_*``, ``base_*``,
    ``kappa0_*``, ``conc_*``, ``conc_mu_*``, ``traj_*``), never the sampler's
    own coordinates (``*_raw``, ``*_raw_exp``, ``*_z``; :data:`SAMPLER_GROUP`).
    Those split each Gamma variable of a Dirichlet into factors the data cannot
    tell apart (``h`` and ``u``, or the row's total, which ``theta = g /
    sum(g)`` does not depend on) and can mix slowly along that split while
    every quantity of the model mixes well (on pick-and-lift trials: a bulk ESS
    of 70 for a ``theta_dir_raw`` entry, over 1,100 for every ``theta_dir``
    entry).
    """
    return [str(v) for v in posterior.data_vars if not is_sampler_coordinate(v)]


def task_fixed(
    packed: PackedData,
    fixed: Mapping[str, np.ndarray] | None,
    attrs: Mapping[str, Any],
) -> list[dict[str, np.ndarray] | None]:
    """Per task, the fixed shared hyperparameters it was sampled with (None: sampled).

    ``fixed`` applies to every task (the fit of :meth:`TaskLibrary.add_task`); otherwise
    the tasks added to the library (the posterior's ``added_tasks``
    attribute) have theirs and the others were sampled with the shared ones.
    """
    tasks = [str(t) for t in packed.coords[dims.TASK]]
    if fixed is not None:
        return [dict(fixed) for _ in tasks]
    out: list[dict[str, np.ndarray] | None] = [None] * len(tasks)
    for entry in json.loads(str(attrs.get("added_tasks", "[]"))):
        values = {str(k): np.asarray(v, dtype=np.float64) for k, v in entry["shared"].items()}
        out[tasks.index(str(entry["task"]))] = values
    return out


def derive(
    model_config: Mapping[str, Any],
    free: xr.Dataset,
    packed: PackedData,
    fixed: Mapping[str, np.ndarray] | None = None,
) -> xr.Dataset:
    """The posterior of the model's quantities from the sampler's free variables.

    ``free`` holds the sampler's coordinates and :data:`FREE_QUANTITIES`
    (its attributes are kept); the result holds every quantity of the
    generative model and none of the coordinates. This is how a fit makes
    its posterior and how a model file's posterior is read back
    (:func:`motionpatterns.model.io.load`): the same function on the same
    stored draws, so the two are equal bit for bit.
    """
    full = add_deterministics(model_config, free, packed, task_fixed(packed, fixed, free.attrs))
    return full[model_quantities(full)]


def add_deterministics(
    model_config: Mapping[str, Any],
    post: xr.Dataset,
    packed: PackedData,
    fixed_by_task: list[dict[str, np.ndarray] | None],
) -> xr.Dataset:
    """The deterministics of the generative model, computed from the draws with NumPy.

    Equal to the ``pm.Deterministic`` variables of :meth:`TaskLibrary.build_model` (tested);
    computing them here keeps them out of the sampler's log density.
    ``fixed_by_task`` gives each task's fixed shared hyperparameters, or None
    where the task was sampled with the shared ones of ``post``
    (:func:`task_fixed`).
    """
    cfg = model_config
    sd = ("chain", "draw")
    out: dict[Hashable, Any] = dict(post.data_vars)

    def arr(name: str, *d: str) -> np.ndarray:
        return np.asarray(post[name].transpose(*sd, *d).values, dtype=np.float64)

    for kind, (_, fdim) in COUNT_KINDS.items():
        if kind not in packed.counts:
            continue
        own: dict[str, np.ndarray] = {}  # the shared hyperparameters sampled with the tasks
        if f"base_{kind}_raw" in post:
            own["base"] = softmax(arr(f"base_{kind}_raw", dims.PHASE, fdim))
            out[f"base_{kind}"] = ((*sd, dims.PHASE, fdim), own["base"])
            own["kappa0"] = arr(f"kappa0_{kind}")[..., None, None]
            own["conc_mu"] = arr(f"conc_mu_{kind}")[..., None]
        tdims = (dims.TASK, dims.PHASE, fdim)
        raw = arr(f"theta_{kind}_raw", *tdims)
        raw_exp = arr(f"theta_{kind}_raw_exp", *tdims)
        conc_raw = arr(f"conc_{kind}_raw", dims.TASK, dims.PHASE)
        nc = theta_noncentered(model_config, packed, kind)
        conc_nc = conc_noncentered(model_config, packed, kind)
        theta, conc = [], []
        for g, fx in enumerate(fixed_by_task):
            if fx is None:
                base, kappa0, conc_mu = own["base"], own["kappa0"], own["conc_mu"]
            else:
                base = fx[f"base_{kind}"]
                kappa0, conc_mu = fx[f"kappa0_{kind}"], fx[f"conc_mu_{kind}"]
            # each task from contiguous copies of its own draws: the same arithmetic
            # whatever the number of tasks beside it (a library and an added task)
            x = log_gamma_from_raw(
                np.ascontiguousarray(raw[:, :, g]),
                np.ascontiguousarray(raw_exp[:, :, g]),
                kappa0 * base,
                nc[g],
                shift=np.log(kappa0),
            )
            theta.append(softmax(x))
            log_conc = normal_from_raw(
                np.ascontiguousarray(conc_raw[:, :, g]),
                conc_mu,
                float(cfg["conc_log_sd"]),
                conc_nc[g],
            )
            conc.append(np.exp(log_conc))
        out[f"theta_{kind}"] = ((*sd, *tdims), np.stack(theta, axis=2))
        out[f"conc_{kind}"] = ((*sd, dims.TASK, dims.PHASE), np.stack(conc, axis=2))
    if packed.has_trajectory:
        assert packed.center is not None and packed.scale is not None
        tot = packed.task_of_trial
        center, scale = packed.center, packed.scale
        z_task = arr("traj_task_z", dims.TASK, dims.AXIS, BASIS)
        sd_trial = arr("traj_trial_sd_z", dims.TASK, dims.AXIS)
        z_trial = normal_from_raw(
            arr("traj_trial_raw", dims.TRIAL, dims.AXIS, BASIS),
            z_task[:, :, tot],
            sd_trial[:, :, tot, :, None],
            trial_noncentered(model_config, packed)[tot][:, :, None],
        )
        out["traj_trial_z"] = ((*sd, dims.TRIAL, dims.AXIS, BASIS), z_trial)
        e0 = np.zeros(z_task.shape[-1])
        e0[0] = 1.0
        task_coef = scale[:, :, None] * z_task + center[:, :, None] * e0
        out["traj_task_coef"] = ((*sd, dims.TASK, dims.AXIS, BASIS), task_coef)
        out["traj_trial_coef"] = (
            (*sd, dims.TRIAL, dims.AXIS, BASIS),
            scale[tot][:, :, None] * z_trial + center[tot][:, :, None] * e0,
        )
        out["traj_trial_sd"] = ((*sd, dims.TASK, dims.AXIS), scale * sd_trial)
        out["traj_noise_sd"] = (
            (*sd, dims.TASK, dims.AXIS),
            scale * arr("traj_noise_sd_z", dims.TASK, dims.AXIS),
        )
        lmap = np.stack(
            [
                _basis.local_coefficient_map(e, cfg["continuity"])
                for e in edges(model_config, packed)
            ]
        )
        seg = np.einsum("gspb,cdgab->cdgsap", lmap, task_coef)
        out["traj_segment_coef"] = ((*sd, dims.TASK, dims.SEGMENT, dims.AXIS, POWER), seg)
    coords = {k: v for k, v in model_coords(model_config, packed).items() if k != OBS}
    ds = xr.Dataset(out, attrs=dict(post.attrs))
    return ds.assign_coords({k: v for k, v in coords.items() if k in ds.dims})
