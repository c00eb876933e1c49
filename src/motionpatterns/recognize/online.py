"""Online recognition: beliefs updated as each phase of a trial is completed.

:class:`OnlineTracker` holds the posterior draws of every learned task and, for
each completed phase, adds that phase's posterior predictive log-likelihood
under every task to a running total (eq. 6). After the last phase its beliefs
equal those of :func:`motionpatterns.recognize.classify` (same draws, same
formula; only the order of additions within a phase differs, so they agree to
floating-point rounding).

One update costs ``draws x tasks x (non-zero classes of the phase)`` log-gamma
evaluations: the terms of classes with zero count vanish and the per-draw
constants are computed once, so the cost does not depend on the number of
training trials.

With the shape likelihood, each update also takes the completed phase's shape
log-likelihood per posterior draw and per component of the task's shape mixture
(its modes; see :mod:`motionpatterns.recognize.modes`), as
:func:`motionpatterns.recognize.classify.evidence` computes them
(``Evidence.shape_parts``). The tracker keeps each component's running total and
adds the increment of the mixture, so that after the last phase it again equals
the batch beliefs.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import xarray as xr
from scipy.special import gammaln

from motionpatterns.errors import InputError
from motionpatterns.recognize import core
from motionpatterns.recognize.classify import count_terms_of, feature_weight
from motionpatterns.recognize.core import DEFAULT_MAX_DRAWS
from motionpatterns.recognize.library import MotionLibrary


class OnlineTracker:
    """Beliefs over a library's tasks, updated phase by phase.

    Parameters
    ----------
    library : MotionLibrary
        A fitted library.
    max_draws : int, optional
        Posterior draws used (the same subsample as :func:`classify` with the
        same ``max_draws`` and ``random_seed``).
    random_seed : int
        Seed of the draw subsample.
    """

    def __init__(
        self,
        library: MotionLibrary,
        *,
        max_draws: int | None = DEFAULT_MAX_DRAWS,
        random_seed: int = 0,
    ) -> None:
        self.library = library
        self.tasks = list(library.tasks)
        self._feature_weight = feature_weight(library)
        terms = count_terms_of(library, max_draws, random_seed)
        self.n_phases = np.array([len(library.task_phases_[t]) for t in self.tasks])
        p_max = int(self.n_phases.max())
        # per kind, stacked over tasks: alpha (G, S, P, C), its sum and gammaln of the sum
        self._alpha: dict[str, np.ndarray] = {}
        self._big_a: dict[str, np.ndarray] = {}
        self._const: dict[str, np.ndarray] = {}
        for short in terms[self.tasks[0]]:
            first = terms[self.tasks[0]][short]
            self.n_draws = int(first.shape[0])
            alpha = np.ones((len(self.tasks), self.n_draws, p_max, first.shape[-1]))
            for g, task in enumerate(self.tasks):
                a = terms[task][short]
                alpha[g, :, : a.shape[1]] = a
            self._alpha[short] = alpha
            self._big_a[short] = alpha.sum(-1)
            self._const[short] = gammaln(self._big_a[short])
        self.reset()

    def reset(self) -> None:
        """Forget the current trial: back to the uniform prior."""
        self.step = 0
        self._total = np.zeros(len(self.tasks))
        self._shape_cum: np.ndarray | None = None  # (task, component, draw) running totals
        self._shape_mix: np.ndarray | None = None  # (task, draw) mixture so far
        self.history: list[np.ndarray] = []

    @property
    def beliefs(self) -> np.ndarray:
        """Current beliefs over :attr:`tasks` (sum to 1)."""
        return core.normalise_log(self._total)

    def update(
        self,
        phase_counts: Mapping[str, Mapping[str, np.ndarray]] | None,
        shape: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    ) -> np.ndarray:
        """Add the next completed phase and return the new beliefs.

        Parameters
        ----------
        phase_counts : mapping or None
            ``task -> kind ("dir", "ori") -> counts (C,)`` of the trial's current
            phase in that task's segmentation; None for shape evidence only. A task
            with fewer phases than updates so far adds no evidence.
        shape : mapping, optional
            ``task -> (loglik (component, draw), weights (component,))``: the
            phase's shape log-likelihood per mixture component and draw.
        """
        k = self.step
        active = k < self.n_phases
        ll = np.zeros((len(self.tasks), self.n_draws))
        counts: Mapping[str, Mapping[str, np.ndarray]] = phase_counts or {}
        for short, alpha in self._alpha.items() if phase_counts is not None else ():
            x = np.zeros((len(self.tasks), alpha.shape[-1]))
            for g, task in enumerate(self.tasks):
                if not active[g]:
                    continue
                if task not in counts:
                    raise InputError(f"no counts for task '{task}'", field="phase_counts")
                if short in counts[task]:
                    x[g] = counts[task][short]
            nz = np.flatnonzero(x.any(axis=0))
            xn = x[:, nz]  # (G, Z)
            n = xn.sum(-1)  # (G,)
            kk = min(k, alpha.shape[2] - 1)
            a_nz = alpha[:, :, kk][:, :, nz]  # (G, S, Z)
            coef = gammaln(n + 1.0) - gammaln(xn + 1.0).sum(-1)
            term = (gammaln(xn[:, None, :] + a_nz) - gammaln(a_nz)).sum(-1)
            ll += self._feature_weight * (
                coef[:, None]
                + self._const[short][:, :, kk]
                - gammaln(n[:, None] + self._big_a[short][:, :, kk])
                + term
            )
        if shape is not None:
            ll += self._shape_increment(shape, active)
        ll[~active] = 0.0
        self._total = self._total + core.predictive_loglik(ll.T, axis=0)
        self.step += 1
        self.history.append(self.beliefs)
        return self.history[-1]

    def _shape_increment(
        self, shape: Mapping[str, tuple[np.ndarray, np.ndarray]], active: np.ndarray
    ) -> np.ndarray:
        """(task, draw) increments of each task's shape mixture, all tasks at once."""
        n_comp = max(np.shape(w)[0] for _, w in shape.values())
        step = np.zeros((len(self.tasks), n_comp, self.n_draws))
        logw = np.full((len(self.tasks), n_comp), -np.inf)
        for g, task in enumerate(self.tasks):
            if active[g] and task in shape:
                s_g, w_g = shape[task]
                step[g, : len(w_g)] = s_g
                logw[g, : len(w_g)] = np.log(w_g)
        if self._shape_cum is None or self._shape_cum.shape != step.shape:
            self._shape_cum = np.zeros_like(step)
            self._shape_mix = np.zeros((len(self.tasks), self.n_draws))
        assert self._shape_mix is not None  # set with _shape_cum
        self._shape_cum += step
        has = np.isfinite(logw).any(axis=1)
        inc = np.zeros((len(self.tasks), self.n_draws))
        if has.any():
            x = logw[has, :, None] + self._shape_cum[has]  # padding: -inf
            mix = core.logsumexp(x, axis=1)
            inc[has] = mix - self._shape_mix[has]
            self._shape_mix[has] = mix
        return inc

    def run(
        self,
        counts: Mapping[str, Mapping[str, np.ndarray]] | None,
        shape: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    ) -> np.ndarray:
        """All phases of a trial, (phase, task).

        ``counts`` as from :func:`trial_counts` (None: shape only); ``shape`` as
        ``Evidence.shape_parts`` (``task -> ((component, draw, phase), weights)``).
        """
        self.reset()
        n_steps = max(len(self.library.task_phases_[t]) for t in self.tasks)
        for k in range(n_steps):
            live = [t for t in self.tasks if k < len(self.library.task_phases_[t])]
            step = None
            if counts is not None:
                step = {t: {s: c[k] for s, c in counts[t].items()} for t in live}
            parts = None
            if shape is not None:
                parts = {t: (shape[t][0][:, :, k], shape[t][1]) for t in live if t in shape}
            self.update(step, parts)
        return np.asarray(self.history)


