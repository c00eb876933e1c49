"""Classification 1:N: beliefs over learned tasks, updated phase by phase (eq. 6).

For every learned task ``g`` the new trial is described in ``g``'s own phases
(segmented with ``g``'s grammar, features as in training). The evidence of phase
``i`` under ``g`` is the posterior predictive probability of the trial's counts
in that phase,

    p(x_i | g) = mean over posterior draws s of DirMult(x_i | n_i, conc[s, g, i] * theta[s, g, i]),

for the direction counts and, where learned, the orientation counts. Integrating
over the draws (rather than plugging in a point estimate) is what keeps the
beliefs honest with few demonstrations. Starting from a uniform prior, the
beliefs after step ``k`` multiply the evidence of each task's phases ``0..k``
and renormalise. Tasks whose grammars have different numbers of phases are
compared step by step on their ``k``-th phase; a task with fewer phases adds
no evidence after its last one.

Each belief comes with an interval that shows how much it rests on the
uncertain parameters: the predictive belief is recomputed under a Bayesian
bootstrap of the posterior draws (Dirichlet(1) weights over the draws,
``n_boot`` replicates), and the interval holds ``credible_mass`` of those
replicates. It is narrow when every plausible parameter value tells the same
story and wide when the belief hinges on a few draws. (The beliefs that each
single draw would give, :func:`motionpatterns.recognize.core.draw_beliefs`, are
nearly always 0 or 1 and say little.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.pipeline import describe_trial
from motionpatterns.recognize import core
from motionpatterns.recognize.library import MotionLibrary

#: dimension of the update steps: the k-th phase of every task, named after those phases
STEP = dims.PHASE
KINDS = (("dir", "direction"), ("ori", "orientation"))


@dataclass
class Evidence:
    """Per-draw log-likelihood of each task's phases for one trial."""

    draw_loglik: np.ndarray  #: (draw, step, task)
    counts: dict[str, dict[str, np.ndarray]]  #: task -> kind -> (phase, class) counts
    step_names: list[str]
    tasks: list[str]


def _posterior_draws(library: MotionLibrary, max_draws: int | None, seed: int) -> dict[str, Any]:
    post = library.model_.posterior
    out: dict[str, Any] = {}
    stacked = post.stack(sample=("chain", "draw"))
    n = stacked.sizes["sample"]
    idx = np.arange(n)
    if max_draws is not None and n > max_draws:
        idx = np.sort(np.random.default_rng(seed).choice(n, size=max_draws, replace=False))
    for short, _ in KINDS:
        if f"theta_{short}" in post:
            theta = stacked[f"theta_{short}"].isel(sample=idx)
            conc = stacked[f"conc_{short}"].isel(sample=idx)
            out[short] = (theta, conc)
    return out


def trial_counts(library: MotionLibrary, trial: xr.Dataset) -> dict[str, dict[str, np.ndarray]]:
    """The trial's counts per task, kind (``dir``, ``ori``) and phase of that task."""
    from motionpatterns.features import phase_counts

    out: dict[str, dict[str, np.ndarray]] = {}
    for task in library.tasks:
        d = describe_trial(trial, library.task_config(task))
        phases = library.task_phases_[task]
        out[task] = {}
        for short, kind in KINDS:
            if kind == "orientation" and "orientation" not in d.features:
                continue
            c = phase_counts(d.features, d.segmentation["phase_code"], kind=kind)
            out[task][short] = np.asarray(c.sel({dims.PHASE: phases}).values, dtype=float)
    return out


def evidence(
    library: MotionLibrary,
    trial: xr.Dataset,
    *,
    max_draws: int | None = 500,
    random_seed: int = 0,
    counts: dict[str, dict[str, np.ndarray]] | None = None,
) -> Evidence:
    """Per-draw log-likelihoods of the trial's phases under every learned task."""
    tasks = library.tasks
    counts = trial_counts(library, trial) if counts is None else counts
    draws = _posterior_draws(library, max_draws, random_seed)
    n_steps = max(len(library.task_phases_[t]) for t in tasks)
    n_draw = next(iter(draws.values()))[0].sizes["sample"]
    ll = np.zeros((n_draw, n_steps, len(tasks)))
    for g, task in enumerate(tasks):
        phases = library.task_phases_[task]
        for short, (theta, conc) in draws.items():
            if short not in counts[task]:
                continue
            th = theta.sel({dims.TASK: task, dims.PHASE: phases})
            th = th.transpose("sample", dims.PHASE, ...).values  # (S, P, C)
            cc = conc.sel({dims.TASK: task, dims.PHASE: phases}).transpose("sample", ...).values
            x = counts[task][short]  # (P, C)
            ll[:, : len(phases), g] += core.dirmult_logpmf(x[None], cc[..., None] * th)
    names = []
    for k in range(n_steps):
        at_k = [library.task_phases_[t][k] for t in tasks if k < len(library.task_phases_[t])]
        names.append("/".join(dict.fromkeys(at_k)))
    return Evidence(ll, counts, names, list(tasks))


