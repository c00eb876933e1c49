"""A library of learned tasks: the fitted model plus how its trials were described.

:class:`MotionLibrary` chains :func:`motionpatterns.pipeline.prepare_task` and the
hierarchical model (:class:`motionpatterns.model.TaskLibrary`). It keeps what a
new trial needs to be described exactly as the training trials were: the
pipeline configuration and, per task, its phase names and phase grammar.

Tasks with different phase structures (a push has no lift) share one model: the
``phase`` coordinate of the model is the union of the tasks' phases, merged in
grammar order, and a task's trials have zero counts in the phases it does not
have (a Dirichlet-multinomial with ``n = 0`` contributes nothing), so those
parameters keep their prior and are never used for that task. The trajectory
part needs the same number of pieces for every task: a task with fewer phases
has its longest pieces halved until it has as many knots as the union.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError, ModelFileError, MotionPatternsError
from motionpatterns.pipeline import merge_config, prepare_task

#: posterior attributes holding the library's description settings
LIBRARY_ATTR = "mp_library"
LIBRARY_HASH_ATTR = "mp_library_sha256"


def merge_phase_orders(orders: Sequence[Sequence[str]]) -> list[str]:
    """Union of phase sequences that keeps every sequence's order.

    A phase seen for the first time is placed right after the phase that
    precedes it in its own sequence. Raises when two sequences order two phases
    in opposite ways.
    """
    out: list[str] = []
    for seq in orders:
        prev = -1
        for name in seq:
            if name in out:
                i = out.index(name)
                if i < prev:
                    raise InputError(
                        f"phase orders conflict at '{name}': {list(seq)} vs {out}", field=dims.PHASE
                    )
                prev = i
            else:
                out.insert(prev + 1, name)
                prev += 1
    return out


def _knots(bounds: np.ndarray, n_pieces: int) -> np.ndarray:
    """Phase bounds with the longest pieces halved until there are ``n_pieces``."""
    b = np.asarray(bounds, dtype=float)
    while b.size - 1 < n_pieces:
        i = int(np.argmax(np.diff(b)))
        b = np.insert(b, i + 1, 0.5 * (b[i] + b[i + 1]))
    return b


def _to_union(data: xr.Dataset, phases: list[str]) -> xr.Dataset:
    from motionpatterns.model.data import COUNTS_DIR, COUNTS_ORI, PHASE_BOUNDS, PHASE_EDGE

    counts = [v for v in (COUNTS_DIR, COUNTS_ORI) if v in data]
    out = data.reindex({dims.PHASE: phases}, fill_value=dict.fromkeys(counts, 0))
    if PHASE_BOUNDS in out:
        knots = _knots(out[PHASE_BOUNDS].values, len(phases))
        out = out.drop_vars(PHASE_BOUNDS)
        out[PHASE_BOUNDS] = xr.DataArray(knots, dims=(PHASE_EDGE,))
    return out


def task_datasets(packed) -> dict[str, xr.Dataset]:
    """The model inputs of each task, rebuilt from the packed arrays of a fit."""
    from motionpatterns.model.data import COUNT_KINDS, PHASE_BOUNDS, PHASE_EDGE

    c = packed.coords
    out: dict[str, xr.Dataset] = {}
    for g, task in enumerate(c[dims.TASK]):
        rows = np.flatnonzero(packed.task_of_trial == g)
        labels = [c[dims.TRIAL][r].split("/", 1)[-1] for r in rows]
        ds = xr.Dataset()
        for kind, (name, fdim) in COUNT_KINDS.items():
            if kind in packed.counts:
                ds[name] = xr.DataArray(
                    packed.counts[kind][rows],
                    dims=(dims.TRIAL, dims.PHASE, fdim),
                    coords={dims.TRIAL: labels, dims.PHASE: c[dims.PHASE], fdim: c[fdim]},
                )
        if packed.has_trajectory:
            grid = np.unique(packed.t_obs[np.isin(packed.trial_of_obs, rows)])
            pos = np.full((rows.size, grid.size, packed.y.shape[1]), np.nan)
            for k, r in enumerate(rows):
                sel = packed.trial_of_obs == r
                pos[k, np.searchsorted(grid, packed.t_obs[sel])] = packed.y[sel]
            ds[dims.POSITION] = xr.DataArray(
                pos,
                dims=(dims.TRIAL, dims.NTIME, dims.AXIS),
                coords={dims.TRIAL: labels, dims.NTIME: grid, dims.AXIS: c[dims.AXIS]},
            )
            ds[PHASE_BOUNDS] = xr.DataArray(packed.phase_bounds[g], dims=(PHASE_EDGE,))
        out[str(task)] = ds
    return out


class MotionLibrary:
    """Learned tasks that new trials are matched against and classified into.

    Parameters
    ----------
    config : dict, optional
        Pipeline settings (:data:`motionpatterns.pipeline.DEFAULT_CONFIG`).
    model_config, sampler_config : dict, optional
        Settings of :class:`motionpatterns.model.TaskLibrary`.
    trajectory : bool
        Include the piecewise-quadratic trajectory in the model (default True).
    method : {"fast", "nuts"}
        ``"fast"``: the closed-form empirical-Bayes posterior of
        :mod:`motionpatterns.model.fast` (milliseconds); ``"nuts"``: the full
        hierarchical model sampled with NUTS (minutes).

    Attributes
    ----------
    model_ : motionpatterns.model.TaskLibrary
        The fitted model.
    task_phases_ : dict of str to list of str
        Each task's phases, in order.
    task_grammar_ : dict of str to dict or None
        Each task's phase grammar (``PhaseGrammar.to_dict()``), None for tasks
        segmented kinematically (position-only trials).
    data_ : dict of str to xarray.Dataset
        The model inputs of each task, in the task's own phases.
    """

    def __init__(
        self,
        config: Mapping[str, Mapping[str, Any]] | None = None,
        model_config: Mapping[str, Any] | None = None,
        sampler_config: Mapping[str, Any] | None = None,
        trajectory: bool = True,
        method: str = "fast",
    ) -> None:
        self.config = config
        self.model_config = model_config
        self.sampler_config = sampler_config
        self.trajectory = trajectory
        self.method = method

    # -- learning ---------------------------------------------------------------
    def _prepare(self, task: str, trials: Sequence[xr.Dataset]) -> xr.Dataset:
        cfg = merge_config(self.config)
        data = prepare_task(trials, cfg, task=task, trajectory=self.trajectory)
        if data.attrs["segmentation"].startswith("kinematic"):
            grammar = None
        else:
            from motionpatterns.phases import get_grammar

            grammar = get_grammar(data.attrs["grammar"]).to_dict()
        from motionpatterns.io.format import hand_position

        self.units_ = str(hand_position(trials[0]).attrs.get("units", ""))
        self.task_phases_[task] = [str(p) for p in data[dims.PHASE].values]
        self.task_grammar_[task] = grammar
        self.data_[task] = data
        return data

    def fit(
        self,
        trials_by_task: Mapping[str, Sequence[xr.Dataset]],
        random_seed: int | None = None,
    ) -> MotionLibrary:
        """Describe the trials of every task and fit the model; returns ``self``."""
        from motionpatterns.model import TaskLibrary

        if self.method not in ("fast", "nuts"):
            raise InputError(
                f"unknown method {self.method!r}; use 'fast' or 'nuts'", field="method"
            )
        if not trials_by_task:
            raise InputError("no task given", field=dims.TASK)
        self.task_phases_: dict[str, list[str]] = {}
        self.task_grammar_: dict[str, dict[str, Any] | None] = {}
        self.data_: dict[str, xr.Dataset] = {}
        for task, trials in trials_by_task.items():
            self._prepare(str(task), trials)
        self.phases_ = merge_phase_orders(list(self.task_phases_.values()))
        union = {t: _to_union(d, self.phases_) for t, d in self.data_.items()}
        self.model_ = TaskLibrary(self.model_config, self.sampler_config, name="library")
        if self.method == "nuts":
            self.model_.fit(union, random_seed=random_seed)
        else:
            from motionpatterns.model.fast import fit_fast

            cfg = self.model_.model_config
            fast = {k: cfg[k] for k in ("continuity", "segments_per_phase")}
            idata, packed = fit_fast(union, random_seed=random_seed, config=fast)
            self.model_._idata, self.model_._packed = idata, packed
        return self

    def add_task(
        self, task: str, trials: Sequence[xr.Dataset], random_seed: int | None = None
    ) -> MotionLibrary:
        """Learn one more task without refitting the others (shared hyperparameters fixed)."""
        self._require_fit()
        if task in self.task_phases_:
            raise InputError(f"task '{task}' is already in the library", field=dims.TASK)
        data = self._prepare(task, trials)
        missing = [str(p) for p in data[dims.PHASE].values if p not in self.phases_]
        if missing and self.method == "nuts":
            del self.task_phases_[task], self.task_grammar_[task], self.data_[task]
            raise InputError(
                f"phases {missing} are not in the library's phases {self.phases_}; "
                "learn the tasks together instead",
                field=dims.PHASE,
            )
        if missing:
            # new phases: redraw every task over the extended phase set from the same
            # closed form; each task's posterior still depends on its own trials only
            from motionpatterns.model.fast import fit_fast

            old = task_datasets(self.model_.packed)
            self.phases_ = merge_phase_orders([self.phases_, list(self.task_phases_[task])])
            union_all = {t: _to_union(d, self.phases_) for t, d in old.items()}
            union_all[task] = _to_union(data, self.phases_)
            cfg = self.model_.model_config
            fast = {k: cfg[k] for k in ("continuity", "segments_per_phase")}
            fast["draws"] = self.model_.posterior.sizes["draw"]
            idata, packed = fit_fast(union_all, random_seed=random_seed, config=fast)
            self.model_._idata, self.model_._packed = idata, packed
            return self
        union = _to_union(data, self.phases_)
        if self.method == "nuts":
            self.model_.add_task(task, union, random_seed=random_seed)
            return self
        # the fast posterior of each task depends on that task's data alone
        import arviz as az

        from motionpatterns.model.data import concat_packed
        from motionpatterns.model.fast import fit_fast

        cfg = self.model_.model_config
        fast = {k: cfg[k] for k in ("continuity", "segments_per_phase")}
        fast["draws"] = self.model_.posterior.sizes["draw"]
        new_idata, new_packed = fit_fast({task: union}, random_seed=random_seed, config=fast)
        old = self.model_.posterior
        merged = xr.concat([old, new_idata.posterior], dim=dims.TASK, data_vars="all")
        merged.attrs = dict(old.attrs)
        combined = concat_packed(self.model_.packed, new_packed)
        self.model_._idata = az.InferenceData(
            posterior=merged,
            observed_data=combined.observed_dataset(),
            constant_data=combined.constant_dataset(),
        )
        self.model_._packed = combined
        return self

    # -- state ------------------------------------------------------------------
    def _require_fit(self) -> None:
        if not hasattr(self, "model_"):
            raise MotionPatternsError("the library is not fitted yet: call fit() or load()")

    @property
    def tasks(self) -> list[str]:
        """Names of the learned tasks, in model order."""
        self._require_fit()
        return self.model_.tasks

    def task_config(self, task: str) -> dict[str, dict[str, Any]]:
        """Pipeline settings that describe a new trial in ``task``'s phases."""
        self._require_fit()
        cfg = merge_config(self.config)
        grammar = self.task_grammar_[task]
        if grammar is None:
            cfg["segment"]["n_phases"] = len(self.task_phases_[task])
            cfg["segment"]["names"] = list(self.task_phases_[task])
        cfg["segment"]["grammar"] = grammar
        return cfg

    def _meta(self) -> dict[str, Any]:
        return {
            "config": merge_config(self.config),
            "trajectory": self.trajectory,
            "method": self.method,
            "units": self.units_,
            "phases": self.phases_,
            "task_phases": self.task_phases_,
            "task_grammar": self.task_grammar_,
        }

    def generalized(
        self, task: str, *, n_points: int = 101, credible_mass: float = 0.94
    ) -> xr.Dataset:
        """The generalized trajectory of ``task``: posterior mean and credible band.

        Returns
        -------
        xarray.Dataset
            ``mean``, ``low`` and ``high`` over (ntime, axis) in the data's units;
            the band holds ``credible_mass`` of the posterior at each normalised time.
        """
        self._require_fit()
        if task not in self.task_phases_:
            raise InputError(f"unknown task; known: {', '.join(self.tasks)}", field="task")
        draws = self.model_.generalized_trajectory(n_points).sel({dims.TASK: task})
        q = [(1 - credible_mass) / 2, (1 + credible_mass) / 2]
        band = draws.quantile(q, dim=("chain", "draw"))
        out = xr.Dataset(
            {
                "mean": draws.mean(("chain", "draw")),
                "low": band.isel(quantile=0, drop=True),
                "high": band.isel(quantile=1, drop=True),
            },
            attrs={"task": task, "credible_mass": credible_mass, "units": self.units_},
        )
        for v in ("low", "high"):
            out[v].attrs["credible_mass"] = credible_mass
        return out.drop_vars([c for c in out.coords if c == dims.TASK], errors="ignore")

    def relevance(self, **kwargs: Any):
        """Credible feature relevance of every task in its own phases (a tidy table).

        See :func:`motionpatterns.model.feature_relevance` for the definition and
        the keyword arguments (``threshold``, ``credibility``, ...).
        """
        from motionpatterns.model import feature_relevance

        self._require_fit()
        table = feature_relevance(self.model_.idata, **kwargs)
        own = [
            p in self.task_phases_[t] for t, p in zip(table["task"], table["phase"], strict=True)
        ]
        return table[own].reset_index(drop=True)

    # -- files ------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the library to one NetCDF file (``models/NAME.nc``), atomically."""
        self._require_fit()
        meta = json.dumps(self._meta(), sort_keys=True)
        attrs = self.model_.idata.posterior.attrs
        attrs[LIBRARY_ATTR] = meta
        attrs[LIBRARY_HASH_ATTR] = hashlib.sha256(meta.encode()).hexdigest()
        return self.model_.save(path)

    @classmethod
    def load(cls, path: str | Path) -> MotionLibrary:
        """Read a library written by :meth:`save`; refuses a file that does not verify."""
        from motionpatterns.model import load

        model = load(path)
        attrs = model.idata.posterior.attrs
        if LIBRARY_ATTR not in attrs or LIBRARY_HASH_ATTR not in attrs:
            raise ModelFileError(f"{path}: not a motion library (attribute {LIBRARY_ATTR})")
        meta_s = str(attrs[LIBRARY_ATTR])
        if hashlib.sha256(meta_s.encode()).hexdigest() != str(attrs[LIBRARY_HASH_ATTR]):
            raise ModelFileError(f"{path}: {LIBRARY_ATTR} does not match its checksum (edited)")
        try:
            meta = json.loads(meta_s)
            lib = cls(
                config=meta["config"],
                trajectory=bool(meta["trajectory"]),
                method=str(meta["method"]),
            )
            lib.model_config = model.model_config
            lib.sampler_config = model.sampler_config
            lib.model_ = model
            lib.phases_ = list(meta["phases"])
            lib.task_phases_ = {k: list(v) for k, v in meta["task_phases"].items()}
            lib.task_grammar_ = dict(meta["task_grammar"])
            lib.data_ = {}
            lib.units_ = str(meta.get("units", ""))
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{path}: library settings cannot be used: {exc}") from exc
        if sorted(lib.task_phases_) != sorted(model.tasks):
            raise ModelFileError(f"{path}: tasks of the settings and of the model differ")
        return lib
