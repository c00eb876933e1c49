"""Convergence diagnostics of a fit: r-hat, effective sample size, divergences.

The rank-normalised split r-hat and the bulk and tail ESS of Vehtari et al.
(2021), through ArviZ (``az.rhat``, ``az.ess``), over the posterior's
quantities: for one pick-and-lift task (628 quantities, 2 x 2500 draws) 2.9 s,
where a vectorised copy of the same definitions took 2.1 s.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import arviz as az

#: default thresholds: warn above this r-hat, below this bulk ESS, on any divergence
RHAT_MAX = 1.01
ESS_MIN = 400.0


class ConvergenceWarning(UserWarning):
    """The sampler's output fails a convergence check (r-hat, ESS or divergences)."""


def diagnostics(
    idata: az.InferenceData, var_names: list[str] | None = None
) -> dict[str, float | int | str]:
    """Summarise the convergence of a posterior.

    Parameters
    ----------
    idata : arviz.InferenceData
        With ``posterior`` and, for divergences, ``sample_stats``.
    var_names : list of str, optional
        Variables to check; all posterior variables by default. Variables that
        are constant across draws (fixed parts) are skipped.

    Returns
    -------
    dict
        ``rhat_max``, ``rhat_var``, ``ess_bulk_min``, ``ess_bulk_var``,
        ``ess_tail_min``, ``divergences``, ``chains``, ``draws``.
    """
    import arviz as az

    post = idata["posterior"]
    names = list(var_names) if var_names is not None else list(post.data_vars)
    varying = [n for n in names if float(post[n].std(dim=("chain", "draw")).max()) > 0.0]
    rhat_max, rhat_var = -np.inf, ""
    ess_min, ess_var, ess_tail_min = np.inf, "", np.inf
    if varying and post.sizes["draw"] >= 4:
        sub = post[varying]
        with warnings.catch_warnings():
            # a quantity constant in some entries (a fixed part) has no r-hat there
            warnings.simplefilter("ignore", RuntimeWarning)
            rhat = az.rhat(sub, method="rank") if post.sizes["chain"] > 1 else None
            bulk = az.ess(sub, method="bulk")
            tail = az.ess(sub, method="tail")
        if rhat is not None:
            worst = {str(v): float(np.nanmax(rhat[v].values, initial=-np.inf)) for v in varying}
            rhat_var = max(worst, key=lambda v: worst[v])
            rhat_max = worst[rhat_var]
        least = {str(v): float(np.nanmin(bulk[v].values, initial=np.inf)) for v in varying}
        ess_var = min(least, key=lambda v: least[v])
        ess_min = least[ess_var]
        ess_tail_min = min(float(np.nanmin(tail[v].values, initial=np.inf)) for v in varying)
    divergences = 0
    if "sample_stats" in idata.groups() and "diverging" in idata["sample_stats"]:
        divergences = int(np.asarray(idata["sample_stats"]["diverging"].values).sum())
    return {
        "rhat_max": rhat_max,
        "rhat_var": rhat_var,
        "ess_bulk_min": ess_min,
        "ess_bulk_var": ess_var,
        "ess_tail_min": ess_tail_min,
        "divergences": divergences,
        "chains": int(post.sizes["chain"]),
        "draws": int(post.sizes["draw"]),
    }


def check_convergence(
    report: dict[str, float | int | str],
    rhat_max: float = RHAT_MAX,
    ess_min: float = ESS_MIN,
    stacklevel: int = 3,
) -> list[str]:
    """Warn with :class:`ConvergenceWarning` for each failed check.

    Returns
    -------
    list of str
        The problems found (empty when all checks pass).
    """
    problems = []
    if float(report["rhat_max"]) > rhat_max:
        problems.append(f"r-hat {report['rhat_max']:.3f} > {rhat_max} ({report['rhat_var']})")
    if float(report["ess_bulk_min"]) < ess_min:
        problems.append(
            f"bulk ESS {report['ess_bulk_min']:.0f} < {ess_min:.0f} ({report['ess_bulk_var']})"
        )
    if int(report["divergences"]) > 0:
        problems.append(f"{report['divergences']} divergent transitions")
    if problems:
        warnings.warn(
            "sampler did not pass convergence checks: " + "; ".join(problems),
            ConvergenceWarning,
            stacklevel=stacklevel,
        )
    return problems
