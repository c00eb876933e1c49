"""Convergence diagnostics of a fit: r-hat, effective sample size, divergences.

The rank-normalised split r-hat and the bulk and tail ESS of Vehtari et al.
(2021) are computed here for all scalar quantities at once (:func:`rhat_ess`),
with the same definitions as ArviZ's ``az.rhat`` and ``az.ess`` (equal to
``rtol=1e-10``, tested); ArviZ loops over the quantities in Python, which took
about 3 s for the ~1,300 quantities of one task's posterior (1 s here).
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


def _split(x: np.ndarray) -> np.ndarray:
    """(K, chain, draw) -> (K, 2 chain, draw // 2): first and last halves as chains."""
    half = x.shape[-1] // 2
    return np.concatenate([x[..., :half], x[..., -half:]], axis=1)


def _z_scale(x: np.ndarray) -> np.ndarray:
    """Normal scores of the ranks over all draws of each quantity (Blom's offset 3/8)."""
    from scipy.special import ndtri
    from scipy.stats import rankdata

    k = x.shape[0]
    flat = x.reshape(k, -1)
    rank = rankdata(flat, method="average", axis=1)
    z = ndtri((rank - 0.375) / (flat.shape[1] + 0.25))
    return z.reshape(x.shape)


def _rhat_basic(x: np.ndarray) -> np.ndarray:
    n = x.shape[-1]
    between = n * np.var(x.mean(axis=-1), axis=-1, ddof=1)
    within = np.mean(np.var(x, axis=-1, ddof=1), axis=-1)
    return np.sqrt((between / within + n - 1) / n)


def _ess_basic(x: np.ndarray) -> np.ndarray:
    """ESS of (K, chain, draw) with Geyer's initial monotone sequence, vectorised over K."""
    k, n_chain, n = x.shape
    m = 1
    while m < 2 * n:
        m *= 2
    centred = x - x.mean(axis=-1, keepdims=True)
    f = np.fft.rfft(centred, n=m, axis=-1)
    acov = np.fft.irfft(f * np.conjugate(f), n=m, axis=-1)[..., :n] / n  # (K, chain, lag)
    mean_var = acov[..., 0].mean(axis=-1) * n / (n - 1.0)
    var_plus = mean_var * (n - 1.0) / n
    if n_chain > 1:
        var_plus = var_plus + np.var(x.mean(axis=-1), axis=-1, ddof=1)
    constant = ~(var_plus > 0)
    var_plus = np.where(constant, 1.0, var_plus)
    rho = 1.0 - (mean_var[:, None] - acov.mean(axis=1)) / var_plus[:, None]  # (K, lag)
    rho[:, 0] = 1.0
    m_max = (n - 3) // 2  # the last pair (2m, 2m + 1) Geyer's loop looks at
    pairs = rho[:, : 2 * (m_max + 1)].reshape(k, m_max + 1, 2).sum(axis=-1)  # P_0 .. P_m_max
    stop = pairs <= 0.0
    stop[:, 0] = False
    any_stop = stop.any(axis=1)
    m_star = np.where(any_stop, np.argmax(stop, axis=1), m_max)
    monotone = np.minimum.accumulate(pairs, axis=1)
    upto = np.arange(m_max + 1)[None, :] < m_star[:, None]
    total = np.sum(np.where(upto, monotone, 0.0), axis=1)
    last_even = rho[np.arange(k), 2 * m_star]
    extra = np.where(any_stop, np.maximum(last_even, 0.0), last_even)
    size = n_chain * n
    tau = np.maximum(-1.0 + 2.0 * total + extra, 1.0 / np.log10(size))
    return np.where(constant, float(size), size / tau)


def rhat_ess(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rank-normalised split r-hat, bulk ESS and tail ESS of many quantities at once.

    Parameters
    ----------
    values : ndarray, shape (quantity, chain, draw)
        At least 4 draws; 2 chains or more for r-hat.

    Returns
    -------
    (rhat, ess_bulk, ess_tail) : ndarrays of shape (quantity,)
        As ``az.rhat(method="rank")``, ``az.ess(method="bulk")`` and
        ``az.ess(method="tail")``.
    """
    x = np.asarray(values, dtype=np.float64)
    split = _split(x)
    rhat_bulk = _rhat_basic(_z_scale(split))
    med = np.median(split.reshape(split.shape[0], -1), axis=1)[:, None, None]
    rhat_tail = _rhat_basic(_z_scale(np.abs(split - med)))
    ess_bulk = _ess_basic(_z_scale(split))
    flat = x.reshape(x.shape[0], -1)
    q = np.quantile(flat, [0.05, 0.95], axis=1)  # R type 7, as ArviZ
    ess_low = _ess_basic(_split((x <= q[0][:, None, None]).astype(np.float64)))
    ess_high = _ess_basic(_split((x <= q[1][:, None, None]).astype(np.float64)))
    return np.maximum(rhat_bulk, rhat_tail), ess_bulk, np.minimum(ess_low, ess_high)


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
    post = idata["posterior"]
    names = list(var_names) if var_names is not None else list(post.data_vars)
    varying = [n for n in names if float(post[n].std(dim=("chain", "draw")).max()) > 0.0]
    columns: list[np.ndarray] = []
    owner: list[str] = []
    for name in varying:
        da = post[name].transpose("chain", "draw", ...)
        values = np.asarray(da.values, dtype=np.float64).reshape(
            da.sizes["chain"], da.sizes["draw"], -1
        )
        keep = np.all(np.isfinite(values), axis=(0, 1)) & (np.ptp(values, axis=(0, 1)) > 0)
        columns.append(np.moveaxis(values[:, :, keep], -1, 0))
        owner.extend([str(name)] * int(keep.sum()))
    rhat_max, rhat_var = -np.inf, ""
    ess_min, ess_var, ess_tail_min = np.inf, "", np.inf
    if owner and post.sizes["draw"] >= 4:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            rhat, ess_bulk, ess_tail = rhat_ess(np.concatenate(columns, axis=0))
        if post.sizes["chain"] > 1 and np.isfinite(rhat).any():
            i = int(np.nanargmax(rhat))
            rhat_max, rhat_var = float(rhat[i]), owner[i]
        i = int(np.nanargmin(ess_bulk))
        ess_min, ess_var = float(ess_bulk[i]), owner[i]
        ess_tail_min = float(np.nanmin(ess_tail))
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