@dataclass
class Classification:
    """Beliefs over the learned tasks after each phase of one trial."""

    beliefs: xr.DataArray  #: (update, task), rows sum to 1
    low: xr.DataArray  #: lower credible bound, (update, task)
    high: xr.DataArray  #: upper credible bound, (update, task)
    log_evidence: xr.DataArray  #: (task,) log predictive probability of the whole trial
    credible_mass: float

    @property
    def predicted(self) -> str:
        """The task with the highest final belief."""
        return str(self.beliefs.isel({STEP: -1}).idxmax(dims.TASK).item())

    @property
    def final(self) -> xr.DataArray:
        """Beliefs after the last phase."""
        return self.beliefs.isel({STEP: -1})

    def table(self):
        """Beliefs per phase as a pandas DataFrame in percent, like Table I."""
        df = (100 * self.beliefs).to_pandas()
        df.index.name = "phase"
        return df.round(2)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``--json`` output."""
        rows = []
        for k, name in enumerate(self.beliefs[STEP].values):
            rows.append(
                {
                    "phase": str(name),
                    "beliefs": {
                        str(t): {
                            "mean": float(self.beliefs[k, g]),
                            "low": float(self.low[k, g]),
                            "high": float(self.high[k, g]),
                        }
                        for g, t in enumerate(self.beliefs[dims.TASK].values)
                    },
                }
            )
        return {
            "predicted": self.predicted,
            "credible_mass": self.credible_mass,
            "phases": rows,
            "log_evidence": {
                str(t): float(v)
                for t, v in zip(
                    self.log_evidence[dims.TASK].values, self.log_evidence.values, strict=True
                )
            },
        }


def beliefs_from_evidence(
    ev: Evidence, credible_mass: float = 0.94, n_boot: int = 200, random_seed: int = 0
) -> Classification:
    """Sequential beliefs and their intervals from per-draw evidence (see the module)."""
    from scipy.special import logsumexp

    step_ll = core.predictive_loglik(ev.draw_loglik, axis=0)  # (K, G)
    mean = core.sequential_beliefs(step_ll)
    rng = np.random.default_rng(random_seed)
    n_draw = ev.draw_loglik.shape[0]
    logw = np.log(rng.dirichlet(np.ones(n_draw), size=n_boot))  # (B, S)
    boot_ll = logsumexp(logw[:, :, None, None] + ev.draw_loglik[None], axis=1)  # (B, K, G)
    boot = core.sequential_beliefs(np.moveaxis(boot_ll, 0, -2))  # per replicate, (K, B, G)
    q = [(1 - credible_mass) / 2, (1 + credible_mass) / 2]
    lo, hi = np.quantile(boot, q, axis=1)  # over the replicates
    coords = {STEP: ev.step_names, dims.TASK: ev.tasks}
    as_da = lambda a, n: xr.DataArray(a, dims=(STEP, dims.TASK), coords=coords, name=n)  # noqa: E731
    total = core.predictive_loglik(ev.draw_loglik.sum(axis=1), axis=0)
    return Classification(
        beliefs=as_da(mean, "belief"),
        low=as_da(np.minimum(lo, mean), "belief_low"),
        high=as_da(np.maximum(hi, mean), "belief_high"),
        log_evidence=xr.DataArray(total, dims=(dims.TASK,), coords={dims.TASK: ev.tasks}),
        credible_mass=credible_mass,
    )


def classify(
    library: MotionLibrary,
    trial: xr.Dataset,
    *,
    credible_mass: float = 0.94,
    max_draws: int | None = 500,
    random_seed: int = 0,
) -> Classification:
    """Beliefs over the library's tasks after each phase of ``trial``."""
    return beliefs_from_evidence(
        evidence(library, trial, max_draws=max_draws, random_seed=random_seed), credible_mass
    )


class TaskClassifier:
    """scikit-learn style wrapper: ``fit`` learns a library, ``predict_proba`` classifies.

    Parameters
    ----------
    config, model_config, sampler_config : dict, optional
        As for :class:`MotionLibrary`.
    trajectory : bool
        Include the trajectory part in the model.
    max_draws : int, optional
        Posterior draws used per classification.
    random_seed : int, optional
        Seed of the sampler and of the draw subsample.
    """

    def __init__(
        self,
        config: dict | None = None,
        model_config: dict | None = None,
        sampler_config: dict | None = None,
        trajectory: bool = False,
        max_draws: int | None = 500,
        random_seed: int | None = 0,
    ) -> None:
        self.config = config
        self.model_config = model_config
        self.sampler_config = sampler_config
        self.trajectory = trajectory
        self.max_draws = max_draws
        self.random_seed = random_seed

    def fit(self, trials: Sequence[xr.Dataset], y: Sequence[str] | None = None) -> TaskClassifier:
        """Learn one task per label (``y``, default the trials' ``task`` attributes)."""
        labels = [str(t.attrs.get("task", "")) for t in trials] if y is None else list(y)
        if len(labels) != len(trials):
            raise InputError(f"{len(labels)} labels for {len(trials)} trials", field="y")
        by: dict[str, list[xr.Dataset]] = {}
        for t, label in zip(trials, labels, strict=True):
            by.setdefault(label, []).append(t)
        self.library_ = MotionLibrary(
            self.config, self.model_config, self.sampler_config, self.trajectory
        ).fit(by, random_seed=self.random_seed)
        self.classes_ = np.array(self.library_.tasks)
        return self

    def predict_proba(self, trials: Sequence[xr.Dataset]) -> np.ndarray:
        """Final beliefs, (n_trials, n_tasks); rows sum to 1."""
        seed = 0 if self.random_seed is None else self.random_seed
        rows = [
            classify(self.library_, t, max_draws=self.max_draws, random_seed=seed).final.values
            for t in trials
        ]
        return np.asarray(rows)

    def predict(self, trials: Sequence[xr.Dataset]) -> np.ndarray:
        """The most probable task of each trial."""
        return self.classes_[np.argmax(self.predict_proba(trials), axis=1)]
