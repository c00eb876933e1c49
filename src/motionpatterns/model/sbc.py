"""Simulation-based calibration (Talts et al. 2018) of the model and its sampler.

Parameters are drawn from the model's prior and data from them
(:meth:`TaskLibrary.sample_prior_predictive` on a template of tasks); each data
set is fitted as a user's would be (NUTS on the Numba kernel by default); the
rank of each true value among thinned posterior draws is recorded. If sampler
and model agree, every rank is uniform: :func:`rank_uniformity` tests that with
a chi-square test over equal bins.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import xarray as xr

from motionpatterns._progress import progress

#: the count part's quantities whose ranks are recorded
COUNT_VARS: tuple[str, ...] = ("theta_dir", "conc_dir", "base_dir", "kappa0_dir", "conc_mu_dir")


def sbc_ranks(
    template: Mapping[str, xr.Dataset],
    n_datasets: int,
    random_seed: int,
    sampler_config: Mapping[str, Any] | None = None,
    var_names: Sequence[str] = COUNT_VARS,
    thin: int = 10,
) -> dict[str, np.ndarray]:
    """Ranks (data set, entry) of the true values among the posterior draws.

    Parameters
    ----------
    template : mapping of str to xarray.Dataset
        Tasks whose structure (trials, phases, classes, counts per trial and phase)
        the simulated data sets take; only their direction counts are replaced.
    n_datasets : int
        Number of simulated data sets.
    random_seed : int
        Seed of the prior draws; fit ``d`` is seeded ``random_seed + 1 + d``.
    sampler_config : mapping, optional
        Overrides of the sampler configuration of the fits.
    var_names : sequence of str
        Quantities whose ranks are recorded.
    thin : int
        Keep every ``thin``-th posterior draw; with ``L`` draws kept a rank is in
        ``0..L``.

    Returns
    -------
    dict of str to ndarray
        Per quantity, the ranks of every entry in every data set, and under
        ``"_draws"`` the number of draws kept (``L``).
    """
    from motionpatterns.model import TaskLibrary

    prior = TaskLibrary().sample_prior_predictive(
        dict(template), draws=n_datasets, random_seed=random_seed
    )
    counts = prior.prior_predictive["counts_dir"].isel(chain=0)
    ranks: dict[str, list[np.ndarray]] = {v: [] for v in var_names}
    kept = 0
    for d in progress(range(n_datasets), desc="SBC data sets", unit="fit"):
        sim, start = {}, 0
        for task, ds in template.items():
            n = ds.sizes["trial"]
            sim[task] = ds.copy(deep=True)
            sim[task]["counts_dir"].values = counts.isel(draw=d).values[start : start + n]
            start += n
        # every draw of the sampler, thinned here by `thin` (the ranks' resolution)
        config = {"check_convergence": False, "thin": 1, **dict(sampler_config or {})}
        fit = TaskLibrary(sampler_config=config)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit.fit(sim, random_seed=random_seed + 1 + d)
        post = fit.posterior.stack(sample=("chain", "draw")).isel(sample=slice(None, None, thin))
        kept = post.sizes["sample"]
        for v in var_names:
            truth = prior.prior[v].isel(chain=0, draw=d)
            draws = post[v].transpose(*truth.dims, "sample").values
            ranks[v].append(np.sum(draws < truth.values[..., None], axis=-1).ravel())
    out = {v: np.stack(r) for v, r in ranks.items()}
    out["_draws"] = np.array(kept)
    return out


def rank_uniformity(ranks: np.ndarray, n_draws: int, bins: int = 10) -> tuple[float, float]:
    """Chi-square p-values of uniform ranks (data set, entry) in ``0..n_draws``.

    Returns
    -------
    (float, float)
        The p-value of all entries pooled, and the smallest p-value of one entry.
    """
    from scipy.stats import chisquare

    r = np.asarray(ranks)
    which = np.minimum(r * bins // (n_draws + 1), bins - 1)

    def p(x: np.ndarray) -> float:
        return float(chisquare(np.bincount(x.ravel(), minlength=bins)).pvalue)

    return p(which), min(p(which[:, e]) for e in range(which.shape[1]))
