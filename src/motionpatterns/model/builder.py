"""Hierarchical Bayesian model of manipulation tasks: features and trajectories.

Structure
---------
The model has up to three parts, each included when its input is present.

**Direction counts** (and, identically, **orientation counts**). For task ``g``,
phase ``i`` and trial ``r`` with ``n`` classified steps::

    base[i, :]        ~ Dirichlet(base_alpha)                    shared by all tasks
    kappa0            ~ LogNormal(kappa0_log_mu, kappa0_log_sd)  shared
    theta[g, i, :]    ~ Dirichlet(kappa0 * base[i, :])
    conc_mu           ~ Normal(conc_log_mu, conc_log_mu_sd)      shared
    conc[g, i]        ~ LogNormal(conc_mu, conc_log_sd)
    counts[r, i, :]   ~ DirichletMultinomial(n[r, i], conc[g, i] * theta[g, i, :])

``theta[g, i]`` is the paper's ``P(C | G, A=i)`` (``P(O | G, A=i)`` for
orientations): the expected feature distribution of the task in that phase. The
shared base distribution pools the phases of different tasks (a "reach" looks
like a "reach" in every task), so that a task seen in few trials borrows
strength from the others, while ``kappa0`` learns how far tasks depart from the
base. The Dirichlet-multinomial likelihood with a per-(task, phase)
concentration ``conc`` models trial-to-trial overdispersion: each demonstration
draws its own feature distribution around ``theta``. A plain multinomial
(``conc -> infinity``) treats all steps of all trials as exchangeable and gives
overconfident beliefs because steps within a trial are strongly correlated;
with ``conc`` of order 5-15 a new trial's distribution can differ markedly from
``theta`` and the posterior width reflects the number of *trials*, not steps.
The log-normal prior of ``conc`` shares its location ``conc_mu`` across tasks
and phases.

**Trajectory**. Each axis of a trial's normalised-time trajectory is a
piecewise quadratic over the phases (each optionally cut into
``segments_per_phase`` equal sub-segments), represented on an orthonormalised
truncated-power basis (:mod:`motionpatterns.model.basis`) so that continuity at
every boundary holds exactly (value and slope for ``continuity="C1"``, value
only for ``"C0"``). On each task's standardised scale (axis mean and standard
deviation of its samples)::

    c_task[g, a, :]     ~ Normal(0, coef_prior_sd)
    s_trial[g, a]       ~ HalfNormal(trial_sd_prior)
    c_trial[r, a, :]    ~ Normal(c_task[g, a, :], s_trial[g, a])
    s_noise[g, a]       ~ HalfNormal(noise_sd_prior)
    y[r, t, a]          ~ Normal(X(t) c_trial[r, a, :], s_noise[g, a])   (or Student-t)

The task-level curve ``X(t) c_task`` is the generalized trajectory; each trial is
a shrunken deviation from it whose RMS size is ``s_trial`` (the basis is
orthonormal). All trials' curves are evaluated with one dense block design
matrix and one matrix product. Trajectory shapes are not pooled across tasks:
different tasks move differently and the per-task priors are weakly
informative on each task's own scale. Deterministics in the original units are
``traj_task_coef``, ``traj_trial_coef``, ``traj_trial_sd``, ``traj_noise_sd``
and ``traj_segment_coef`` (``b0, b1, b2`` of each segment's local time).

**Adding tasks**. :meth:`TaskLibrary.add_task` fits a new task with the shared
hyperparameters (``base_*``, ``kappa0_*``, ``conc_mu_*``) fixed at their
posterior means. The other tasks' posteriors are not touched and the new task
gets the benefit of the learnt base distributions; the cost is that the
uncertainty of the hyperparameters is not propagated to the new task and the new
task does not update them. With several tasks behind the hyperparameters this
uncertainty is small compared with that of a single task's parameters.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import arviz as az
import numpy as np
import pymc as pm
import pytensor.tensor as pt
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError, MotionPatternsError
from motionpatterns.model import basis as _basis
from motionpatterns.model.data import (
    BASIS,
    COUNT_KINDS,
    OBS,
    POWER,
    PackedData,
    concat_packed,
    pack_tasks,
)
from motionpatterns.model.diagnostics import check_convergence, diagnostics

DEFAULT_MODEL_CONFIG: dict[str, Any] = {
    "segments_per_phase": 1,
    "continuity": "C1",
    "likelihood": "normal",
    "student_t_nu": 4.0,
    "trial_parameterization": "centered",
    "base_alpha": 1.0,
    "kappa0_log_mu": math.log(20.0),
    "kappa0_log_sd": 1.0,
    "conc_log_mu": math.log(10.0),
    "conc_log_mu_sd": 1.0,
    "conc_log_sd": 0.75,
    "coef_prior_sd": 2.0,
    "trial_sd_prior": 0.5,
    "noise_sd_prior": 0.5,
}
"""Default model configuration; see the module docstring for each prior."""

DEFAULT_SAMPLER_CONFIG: dict[str, Any] = {
    "sampler": "nutpie",
    "draws": 1000,
    "tune": 1000,
    "chains": 2,
    "cores": None,
    "target_accept": 0.9,
    "progressbar": False,
    "check_convergence": True,
    "rhat_max": 1.01,
    "ess_min": 400.0,
}
"""Default sampler configuration; ``sampler`` is ``"nutpie"`` or ``"pymc"``."""

#: the shared hyperparameters of each count part, fixed by :meth:`TaskLibrary.add_task`
SHARED_VARS: tuple[str, ...] = tuple(
    f"{v}_{k}" for k in COUNT_KINDS for v in ("base", "kappa0", "conc_mu")
)

#: nutpie compiled models of this process, by model structure
_COMPILED: dict[str, Any] = {}


class NotFittedError(MotionPatternsError, RuntimeError):
    """A result of a model was asked for before the model was fitted or loaded."""


def _merge(defaults: dict[str, Any], user: Mapping[str, Any] | None, what: str) -> dict[str, Any]:
    merged = copy.deepcopy(defaults)
    for key, value in (user or {}).items():
        if key not in defaults:
            raise InputError(f"unknown {what} key; known: {sorted(defaults)}", field=str(key))
        merged[key] = value
    return merged


def _segment_labels(phases: list[str], k: int) -> list[str]:
    if k == 1:
        return list(phases)
    return [f"{p}:{j}" for p in phases for j in range(k)]


def _log_gamma_logp(value: Any, a: Any) -> Any:
    return a * value - pt.exp(value) - pt.gammaln(a)


def _log_gamma_random(
    a: np.ndarray, rng: np.random.Generator | None = None, size: Any = None
) -> np.ndarray:
    assert rng is not None
    return np.log(np.maximum(rng.gamma(a, size=size), 1e-300))


def _dirichlet(name: str, a: Any, dim_names: tuple[str, ...]) -> Any:
    """A Dirichlet variable as normalised independent Gamma(a, 1) variables.

    ``g_k ~ Gamma(a_k, 1)`` and ``theta = g / sum(g)`` is exactly
    ``Dirichlet(a)`` (the sum is independent of ``theta``). The sampler works on
    ``x = log g`` with density ``a x - exp(x) - lgamma(a)``. With a concentration
    that is itself a parameter this graph compiles in seconds where the simplex
    transform of :class:`pymc.Dirichlet` (or :class:`pymc.Gamma` with a parameter
    shape) takes minutes in PyTensor's rewriter.
    """
    x = pm.CustomDist(
        f"{name}_log_gamma",
        a,
        logp=_log_gamma_logp,
        random=_log_gamma_random,
        dims=dim_names,
    )
    g = pt.exp(x - pt.max(x, axis=-1, keepdims=True))
    return pm.Deterministic(name, g / g.sum(axis=-1, keepdims=True), dims=dim_names)


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


class TaskLibrary:
    """Hierarchical model of several tasks (direction, orientation, trajectory).

    Parameters
    ----------
    model_config : dict, optional
        Overrides of :data:`DEFAULT_MODEL_CONFIG`.
    sampler_config : dict, optional
        Overrides of :data:`DEFAULT_SAMPLER_CONFIG`.
    name : str
        Name of the model (the file stem used by :meth:`save`).

    Notes
    -----
    See the module docstring for the model structure. Inputs are one
    :class:`xarray.Dataset` per task (:mod:`motionpatterns.model.data`).
    """

    model_type: ClassVar[str] = "TaskLibrary"

    def __init__(
        self,
        model_config: Mapping[str, Any] | None = None,
        sampler_config: Mapping[str, Any] | None = None,
        name: str = "tasks",
    ) -> None:
        self.model_config = _merge(DEFAULT_MODEL_CONFIG, model_config, "model_config")
        self.sampler_config = _merge(DEFAULT_SAMPLER_CONFIG, sampler_config, "sampler_config")
        if self.sampler_config["sampler"] not in ("nutpie", "pymc"):
            raise InputError("sampler must be 'nutpie' or 'pymc'", field="sampler")
        _basis.n_basis(2, self.model_config["continuity"])
        if self.model_config["likelihood"] not in ("normal", "student_t"):
            raise InputError("likelihood must be 'normal' or 'student_t'", field="likelihood")
        self.name = name
        self._idata: az.InferenceData | None = None
        self._model: pm.Model | None = None
        self._packed: PackedData | None = None
        self._fixed: dict[str, np.ndarray] | None = None
        self.last_diagnostics: dict[str, float | int | str] | None = None
        self.last_timings: dict[str, float] | None = None

    # -- properties -------------------------------------------------------------
    def _require_fit(self) -> None:
        if self._idata is None:
            raise NotFittedError(
                f"{self.model_type} '{self.name}' is not fitted: call fit(data) or load(path) first"
            )

    @property
    def idata(self) -> az.InferenceData:
        """The fitted :class:`arviz.InferenceData` (raises :class:`NotFittedError`)."""
        self._require_fit()
        assert self._idata is not None
        return self._idata

    @property
    def posterior(self) -> xr.Dataset:
        """The posterior group (raises :class:`NotFittedError`)."""
        return self.idata.posterior

    @property
    def tasks(self) -> list[str]:
        """Names of the fitted tasks (raises :class:`NotFittedError`)."""
        self._require_fit()
        assert self._packed is not None
        return list(self._packed.coords[dims.TASK])

    @property
    def packed(self) -> PackedData:
        """The packed training data (raises :class:`NotFittedError`)."""
        self._require_fit()
        assert self._packed is not None
        return self._packed

    @property
    def model(self) -> pm.Model:
        """The PyMC model of the fitted data (raises :class:`NotFittedError`)."""
        self._require_fit()
        if self._model is None:
            self._model = self._build(self.packed, None)
        return self._model

    @property
    def model_id(self) -> str:
        """Hash of the configuration, package version and model type."""
        from motionpatterns import __version__

        text = _json(
            {
                "model_config": self.model_config,
                "sampler_config": self.sampler_config,
                "version": __version__,
                "model_type": self.model_type,
            }
        )
        return hashlib.sha256(text.encode()).hexdigest()

    # -- data -------------------------------------------------------------------
    def _pack(self, data: Mapping[str, xr.Dataset] | xr.Dataset) -> PackedData:
        if isinstance(data, xr.Dataset):
            data = {str(data.attrs.get("task", "task")): data}
        return pack_tasks(data)

    # -- model ------------------------------------------------------------------
    def build_model(self, data: Mapping[str, xr.Dataset] | xr.Dataset) -> pm.Model:
        """Create the PyMC model of the given tasks.

        Parameters
        ----------
        data : mapping of str to xarray.Dataset, or xarray.Dataset
            One dataset per task (a single dataset is one task named by its
            ``task`` attribute).

        Returns
        -------
        pymc.Model
        """
        return self._build(self._pack(data), None)

    def _coords(self, packed: PackedData) -> dict[str, list[Any]]:
        c = packed.coords
        coords: dict[str, list[Any]] = {
            dims.TASK: c[dims.TASK],
            dims.PHASE: c[dims.PHASE],
            dims.TRIAL: c[dims.TRIAL],
        }
        for _, fdim in COUNT_KINDS.values():
            if fdim in c:
                coords[fdim] = c[fdim]
        if packed.has_trajectory:
            k = int(self.model_config["segments_per_phase"])
            segs = _segment_labels(c[dims.PHASE], k)
            nb = _basis.n_basis(len(segs), self.model_config["continuity"])
            coords[dims.AXIS] = c[dims.AXIS]
            coords[dims.SEGMENT] = segs
            coords[BASIS] = list(range(nb))
            coords[POWER] = [0, 1, 2]
            assert packed.y is not None
            coords[OBS] = list(range(len(packed.y)))
        return coords

    def _edges(self, packed: PackedData) -> list[np.ndarray]:
        assert packed.phase_bounds is not None
        k = int(self.model_config["segments_per_phase"])
        return [_basis.segment_edges(b, k) for b in packed.phase_bounds]

    def _data_values(self, packed: PackedData) -> dict[str, np.ndarray]:
        """Values of the model's data containers (names as in :meth:`_build`)."""
        out: dict[str, np.ndarray] = {"task_of_trial": packed.task_of_trial}
        for kind, (name, _) in COUNT_KINDS.items():
            if kind in packed.counts:
                out[f"{name}_data"] = packed.counts[kind]
                out[f"n_{kind}"] = packed.totals(kind)
        if packed.has_trajectory:
            assert packed.trial_of_obs is not None and packed.t_obs is not None
            cont = self.model_config["continuity"]
            task_of_obs = packed.task_of_trial[packed.trial_of_obs]
            out["design"] = _basis.block_design(
                packed.t_obs, packed.trial_of_obs, packed.task_of_trial, self._edges(packed), cont
            )
            out["task_of_obs"] = task_of_obs
            out["position_data"] = packed.y  # type: ignore[assignment]
            out["center"] = packed.center  # type: ignore[assignment]
            out["scale"] = packed.scale  # type: ignore[assignment]
            out["center_obs"] = packed.center[task_of_obs]  # type: ignore[index]
            out["scale_obs"] = packed.scale[task_of_obs]  # type: ignore[index]
        return out

    def _build(self, packed: PackedData, fixed: Mapping[str, np.ndarray] | None) -> pm.Model:
        cfg = self.model_config
        fixed = dict(fixed or {})
        coords = self._coords(packed)
        values = self._data_values(packed)
        n_task = len(coords[dims.TASK])
        n_phase = len(coords[dims.PHASE])
        with pm.Model(coords=coords) as model:
            tot = pm.Data("task_of_trial", values["task_of_trial"], dims=dims.TRIAL)
            for kind, (name, fdim) in COUNT_KINDS.items():
                if kind not in packed.counts:
                    continue
                n_feat = len(coords[fdim])

                def shared(var: str, make: Any, kind: str = kind) -> Any:
                    key = f"{var}_{kind}"
                    if key in fixed:
                        return pt.as_tensor_variable(np.asarray(fixed[key], dtype=np.float64))
                    return make(key)

                base = shared(
                    "base",
                    lambda k, nf=n_feat, fd=fdim: _dirichlet(
                        k, np.full((n_phase, nf), float(cfg["base_alpha"])), (dims.PHASE, fd)
                    ),
                )
                kappa0 = shared(
                    "kappa0",
                    lambda k: pm.LogNormal(
                        k, mu=float(cfg["kappa0_log_mu"]), sigma=float(cfg["kappa0_log_sd"])
                    ),
                )
                conc_mu = shared(
                    "conc_mu",
                    lambda k: pm.Normal(
                        k, mu=float(cfg["conc_log_mu"]), sigma=float(cfg["conc_log_mu_sd"])
                    ),
                )
                a_theta = pt.ones((n_task, 1, 1)) * (kappa0 * base)[None, :, :]
                theta = _dirichlet(f"theta_{kind}", a_theta, (dims.TASK, dims.PHASE, fdim))
                conc = pm.LogNormal(
                    f"conc_{kind}",
                    mu=conc_mu,
                    sigma=float(cfg["conc_log_sd"]),
                    dims=(dims.TASK, dims.PHASE),
                )
                counts = pm.Data(
                    f"{name}_data", values[f"{name}_data"], dims=(dims.TRIAL, dims.PHASE, fdim)
                )
                n = pm.Data(f"n_{kind}", values[f"n_{kind}"], dims=(dims.TRIAL, dims.PHASE))
                alpha = conc[tot][:, :, None] * theta[tot]
                pm.DirichletMultinomial(
                    name, n=n, a=alpha, observed=counts, dims=(dims.TRIAL, dims.PHASE, fdim)
                )
            if packed.has_trajectory:
                self._build_trajectory(packed, coords, values, tot)
        return model

    def _build_trajectory(
        self,
        packed: PackedData,
        coords: dict[str, list[Any]],
        values: dict[str, np.ndarray],
        tot: Any,
    ) -> None:
        cfg = self.model_config
        n_trial = len(coords[dims.TRIAL])
        n_axis = len(coords[dims.AXIS])
        nb = len(coords[BASIS])
        x = pm.Data("design", values["design"])
        too = pm.Data("task_of_obs", values["task_of_obs"], dims=OBS)
        y = pm.Data("position_data", values["position_data"], dims=(OBS, dims.AXIS))
        center = pm.Data("center", values["center"], dims=(dims.TASK, dims.AXIS))
        scale = pm.Data("scale", values["scale"], dims=(dims.TASK, dims.AXIS))
        center_obs = pm.Data("center_obs", values["center_obs"], dims=(OBS, dims.AXIS))
        scale_obs = pm.Data("scale_obs", values["scale_obs"], dims=(OBS, dims.AXIS))

        tdims = (dims.TASK, dims.AXIS, BASIS)
        z_task = pm.Normal("traj_task_z", 0.0, float(cfg["coef_prior_sd"]), dims=tdims)
        sd_trial = pm.HalfNormal(
            "traj_trial_sd_z", float(cfg["trial_sd_prior"]), dims=(dims.TASK, dims.AXIS)
        )
        sd_noise = pm.HalfNormal(
            "traj_noise_sd_z", float(cfg["noise_sd_prior"]), dims=(dims.TASK, dims.AXIS)
        )
        rdims = (dims.TRIAL, dims.AXIS, BASIS)
        if cfg["trial_parameterization"] == "centered":
            z_trial = pm.Normal(
                "traj_trial_z", mu=z_task[tot], sigma=sd_trial[tot][:, :, None], dims=rdims
            )
        elif cfg["trial_parameterization"] == "noncentered":
            offset = pm.Normal("traj_trial_offset", 0.0, 1.0, dims=rdims)
            z_trial = pm.Deterministic(
                "traj_trial_z", z_task[tot] + sd_trial[tot][:, :, None] * offset, dims=rdims
            )
        else:
            raise InputError(
                "trial_parameterization must be 'centered' or 'noncentered'",
                field="trial_parameterization",
            )
        coef = z_trial.transpose(0, 2, 1).reshape((n_trial * nb, n_axis))
        mu = center_obs + scale_obs * pm.math.dot(x, coef)
        sigma = scale_obs * sd_noise[too]
        if cfg["likelihood"] == "student_t":
            pm.StudentT(
                dims.POSITION,
                nu=float(cfg["student_t_nu"]),
                mu=mu,
                sigma=sigma,
                observed=y,
                dims=(OBS, dims.AXIS),
            )
        else:
            pm.Normal(dims.POSITION, mu=mu, sigma=sigma, observed=y, dims=(OBS, dims.AXIS))

        # deterministics in the original units
        e0 = np.zeros(nb)
        e0[0] = 1.0
        task_coef = pm.Deterministic(
            "traj_task_coef", scale[:, :, None] * z_task + center[:, :, None] * e0, dims=tdims
        )
        pm.Deterministic(
            "traj_trial_coef",
            scale[tot][:, :, None] * z_trial + center[tot][:, :, None] * e0,
            dims=rdims,
        )
        pm.Deterministic("traj_trial_sd", scale * sd_trial, dims=(dims.TASK, dims.AXIS))
        pm.Deterministic("traj_noise_sd", scale * sd_noise, dims=(dims.TASK, dims.AXIS))
        lmap = np.stack(
            [_basis.local_coefficient_map(e, cfg["continuity"]) for e in self._edges(packed)]
        )  # (task, segment, power, basis)
        seg = (pt.as_tensor_variable(lmap)[:, :, None, :, :] * task_coef[:, None, :, None, :]).sum(
            axis=-1
        )
        pm.Deterministic("traj_segment_coef", seg, dims=(dims.TASK, dims.SEGMENT, dims.AXIS, POWER))

    # -- fitting ----------------------------------------------------------------
    def _structure_key(self, packed: PackedData, fixed: Mapping[str, np.ndarray] | None) -> str:
        shapes = {k: list(np.shape(v)) for k, v in self._data_values(packed).items()}
        fixed_part = {k: np.asarray(v).round(12).tolist() for k, v in (fixed or {}).items()}
        text = _json(
            {
                "config": self.model_config,
                "coords": {k: v for k, v in packed.coords.items()},
                "shapes": shapes,
                "fixed": fixed_part,
                "type": self.model_type,
            }
        )
        return hashlib.sha256(text.encode()).hexdigest()

    def _sample(
        self,
        packed: PackedData,
        fixed: Mapping[str, np.ndarray] | None,
        random_seed: int | None,
        overrides: Mapping[str, Any],
    ) -> az.InferenceData:
        cfg = _merge(self.sampler_config, overrides, "sampler_config")
        model = self._build(packed, fixed)
        start = time.perf_counter()
        compile_s = 0.0
        if cfg["sampler"] == "nutpie":
            import nutpie

            key = self._structure_key(packed, fixed)
            compiled = _COMPILED.get(key)
            if compiled is None:
                compiled = nutpie.compile_pymc_model(model)
                _COMPILED[key] = compiled
            else:
                compiled = compiled.with_data(**self._data_values(packed))
            compile_s = time.perf_counter() - start
            raw = nutpie.sample(
                compiled,
                draws=int(cfg["draws"]),
                tune=int(cfg["tune"]),
                chains=int(cfg["chains"]),
                cores=cfg["cores"],
                seed=random_seed,
                save_warmup=False,
                progress_bar=bool(cfg["progressbar"]),
                target_accept=float(cfg["target_accept"]),
            )
        else:
            with model:
                raw = pm.sample(
                    draws=int(cfg["draws"]),
                    tune=int(cfg["tune"]),
                    chains=int(cfg["chains"]),
                    cores=cfg["cores"],
                    random_seed=random_seed,
                    target_accept=float(cfg["target_accept"]),
                    progressbar=bool(cfg["progressbar"]),
                    compute_convergence_checks=False,
                )
        self.last_timings = {
            "compile_s": compile_s,
            "sample_s": time.perf_counter() - start - compile_s,
        }
        posterior = raw.posterior
        posterior = posterior[[v for v in posterior.data_vars if not str(v).endswith("__")]]
        posterior.attrs = {
            "sampler": cfg["sampler"],
            "random_seed": -1 if random_seed is None else int(random_seed),
        }
        idata = az.InferenceData(
            posterior=posterior,
            sample_stats=raw.sample_stats,
            observed_data=packed.observed_dataset(),
            constant_data=packed.constant_dataset(),
        )
        report = diagnostics(idata)
        self.last_diagnostics = report
        if cfg["check_convergence"]:
            check_convergence(report, float(cfg["rhat_max"]), float(cfg["ess_min"]), stacklevel=4)
        self._last_model = model
        return idata

    def fit(
        self,
        data: Mapping[str, xr.Dataset] | xr.Dataset,
        random_seed: int | None = None,
        **sampler_overrides: Any,
    ) -> az.InferenceData:
        """Sample the posterior of all tasks with NUTS.

        Parameters
        ----------
        data : mapping of str to xarray.Dataset, or xarray.Dataset
            The tasks' datasets.
        random_seed : int, optional
            Seed of the sampler.
        **sampler_overrides
            Keys of :attr:`sampler_config` overridden for this call.

        Returns
        -------
        arviz.InferenceData
            With ``posterior``, ``sample_stats``, ``observed_data`` and
            ``constant_data``.

        Warns
        -----
        ConvergenceWarning
            When r-hat, bulk ESS or divergences fail the configured checks.
        """
        packed = self._pack(data)
        idata = self._sample(packed, None, random_seed, sampler_overrides)
        self._packed = packed
        self._idata = idata
        self._model = self._last_model
        return idata

    def diagnostics(self) -> dict[str, float | int | str]:
        """Convergence summary of the fitted posterior (see :func:`diagnostics`)."""
        return diagnostics(self.idata)

    # -- predictive -------------------------------------------------------------
    def sample_prior_predictive(
        self,
        data: Mapping[str, xr.Dataset] | xr.Dataset | None = None,
        draws: int = 200,
        random_seed: int | None = None,
    ) -> az.InferenceData:
        """Draw from the prior and prior predictive of the model of ``data``.

        Parameters
        ----------
        data : mapping or xarray.Dataset, optional
            The tasks' datasets; the fitted data when omitted.
        draws : int
        random_seed : int, optional

        Returns
        -------
        arviz.InferenceData
            With ``prior`` and ``prior_predictive`` groups.
        """
        model = self.model if data is None else self.build_model(data)
        with model:
            return pm.sample_prior_predictive(draws=draws, random_seed=random_seed)

    def sample_posterior_predictive(
        self,
        random_seed: int | None = None,
        var_names: list[str] | None = None,
        extend: bool = True,
    ) -> az.InferenceData:
        """Draw replicated observations from the posterior predictive.

        Parameters
        ----------
        random_seed : int, optional
        var_names : list of str, optional
            Observed variables to draw; all by default.
        extend : bool
            Add the ``posterior_predictive`` group to :attr:`idata`.

        Returns
        -------
        arviz.InferenceData
            With a ``posterior_predictive`` group.
        """
        model = self.model
        names = var_names or [rv.name for rv in model.observed_RVs]
        with model:
            pp = pm.sample_posterior_predictive(
                self.idata,
                var_names=names,
                random_seed=random_seed,
                progressbar=False,
                extend_inferencedata=False,
            )
        if extend:
            if "posterior_predictive" in self.idata.groups():
                del self.idata.posterior_predictive
            self.idata.add_groups(posterior_predictive=pp.posterior_predictive)
        return pp

    # -- results ----------------------------------------------------------------
    def shared_posterior_means(self) -> dict[str, np.ndarray]:
        """Posterior means of the shared hyperparameters (base, kappa0 and conc_mu)."""
        post = self.posterior
        out = {}
        for name in SHARED_VARS:
            if name in post:
                out[name] = np.asarray(post[name].mean(("chain", "draw")).values)
        for name in list(out):
            if name.startswith("base_"):
                out[name] = out[name] / out[name].sum(axis=-1, keepdims=True)
        return out

    def generalized_trajectory(self, ntime: np.ndarray | int = 101) -> xr.DataArray:
        """Posterior draws of each task's curve on a normalised time grid.

        Parameters
        ----------
        ntime : int or array_like
            Number of grid points on [0, 1] or the grid itself.

        Returns
        -------
        xarray.DataArray
            Dims (chain, draw, task, ntime, axis).
        """
        packed = self.packed
        if not packed.has_trajectory:
            raise InputError("the model has no trajectory part", field=dims.POSITION)
        grid = np.linspace(0.0, 1.0, ntime) if np.ndim(ntime) == 0 else np.asarray(ntime)
        coef = self.posterior["traj_task_coef"]
        cont = self.model_config["continuity"]
        xs = np.stack([_basis.design(grid, e, cont) for e in self._edges(packed)])
        xd = xr.DataArray(
            xs, dims=(dims.TASK, dims.NTIME, BASIS), coords={dims.TASK: coef[dims.TASK].values}
        )
        out = xr.dot(xd, coef, dim=BASIS).transpose(
            "chain", "draw", dims.TASK, dims.NTIME, dims.AXIS
        )
        return out.assign_coords({dims.NTIME: grid})

    # -- new tasks --------------------------------------------------------------
    def add_task(
        self,
        name: str,
        data: xr.Dataset,
        random_seed: int | None = None,
        shared: Mapping[str, np.ndarray] | None = None,
    ) -> az.InferenceData:
        """Fit a new task with the shared hyperparameters fixed, keeping the others.

        Parameters
        ----------
        name : str
            Name of the new task.
        data : xarray.Dataset
            The new task's dataset (same variables, phases and vocabularies).
        random_seed : int, optional
        shared : mapping, optional
            Values of the shared hyperparameters; their posterior means
            (:meth:`shared_posterior_means`) by default.

        Returns
        -------
        arviz.InferenceData
            The new task's own fit. :attr:`idata` is extended: task- and trial-
            level posterior variables are concatenated with the new task's, the
            shared ones, ``sample_stats`` and the other tasks are unchanged.
        """
        old = self.packed
        new = pack_tasks({name: data})
        combined = concat_packed(old, new)  # validates compatibility
        fixed = dict(shared) if shared is not None else self.shared_posterior_means()
        new_idata = self._sample(new, fixed, random_seed, {})
        post_old, post_new = self.posterior, new_idata.posterior
        if (post_old.sizes["chain"], post_old.sizes["draw"]) != (
            post_new.sizes["chain"],
            post_new.sizes["draw"],
        ):
            raise InputError("chains and draws must equal those of the library fit", field="draws")
        merged = {}
        for var, da in post_old.data_vars.items():
            if dims.TASK in da.dims:
                merged[var] = xr.concat([da, post_new[var]], dim=dims.TASK)
            elif dims.TRIAL in da.dims:
                merged[var] = xr.concat([da, post_new[var]], dim=dims.TRIAL)
            else:
                merged[var] = da
        attrs = dict(post_old.attrs)
        added = json.loads(attrs.get("added_tasks", "[]"))
        added.append(
            {
                "task": name,
                "random_seed": -1 if random_seed is None else int(random_seed),
                "shared": {k: np.asarray(v).tolist() for k, v in fixed.items()},
            }
        )
        attrs["added_tasks"] = json.dumps(added)
        posterior = xr.Dataset(merged, attrs=attrs)
        groups = {
            "posterior": posterior,
            "sample_stats": self.idata.sample_stats,
            "observed_data": combined.observed_dataset(),
            "constant_data": combined.constant_dataset(),
        }
        self._idata = az.InferenceData(**groups)
        self._packed = combined
        self._model = None
        return new_idata

    # -- persistence ------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the fitted model to a netCDF file (see :func:`motionpatterns.model.io.save`)."""
        from motionpatterns.model.io import save

        return save(self, path)

    @classmethod
    def load(cls, path: str | Path) -> TaskLibrary:
        """Read a model written by :meth:`save` (see :func:`motionpatterns.model.io.load`)."""
        from motionpatterns.model.io import load

        return load(path)

    def _restore(self, idata: az.InferenceData) -> None:
        self._idata = idata
        self._packed = PackedData.from_groups(idata.observed_data, idata.constant_data)
        self._model = None


class TaskModel(TaskLibrary):
    """The model of a single task (a :class:`TaskLibrary` with one task).

    Parameters
    ----------
    model_config, sampler_config : dict, optional
        Overrides of the defaults (see :class:`TaskLibrary`).
    name : str
        Name of the task and of the model file.
    """

    model_type: ClassVar[str] = "TaskModel"

    def _pack(self, data: Mapping[str, xr.Dataset] | xr.Dataset) -> PackedData:
        if isinstance(data, xr.Dataset):
            data = {self.name: data}
        if len(data) != 1:
            raise InputError(f"a TaskModel takes one task, got {len(data)}", field=dims.TASK)
        return pack_tasks(data)

    def add_task(self, *args: Any, **kwargs: Any) -> az.InferenceData:
        """Not available for a single task: use :class:`TaskLibrary`."""
        raise NotImplementedError("a TaskModel holds one task; use TaskLibrary.add_task")
