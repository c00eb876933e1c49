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
orthonormal). Trajectory shapes are not pooled across tasks: different tasks
move differently and the per-task priors are weakly informative on each task's
own scale. Deterministics in the original units are ``traj_task_coef``,
``traj_trial_coef``, ``traj_trial_sd``, ``traj_noise_sd`` and
``traj_segment_coef`` (``b0, b1, b2`` of each segment's local time).

Parameterisation (what the sampler sees)
----------------------------------------
The generative model above is the one :meth:`TaskLibrary.build_model` returns
(with observed variables, used for prior and posterior predictive draws). NUTS
samples an equivalent model written for a good geometry and a small graph:

* Each Dirichlet is a set of normalised Gamma variables, ``theta = g / sum(g)``
  with ``g_k ~ Gamma(a_k, 1)`` (:func:`dirichlet_rv`). For a small shape ``a_k``
  (a rare class: ``kappa0 * base`` is often below 0.1 with 27 directions),
  ``log g_k`` has a standard deviation of about ``1 / a_k`` and a sharp upper
  wall, so a centred ``log g`` forms a funnel with ``kappa0`` and ``base``: this
  is what kept r-hat at 1.4-1.8 with a bulk ESS of 3-5. Such entries of
  ``theta`` are non-centred: ``g = h * u^(1/a)`` with ``h ~ Gamma(a + 1)`` and
  ``u ~ Uniform(0, 1)``, which is exactly ``Gamma(a)``; the sampler sees
  ``log h`` standardised and ``log(-log u)``, both of unit scale and smooth
  whatever ``a`` (:func:`log_gamma_from_raw`). Every class of a phase a task
  does not have is then a draw from the prior around the base that adds no
  funnel. Where the counts pin an entry down, though, ``h`` and ``u`` form a
  curved ridge (many steps for one ``log g``). ``theta_parameterization="auto"``
  (the default) therefore centres the entries expected to have a shape
  ``kappa0 * base`` of at least 0.5 (:data:`CENTRED_MIN_SHAPE`; ``kappa0`` at
  its prior median, ``base`` by the class's share of the task's steps in the
  phase), the classes a phase is mostly made of, and non-centres the rest.
  Centred entries are ``log g = raw + log kappa0``: a common rate ``kappa0`` of
  a row's Gamma variables, which leaves ``theta`` unchanged, makes ``raw`` about
  ``log base``, so that it does not have to move with ``kappa0`` (the Gamma
  variables of a row sum to about ``kappa0``). On pick-and-lift trials this
  raised the smallest bulk ESS of the model's quantities from 65-156 to
  251-341 and lowered r-hat from 1.014-1.038 to 1.008-1.010; on the benchmark
  task from 364-519 to 717-835. ``base`` (a fixed ``Dirichlet(1)``) stays
  centred. The prior is exactly Dirichlet in every form.
* ``conc`` is centred or non-centred per task and phase
  (:meth:`TaskLibrary._conc_noncentered`): centred where the counts' observed
  information about ``log conc`` exceeds its prior precision, non-centred
  where the trials cannot show overdispersion (few steps, or nearly all in one
  class; most orientation phases). On pick-and-lift trials, whose orientation
  concentrations were the slowest quantities centred, the smallest bulk ESS
  rose to 292-470; on the benchmark task, where every concentration is
  informed, all stay centred.
* The Dirichlet-multinomial is written out (``theta`` sums to one): a
  (trial, phase) row without steps, such as a phase the task does not have,
  and a zero count contribute exactly zero, so the count terms are summed over
  the list of nonzero counts only (on pick-and-lift trials about a tenth of
  the trial x phase x direction entries), and there is no ``lgamma`` of an
  underflowing ``conc * theta``.
* The normal trajectory likelihood is written with each trial's sufficient
  statistics (least-squares coefficients, residual sum of squares and the
  triangular factor of ``X'X``): its cost does not depend on the number of
  samples per trial. Trial coefficients are centred or non-centred per task and axis
  (``trial_parameterization="auto"``, :meth:`TaskLibrary._trial_noncentered`):
  centred where the trials' least-squares coefficients spread more than twice
  their sampling variance, so that the data pin each trial down (simulated
  trials of 1000 samples: bulk ESS above 800 of 600 draws), non-centred where
  trials hardly differ relative to the noise (the vertical axis of the
  simulated pick-and-lift trials: a centred funnel with ``s_trial`` gave
  r-hat 1.09 and a bulk ESS of 28, the non-centred form 1.00 and 960).
* Deterministics (``theta_*``, ``base_*``, ``traj_*`` in original units) are
  computed from the draws with NumPy after sampling.
* nutpie samples this log density through :mod:`motionpatterns.model.density`:
  the same density written out in Numba with its gradient (equal to PyMC's
  ``compile_logp``/``compile_dlogp`` of this model, tested), one kernel for
  every model size, compiled once per machine and loaded from Numba's disk
  cache afterwards. PyMC's sampler (``sampler="pymc"``) samples the PyMC
  model itself.

**Adding tasks**. :meth:`TaskLibrary.add_task` fits a new task with the shared
hyperparameters (``base_*``, ``kappa0_*``, ``conc_mu_*``) fixed at their
posterior means. The other tasks' posteriors are not touched and the new task
gets the benefit of the learnt base distributions; the cost is that the
uncertainty of the hyperparameters is not propagated to the new task and the new
task does not update them. With several tasks behind the hyperparameters this
uncertainty is small compared with that of a single task's parameters.
"""

from __future__ import annotations

import hashlib
import json
import math
import resource
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import xarray as xr
from scipy.special import gammaln

from motionpatterns import dims
from motionpatterns._interrupt import check_interrupt
from motionpatterns._lazy import LazyModule
from motionpatterns.errors import InputError, MotionPatternsError
from motionpatterns.model import basis as _basis
from motionpatterns.model.config import (
    DEFAULT_MODEL_CONFIG,
    DEFAULT_SAMPLER_CONFIG,
    DIAGNOSTICS_ATTR,
    PREDICTIVE_DRAWS,
    PRIOR_DRAWS,
    SHARED_VARS,
    merge_config,
)
from motionpatterns.model.data import (
    BASIS,
    COUNT_KINDS,
    OBS,
    POWER,
    PackedData,
    concat_draws,
    concat_packed,
    pack_tasks,
)
from motionpatterns.model.deterministics import (
    SAMPLER_GROUP,
    derive,
    is_sampler_coordinate,
    model_quantities,
    storage_precision,
    stored_draws,
)
from motionpatterns.model.diagnostics import check_convergence, diagnostics
from motionpatterns.model.distributions import dirichlet_rv, partly_centred_normal
from motionpatterns.model.parameterisation import (
    conc_noncentered,
    edges,
    local_design,
    model_coords,
    theta_noncentered,
    trajectory_stats,
    trial_noncentered,
)

if TYPE_CHECKING:
    from arviz import InferenceData
    from pymc import Model

    from motionpatterns.model.io import Groups

# imported when a model is built, sampled or its InferenceData is made (seconds)
az = LazyModule("arviz")
pm = LazyModule("pymc")
pt = LazyModule("pytensor.tensor")


class NotFittedError(MotionPatternsError, RuntimeError):
    """A result of a model was asked for before the model was fitted or loaded."""


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def _peak_rss_mib() -> float:
    """High-water mark of this process's resident memory (MiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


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
        self.model_config = merge_config(DEFAULT_MODEL_CONFIG, model_config, "model_config")
        self.sampler_config = merge_config(DEFAULT_SAMPLER_CONFIG, sampler_config, "sampler_config")
        if self.sampler_config["sampler"] not in ("nutpie", "pymc"):
            raise InputError("sampler must be 'nutpie' or 'pymc'", field="sampler")
        thin = self.sampler_config["thin"]
        if isinstance(thin, bool) or not isinstance(thin, int) or thin < 1:
            raise InputError(f"thin must be a whole number of at least 1: {thin!r}", field="thin")
        _basis.n_basis(2, self.model_config["continuity"])
        if self.model_config["likelihood"] not in ("normal", "student_t"):
            raise InputError("likelihood must be 'normal' or 'student_t'", field="likelihood")
        self.name = name
        self._idata: InferenceData | Groups | None = None
        self._model: Model | None = None
        self._packed: PackedData | None = None
        self.last_diagnostics: dict[str, float | int | str] | None = None
        self.last_timings: dict[str, float] | None = None

    # -- properties -------------------------------------------------------------
    def _require_fit(self) -> None:
        if self._idata is None:
            raise NotFittedError(
                f"{self.model_type} '{self.name}' is not fitted: call fit(data) or load(path) first"
            )

    @property
    def idata(self) -> InferenceData:
        """The complete :class:`arviz.InferenceData` of the fit (raises :class:`NotFittedError`).

        Besides the fit's own groups (:attr:`fit_groups`: ``posterior``,
        ``sample_stats``, ``observed_data``, ``constant_data`` and, for NUTS,
        ``unconstrained_posterior``) it holds, computed when first asked for and
        never stored in model files:

        * ``log_likelihood``: each training trial's, per draw
          (:mod:`motionpatterns.model.loglik`), for ``az.loo(idata,
          var_name="total")`` and ``az.compare``;
        * ``prior`` and ``prior_predictive``: :data:`PRIOR_DRAWS` draws
          (:meth:`sample_prior_predictive`);
        * ``posterior_predictive``: replicated counts and positions under
          :data:`PREDICTIVE_DRAWS` posterior draws (:meth:`sample_posterior_predictive`),

        seeded from the fit's seed, so that ``az.summary``, ``az.plot_trace``,
        ``az.plot_rank``, ``az.plot_ppc``, ``az.loo`` and ``az.compare`` need no
        other call. The predictive groups take a few seconds (the prior is
        drawn by PyMC).
        """
        idata = self.fit_groups
        groups = idata.groups()
        stored_seed = int(self.posterior.attrs.get("random_seed", -1))
        seed = None if stored_seed < 0 else stored_seed
        if "log_likelihood" not in groups:
            # each trial's log-likelihood under each draw, for az.loo and az.compare
            from motionpatterns.model.loglik import log_likelihood

            idata.add_groups(log_likelihood=log_likelihood(self))
        if "prior" not in groups:
            prior = self.sample_prior_predictive(
                draws=PRIOR_DRAWS, random_seed=None if seed is None else seed + 1
            )
            idata.add_groups(prior=prior["prior"], prior_predictive=prior["prior_predictive"])
        if "posterior_predictive" not in groups:
            self.sample_posterior_predictive(random_seed=None if seed is None else seed + 2)
        return idata

    @property
    def stored_groups(self) -> InferenceData | Groups:
        """The fit's own groups (:attr:`fit_groups`) as they are held: read from a file or
        merged, plain Datasets (:class:`motionpatterns.model.io.Groups`), so that writing
        them does not import ArviZ."""
        self._require_fit()
        assert self._idata is not None
        return self._idata

    @property
    def fit_groups(self) -> InferenceData:
        """The fit's own groups, as a model file holds them, as an InferenceData.

        ``posterior`` (the model's quantities), ``sample_stats`` (NUTS),
        ``observed_data``, ``constant_data`` and, for NUTS,
        ``unconstrained_posterior`` (:data:`SAMPLER_GROUP`), plus whatever
        :attr:`idata` has added; nothing is computed. A model read from a file
        holds its groups as plain xarray Datasets
        (:class:`motionpatterns.model.io.Groups`) until this is first asked for.
        """
        from motionpatterns.model.io import Groups

        self._require_fit()
        assert self._idata is not None
        if isinstance(self._idata, Groups):
            self._idata = self._idata.to_arviz()
        return self._idata

    @property
    def posterior(self) -> xr.Dataset:
        """The posterior group (raises :class:`NotFittedError`)."""
        self._require_fit()
        assert self._idata is not None
        return self._idata["posterior"]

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
    def model(self) -> Model:
        """The PyMC model of the fitted data (raises :class:`NotFittedError`)."""
        self._require_fit()
        if self._model is None:
            self._model = self._build(self.packed, None, predictive=True)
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
    def build_model(self, data: Mapping[str, xr.Dataset] | xr.Dataset) -> Model:
        """Create the generative PyMC model of the given tasks.

        This model has the observed variables (``counts_dir``, ``counts_ori``,
        ``position``) and the deterministics; it is the one used for prior and
        posterior predictive draws. :meth:`fit` samples an equivalent model
        whose likelihood is written with sufficient statistics (see the module
        docstring): the same free variables and the same posterior.

        Parameters
        ----------
        data : mapping of str to xarray.Dataset, or xarray.Dataset
            One dataset per task (a single dataset is one task named by its
            ``task`` attribute).

        Returns
        -------
        pymc.Model
        """
        return self._build(self._pack(data), None, predictive=True)

    def edges(self, packed: PackedData) -> list[np.ndarray]:
        """Each task's segment edges of the basis under this model's settings."""
        return edges(self.model_config, packed)

    def local_design(self, packed: PackedData) -> np.ndarray:
        """Each sample's basis row on its own task's edges, shape (obs, basis)."""
        return local_design(self.model_config, packed)

    def _data_values(
        self,
        packed: PackedData,
        fixed: Mapping[str, np.ndarray] | None = None,
        predictive: bool = False,
    ) -> dict[str, np.ndarray]:
        """Values of the model's data containers (names as in :meth:`_build`)."""
        out: dict[str, np.ndarray] = {"task_of_trial": packed.task_of_trial}
        for key, value in (fixed or {}).items():
            out[f"{key}_fixed"] = np.asarray(value, dtype=np.float64)
        for kind, (name, _) in COUNT_KINDS.items():
            if kind not in packed.counts:
                continue
            out[f"theta_{kind}_noncentered"] = theta_noncentered(self.model_config, packed, kind)
            out[f"conc_{kind}_noncentered"] = conc_noncentered(self.model_config, packed, kind)
            counts = packed.counts[kind]
            if predictive:
                out[f"{name}_data"] = counts
                out[f"n_{kind}"] = packed.totals(kind)
                continue
            # the Dirichlet-multinomial is evaluated only where a count is nonzero
            trial, phase, feat = np.nonzero(counts)
            out[f"{kind}_nz_trial"] = trial.astype(np.int64)
            out[f"{kind}_nz_phase"] = phase.astype(np.int64)
            out[f"{kind}_nz_feature"] = feat.astype(np.int64)
            out[f"{kind}_nz_count"] = counts[trial, phase, feat].astype(np.float64)
            out[f"n_{kind}"] = packed.totals(kind).astype(np.float64)
            # the Dirichlet-multinomial's normalising terms, constant in the parameters
            out[f"{kind}_loglik_const"] = np.asarray(
                float(np.sum(gammaln(packed.totals(kind) + 1.0)) - np.sum(gammaln(counts + 1.0)))
            )
        if packed.has_trajectory:
            assert packed.trial_of_obs is not None and packed.y is not None
            assert packed.center is not None and packed.scale is not None
            task_of_obs = packed.task_of_trial[packed.trial_of_obs]
            out["center"] = packed.center
            out["scale"] = packed.scale
            out["traj_trial_noncentered"] = trial_noncentered(self.model_config, packed)
            if predictive or self.model_config["likelihood"] == "student_t":
                out["design"] = self.local_design(packed)
                out["trial_of_obs"] = packed.trial_of_obs
                out["task_of_obs"] = task_of_obs
            if predictive:
                out["position_data"] = packed.y
                out["center_obs"] = packed.center[task_of_obs]
                out["scale_obs"] = packed.scale[task_of_obs]
            elif self.model_config["likelihood"] == "student_t":
                out["position_std"] = (packed.y - packed.center[task_of_obs]) / packed.scale[
                    task_of_obs
                ]
                out["position_loglik_const"] = np.asarray(
                    -float(np.sum(np.log(packed.scale[task_of_obs])))
                )
            else:
                out.update(trajectory_stats(self.model_config, packed))
        return out

    def _build(
        self,
        packed: PackedData,
        fixed: Mapping[str, np.ndarray] | None,
        predictive: bool = False,
    ) -> Model:
        """The PyMC model: generative (``predictive``) or the sampler's equivalent."""
        cfg = self.model_config
        fixed = dict(fixed or {})
        coords = model_coords(self.model_config, packed)
        values = self._data_values(packed, fixed, predictive)
        n_task = len(coords[dims.TASK])
        n_phase = len(coords[dims.PHASE])

        def data(name: str, dim_names: tuple[str, ...] | None = None) -> Any:
            return pm.Data(name, values[name], dims=dim_names)

        with pm.Model(coords=coords) as model:
            tot = data("task_of_trial", (dims.TRIAL,))
            for kind, (name, fdim) in COUNT_KINDS.items():
                if kind not in packed.counts:
                    continue
                n_feat = len(coords[fdim])

                def shared(var: str, make: Any, kind: str = kind) -> Any:
                    key = f"{var}_{kind}"
                    if key in fixed:
                        return data(f"{key}_fixed")
                    return make(key)

                def make_base(key: str, nf: int = n_feat, fd: str = fdim) -> Any:
                    a = np.full((n_phase, nf), float(cfg["base_alpha"]))
                    base = dirichlet_rv(key, a, None, (dims.PHASE, fd))
                    if predictive:
                        base = pm.Deterministic(key, base, dims=(dims.PHASE, fd))
                    return base

                base = shared("base", make_base)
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
                tdims = (dims.TASK, dims.PHASE, fdim)
                nc = data(f"theta_{kind}_noncentered", tdims)
                a_theta = pt.ones((n_task, 1, 1)) * (kappa0 * base)[None, :, :]
                theta = dirichlet_rv(f"theta_{kind}", a_theta, nc, tdims, pt.log(kappa0))
                # centred (0) or non-centred (1) per task and phase (_conc_noncentered)
                cnc = data(f"conc_{kind}_noncentered", (dims.TASK, dims.PHASE))
                log_conc = partly_centred_normal(
                    f"conc_{kind}_raw",
                    conc_mu,
                    float(cfg["conc_log_sd"]),
                    cnc,
                    (dims.TASK, dims.PHASE),
                )
                conc = pt.exp(log_conc)
                if predictive:
                    conc = pm.Deterministic(f"conc_{kind}", conc, dims=(dims.TASK, dims.PHASE))
                    theta = pm.Deterministic(f"theta_{kind}", theta, dims=tdims)
                    counts = data(f"{name}_data", (dims.TRIAL, dims.PHASE, fdim))
                    n = data(f"n_{kind}", (dims.TRIAL, dims.PHASE))
                    alpha = conc[tot][:, :, None] * theta[tot]
                    pm.DirichletMultinomial(
                        name, n=n, a=alpha, observed=counts, dims=(dims.TRIAL, dims.PHASE, fdim)
                    )
                    continue
                # the Dirichlet-multinomial log-likelihood written out (theta sums to 1):
                # a row without steps (a phase the task does not have) and a zero count
                # contribute exactly zero, so the count terms are summed over the
                # nonzero counts only (a list of trial, phase, feature and count)
                c_trial = conc[tot]
                r = data(f"{kind}_nz_trial")
                ph = data(f"{kind}_nz_phase")
                ft = data(f"{kind}_nz_feature")
                x = data(f"{kind}_nz_count")
                alpha = c_trial[r, ph] * theta[tot[r], ph, ft]
                n = data(f"n_{kind}", (dims.TRIAL, dims.PHASE))
                loglik = (
                    pt.sum(pt.gammaln(c_trial) - pt.gammaln(n + c_trial))
                    + pt.sum(pt.gammaln(x + alpha) - pt.gammaln(alpha))
                    + data(f"{kind}_loglik_const")
                )
                pm.Potential(f"{name}_loglik", loglik)
            if packed.has_trajectory:
                self._build_trajectory(packed, coords, data, tot, predictive)
        return model

    def _build_trajectory(
        self,
        packed: PackedData,
        coords: dict[str, list[Any]],
        data: Any,
        tot: Any,
        predictive: bool,
    ) -> None:
        cfg = self.model_config
        tdims = (dims.TASK, dims.AXIS, BASIS)
        rdims = (dims.TRIAL, dims.AXIS, BASIS)
        z_task = pm.Normal("traj_task_z", 0.0, float(cfg["coef_prior_sd"]), dims=tdims)
        sd_trial = pm.HalfNormal(
            "traj_trial_sd_z", float(cfg["trial_sd_prior"]), dims=(dims.TASK, dims.AXIS)
        )
        sd_noise = pm.HalfNormal(
            "traj_noise_sd_z", float(cfg["noise_sd_prior"]), dims=(dims.TASK, dims.AXIS)
        )
        # per (task, axis): centred (0) or non-centred (1) trial coefficients
        nc = data("traj_trial_noncentered", (dims.TASK, dims.AXIS))[tot][:, :, None]
        z_trial = partly_centred_normal(
            "traj_trial_raw", z_task[tot], sd_trial[tot][:, :, None], nc, rdims
        )
        if predictive:
            z_trial = pm.Deterministic("traj_trial_z", z_trial, dims=rdims)
        student = cfg["likelihood"] == "student_t"
        if predictive or student:
            x = data("design", (OBS, BASIS))
            tro = data("trial_of_obs", (OBS,))
            too = data("task_of_obs", (OBS,))
            mean_std = (x[:, None, :] * z_trial[tro]).sum(axis=-1)  # (obs, axis)
        if predictive:
            center_obs = data("center_obs", (OBS, dims.AXIS))
            scale_obs = data("scale_obs", (OBS, dims.AXIS))
            mu = center_obs + scale_obs * mean_std
            sigma = scale_obs * sd_noise[too]
            y = data("position_data", (OBS, dims.AXIS))
            if student:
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
            self._trajectory_deterministics(packed, data, z_task, z_trial, sd_trial, sd_noise, tot)
        elif student:
            dist = pm.StudentT.dist(nu=float(cfg["student_t_nu"]), mu=mean_std, sigma=sd_noise[too])
            loglik = pm.logp(dist, data("position_std", (OBS, dims.AXIS))).sum()
            pm.Potential("position_loglik", loglik + data("position_loglik_const"))
        else:
            d = z_trial - data("traj_z_ls", rdims)
            q = (data("traj_r_factor")[:, None, :, :] * d[:, :, None, :]).sum(axis=-1)
            ss = data("traj_rss", (dims.TRIAL, dims.AXIS)) + (q * q).sum(axis=-1)
            sd = sd_noise[tot]
            n_obs = data("traj_n_obs", (dims.TRIAL,))[:, None]
            loglik = (-0.5 * ss / (sd * sd) - n_obs * pt.log(sd)).sum()
            pm.Potential("position_loglik", loglik + data("traj_loglik_const"))

    def _trajectory_deterministics(
        self,
        packed: PackedData,
        data: Any,
        z_task: Any,
        z_trial: Any,
        sd_trial: Any,
        sd_noise: Any,
        tot: Any,
    ) -> None:
        """Trajectory deterministics in the original units (the generative model's)."""
        cfg = self.model_config
        center = data("center", (dims.TASK, dims.AXIS))
        scale = data("scale", (dims.TASK, dims.AXIS))
        nb = z_task.shape[-1]
        e0 = pt.eq(pt.arange(nb), 0).astype("float64")
        task_coef = pm.Deterministic(
            "traj_task_coef",
            scale[:, :, None] * z_task + center[:, :, None] * e0,
            dims=(dims.TASK, dims.AXIS, BASIS),
        )
        pm.Deterministic(
            "traj_trial_coef",
            scale[tot][:, :, None] * z_trial + center[tot][:, :, None] * e0,
            dims=(dims.TRIAL, dims.AXIS, BASIS),
        )
        pm.Deterministic("traj_trial_sd", scale * sd_trial, dims=(dims.TASK, dims.AXIS))
        pm.Deterministic("traj_noise_sd", scale * sd_noise, dims=(dims.TASK, dims.AXIS))
        lmap = np.stack(
            [_basis.local_coefficient_map(e, cfg["continuity"]) for e in self.edges(packed)]
        )  # (task, segment, power, basis)
        seg = (pt.as_tensor_variable(lmap)[:, :, None, :, :] * task_coef[:, None, :, None, :]).sum(
            axis=-1
        )
        pm.Deterministic("traj_segment_coef", seg, dims=(dims.TASK, dims.SEGMENT, dims.AXIS, POWER))

    def _derive(
        self,
        free: xr.Dataset,
        packed: PackedData,
        fixed: Mapping[str, np.ndarray] | None = None,
    ) -> xr.Dataset:
        """The posterior of the model's quantities from the sampler's draws (:func:`derive`)."""
        return derive(self.model_config, free, packed, fixed)

    # -- fitting ----------------------------------------------------------------
    def _sample(
        self,
        packed: PackedData,
        fixed: Mapping[str, np.ndarray] | None,
        random_seed: int | None,
        overrides: Mapping[str, Any],
    ) -> InferenceData:
        cfg = merge_config(self.sampler_config, overrides, "sampler_config")
        start = time.perf_counter()
        compile_s = 0.0
        if cfg["sampler"] == "nutpie":
            import nutpie

            from .density import sampler_model

            compiled = sampler_model(
                self._data_values(packed, fixed),
                self.model_config,
                model_coords(self.model_config, packed),
            )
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
            model = self._build(packed, fixed)
            with model:
                # compiling here keeps compile and sampling times apart; pm.sample
                # compiles the same graphs again from PyTensor's cache
                model.compile_logp()
                model.compile_dlogp()
                compile_s = time.perf_counter() - start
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
        # the samplers catch Ctrl-C and return the draws so far (perhaps none): an interrupted
        # run stops here, not later on a posterior cut short
        check_interrupt()
        sample_s = time.perf_counter() - start - compile_s
        # every `thin`-th draw is kept (config.DEFAULT_SAMPLER_CONFIG); divergences of all
        thin = slice(None, None, int(cfg["thin"]))
        divergences = int(np.asarray(raw.sample_stats["diverging"].values).sum())
        free = raw.posterior.isel(draw=thin)
        free = storage_precision(free[[v for v in free.data_vars if not str(v).endswith("__")]])
        free.attrs = {
            "sampler": cfg["sampler"],
            "random_seed": -1 if random_seed is None else int(random_seed),
        }
        posterior = self._derive(free, packed, fixed)
        coordinates = free[[v for v in free.data_vars if is_sampler_coordinate(v)]]
        idata = az.InferenceData(
            posterior=posterior,
            unconstrained_posterior=coordinates,
            sample_stats=raw.sample_stats.isel(draw=thin),
            observed_data=packed.observed_dataset(),
            constant_data=packed.constant_dataset(),
        )
        report = diagnostics(idata, model_quantities(idata.posterior))
        report["divergences"] = divergences
        # "draws" are the kept draws per chain; these say how many were sampled
        report["draws_sampled"] = int(raw.posterior.sizes["draw"])
        report["thin"] = int(cfg["thin"])
        self.last_diagnostics = report
        # kept with the model file: what a report or `learn --json` shows of the sampler
        idata.posterior.attrs[DIAGNOSTICS_ATTR] = json.dumps(report, sort_keys=True)
        self.last_timings = {
            "compile_s": compile_s,
            "sample_s": sample_s,
            "total_s": time.perf_counter() - start,
            "peak_rss_mib": _peak_rss_mib(),
        }
        if cfg["check_convergence"]:
            check_convergence(report, float(cfg["rhat_max"]), float(cfg["ess_min"]), stacklevel=4)
        return idata

    def fit(
        self,
        data: Mapping[str, xr.Dataset] | xr.Dataset,
        random_seed: int | None = None,
        method: str = "nuts",
        **sampler_overrides: Any,
    ) -> InferenceData:
        """Sample the posterior of all tasks with NUTS, or draw the closed-form one.

        Parameters
        ----------
        data : mapping of str to xarray.Dataset, or xarray.Dataset
            The tasks' datasets.
        random_seed : int, optional
            Seed of the sampler.
        method : {"nuts", "fast"}
            NUTS on this model, or the empirical-Bayes approximation of
            :mod:`motionpatterns.model.fast` (one chain; ``draws`` may be
            overridden).
        **sampler_overrides
            Keys of :attr:`sampler_config` overridden for this call.

        Returns
        -------
        arviz.InferenceData
            With ``posterior`` (the model's quantities), ``sample_stats``,
            ``observed_data`` and ``constant_data``; a NUTS fit also has the
            sampler's coordinates in ``unconstrained_posterior``
            (:data:`SAMPLER_GROUP`), from which its posterior is derived.

        Warns
        -----
        ConvergenceWarning
            When r-hat, bulk ESS or divergences fail the configured checks.

        Notes
        -----
        :attr:`last_diagnostics` holds the convergence summary
        (:func:`~motionpatterns.model.diagnostics.diagnostics`) and
        :attr:`last_timings` the seconds spent compiling (``compile_s``; with
        nutpie the log-density kernel of :mod:`motionpatterns.model.density`:
        about 10 s once per machine, a load from Numba's disk cache in a new
        process, nothing later in the process) and sampling (``sample_s``), and
        the process's peak resident memory so far (``peak_rss_mib``).
        """
        if method == "fast":
            idata, packed = self._fit_fast(data, random_seed, sampler_overrides.get("draws"))
            self.set_fit(idata, packed)
            return self.fit_groups
        if method != "nuts":
            raise InputError(f"method must be 'nuts' or 'fast', got {method!r}", field="method")
        packed = self._pack(data)
        idata = self._sample(packed, None, random_seed, sampler_overrides)
        self._packed = packed
        self._idata = idata
        self._model = None
        return idata

    def _fit_fast(
        self,
        data: Mapping[str, xr.Dataset] | xr.Dataset,
        random_seed: int | None,
        draws: int | None = None,
        shared: Mapping[str, np.ndarray] | None = None,
    ) -> tuple[Any, PackedData]:
        """The closed-form posterior of ``data`` with this model's basis settings and priors."""
        from motionpatterns.model.fast import DEFAULT_FAST_CONFIG, fit_fast

        # a Dataset is itself a Mapping (of variables): tell the two apart by type
        tasks = {self.name: data} if isinstance(data, xr.Dataset) else data
        cfg = {k: v for k, v in self.model_config.items() if k in DEFAULT_FAST_CONFIG}
        if draws is not None:
            cfg["draws"] = int(draws)
        return fit_fast(
            tasks, random_seed=random_seed, config=cfg, inference_data=False, shared=shared
        )

    def diagnostics(self) -> dict[str, float | int | str]:
        """Convergence summary of the model's quantities (see :func:`model_quantities`)."""
        return diagnostics(self.fit_groups, model_quantities(self.posterior))

    # -- predictive -------------------------------------------------------------
    def sample_prior_predictive(
        self,
        data: Mapping[str, xr.Dataset] | xr.Dataset | None = None,
        draws: int = 200,
        random_seed: int | None = None,
    ) -> InferenceData:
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
            # forward draws of a small graph: PyTensor's Python linker starts in a
            # second where compiling the graph to C takes a minute on a fresh machine
            return pm.sample_prior_predictive(
                draws=draws, random_seed=random_seed, compile_kwargs={"mode": "FAST_COMPILE"}
            )

    def sample_posterior_predictive(
        self,
        random_seed: int | None = None,
        var_names: list[str] | None = None,
        extend: bool = True,
        draws: int | None = PREDICTIVE_DRAWS,
    ) -> InferenceData:
        """Draw replicated observations from the posterior predictive.

        For each of ``draws`` posterior draws (evenly spaced in each chain; all
        with ``None``) and each training trial: its counts in each phase from
        the Dirichlet-multinomial with the draw's ``conc * theta`` and the
        trial's number of steps, and its positions at the observed times from
        the trial's curve plus noise (normal or Student-t, as the likelihood).
        The trial's curve is its coefficients' draw where the posterior has
        them (NUTS) and otherwise one drawn from the task curve and the
        trial-to-trial spread (the closed-form posterior). Drawn with NumPy from
        the posterior's quantities, so it holds for every fit alike, tasks
        added with fixed shared hyperparameters included.

        Parameters
        ----------
        random_seed : int, optional
        var_names : list of str, optional
            Observed variables to draw (``counts_dir``, ``counts_ori``,
            ``position``); all by default.
        extend : bool
            Add (or replace) the ``posterior_predictive`` group of :attr:`idata`.
        draws : int or None
            Posterior draws to replicate under, at most; ``None``: all.

        Returns
        -------
        arviz.InferenceData
            With ``posterior_predictive`` and ``observed_data`` groups.
        """
        from motionpatterns.model.predictive import posterior_predictive

        packed = self.packed
        post = self.posterior
        if draws is not None:
            step = max(1, math.ceil(post.sizes["chain"] * post.sizes["draw"] / int(draws)))
            post = post.isel(draw=slice(None, None, step))
        design = self.local_design(packed) if packed.has_trajectory else None
        nu = float(self.model_config["student_t_nu"])
        student = self.model_config["likelihood"] == "student_t"
        pp = posterior_predictive(
            post, packed, design, nu if student else None, np.random.default_rng(random_seed)
        )
        if var_names is not None:
            pp = pp[list(var_names)]
        if extend:
            idata = self.fit_groups
            if "posterior_predictive" in idata.groups():
                del idata.posterior_predictive  # type: ignore[attr-defined]
            idata.add_groups(posterior_predictive=pp)
        return az.InferenceData(posterior_predictive=pp, observed_data=packed.observed_dataset())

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
        xs = np.stack([_basis.design(grid, e, cont) for e in self.edges(packed)])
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
        method: str = "nuts",
    ) -> InferenceData:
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
            (:meth:`shared_posterior_means`) by default (NUTS only).
        method : {"nuts", "fast"}
            As :meth:`fit`; the closed-form posterior of a task depends on that
            task's trials alone, so the others are kept as they are.

        Returns
        -------
        arviz.InferenceData
            The new task's own fit. :attr:`idata` is extended: task- and trial-
            level posterior variables are concatenated with the new task's, the
            shared ones, ``sample_stats`` and the other tasks are unchanged.
        """
        if method == "fast":
            return self._add_task_fast(name, data, random_seed)
        if method != "nuts":
            raise InputError(f"method must be 'nuts' or 'fast', got {method!r}", field="method")
        old = self.packed
        new = pack_tasks({name: data})
        combined = concat_packed(old, new)  # validates compatibility
        fixed = dict(shared) if shared is not None else self.shared_posterior_means()
        new_idata = self._sample(new, fixed, random_seed, {})
        post_old, post_new = self.posterior, new_idata["posterior"]
        if (post_old.sizes["chain"], post_old.sizes["draw"]) != (
            post_new.sizes["chain"],
            post_new.sizes["draw"],
        ):
            raise InputError("chains and draws must equal those of the library fit", field="draws")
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
        groups = {
            "sample_stats": self.fit_groups["sample_stats"],
            "observed_data": combined.observed_dataset(),
            "constant_data": combined.constant_dataset(),
        }
        if SAMPLER_GROUP in self.fit_groups.groups():
            # the library's coordinates and the new task's, and the posterior derived from
            # them as a model file's is read back (the added task with its fixed values)
            parts = [self.fit_groups[SAMPLER_GROUP], new_idata[SAMPLER_GROUP]]
            coordinates = concat_draws(parts, keep_shared=True)
            draws = stored_draws(post_old.assign_attrs(attrs), coordinates)
            groups["posterior"] = self._derive(draws, combined)
            groups[SAMPLER_GROUP] = coordinates
        else:
            merged = concat_draws([post_old, post_new], keep_shared=True)
            groups["posterior"] = merged.assign_attrs(attrs)
        self._idata = az.InferenceData(**groups)
        self._packed = combined
        self._model = None
        return new_idata

    def _add_task_fast(self, name: str, data: xr.Dataset, random_seed: int | None) -> Any:
        old = self.posterior
        # the new task under the library's shared hyperparameters, as with NUTS
        shared = self.shared_posterior_means()
        new_idata, new_packed = self._fit_fast(
            {name: data}, random_seed, draws=old.sizes["draw"], shared=shared or None
        )
        per_task = [v for v in old.data_vars if dims.TASK in old[v].dims]
        new_post = new_idata.posterior
        merged = xr.concat([old[per_task], new_post[per_task]], dim=dims.TASK, data_vars="all")
        for v in old.data_vars:
            if v not in per_task:  # the shared hyperparameters stay the library's
                merged[v] = old[v]
        merged.attrs = dict(old.attrs)
        combined = concat_packed(self.packed, new_packed)
        from motionpatterns.model.io import Groups

        groups = {
            "posterior": merged,
            "observed_data": combined.observed_dataset(),
            "constant_data": combined.constant_dataset(),
        }
        self.set_fit(Groups(groups), combined)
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

        return load(path, (TaskLibrary, TaskModel))

    def set_fit(self, idata: Any, packed: PackedData) -> TaskLibrary:
        """Take a posterior fitted elsewhere (the closed-form fit, a merge); returns ``self``.

        Parameters
        ----------
        idata : arviz.InferenceData or motionpatterns.model.io.Groups
            The posterior and the data groups, in this model's variables.
        packed : PackedData
            The data it was fitted to.
        """
        self._idata, self._packed = idata, packed
        return self

    def _restore(self, idata: InferenceData | Groups) -> None:
        """Take the groups of a model file; a NUTS fit's posterior is derived again.

        The file holds the sampler's coordinates (:data:`SAMPLER_GROUP`, float32)
        and :data:`FREE_QUANTITIES`; the other quantities are recomputed from
        them by :meth:`_derive`, as at the fit.
        """
        from motionpatterns.model.io import Groups

        packed = PackedData.from_groups(idata["observed_data"], idata["constant_data"])
        if SAMPLER_GROUP in idata.groups():
            groups = {g: idata[g] for g in idata.groups()}
            draws = stored_draws(idata["posterior"], idata[SAMPLER_GROUP])
            groups["posterior"] = self._derive(draws, packed)
            groups[SAMPLER_GROUP] = idata[SAMPLER_GROUP].astype(np.float64)
            idata = Groups(groups)
        self._idata = idata
        self._packed = packed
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

    def add_task(self, *args: Any, **kwargs: Any) -> InferenceData:
        """Not available for a single task: use :class:`TaskLibrary`."""
        raise NotImplementedError("a TaskModel holds one task; use TaskLibrary.add_task")


def load(path: str | Path) -> TaskLibrary:
    """Read and verify a model file: a :class:`TaskLibrary` or a :class:`TaskModel`.

    See :func:`motionpatterns.model.io.load` for what is checked.
    """
    return TaskLibrary.load(path)
