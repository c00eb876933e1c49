"""Convergence diagnostics of a fit: r-hat, effective sample size, divergences."""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import arviz as az

#: default thresholds: warn above this r-hat, below this bulk ESS, on any divergence
RHAT_MAX = 1.01
ESS_MIN = 400.0


class ConvergenceWarning(UserWarning):
    """The sampler's output fails a convergence check (r-hat, ESS or divergences)."""


def _worst(ds: Any, largest: bool) -> tuple[float, str]:
    best_val = -np.inf if largest else np.inf
    best_name = ""
    for name, da in ds.data_vars.items():
        values = np.asarray(da.values, dtype=np.float64)
        values = values[np.isfinite(values)]
        if values.size == 0:
            continue
        v = float(values.max() if largest else values.min())
        if (largest and v > best_val) or (not largest and v < best_val):
            best_val, best_name = v, str(name)
    return best_val, best_name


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
    post = idata.posterior
    names = list(var_names) if var_names is not None else list(post.data_vars)
    varying = [n for n in names if float(post[n].std(dim=("chain", "draw")).max()) > 0.0]
    sub = post[varying]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        import arviz as az

        rhat = az.rhat(sub)
        ess_bulk = az.ess(sub, method="bulk")
        ess_tail = az.ess(sub, method="tail")
    rhat_max, rhat_var = _worst(rhat, largest=True)
    ess_min, ess_var = _worst(ess_bulk, largest=False)
    ess_tail_min, _ = _worst(ess_tail, largest=False)
    divergences = 0
    if "sample_stats" in idata.groups() and "diverging" in idata.sample_stats:
        divergences = int(np.asarray(idata.sample_stats["diverging"].values).sum())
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