def replay(
    library: MotionLibrary,
    trial: xr.Dataset,
    *,
    likelihood: str | None = None,
    partial: bool = False,
    random_seed: int = 0,
) -> list[tuple[str, dict[str, float]]]:
    """A recorded trial replayed phase by phase as an :class:`OnlineTracker` sees it.

    Parameters
    ----------
    library : MotionLibrary
        The learned tasks.
    trial : xarray.Dataset
        The trial, complete or (``partial``) still in progress.
    likelihood : {"features", "shape", "both"}, optional
        The evidence (default: both where trajectories were learned).
    partial : bool
        The trial is still in progress.
    random_seed : int
        Seed of the posterior draws used.

    Returns
    -------
    list of (str, dict)
        After each update: the step's name and the belief of every task; the
        last one equals the batch classification's final beliefs.
    """
    from motionpatterns.recognize.classify import default_likelihood, evidence

    likelihood = likelihood or default_likelihood(library)
    ev = evidence(library, trial, likelihood=likelihood, partial=partial, random_seed=random_seed)
    tracker = OnlineTracker(library, random_seed=random_seed)
    counts = ev.counts if likelihood in ("features", "both") else None
    history = tracker.run(counts, ev.shape_parts or None)
    return [
        (str(name), dict(zip(tracker.tasks, map(float, beliefs), strict=True)))
        for name, beliefs in zip(ev.step_names, history, strict=True)
    ]
