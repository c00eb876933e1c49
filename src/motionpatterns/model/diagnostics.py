"""Convergence diagnostics of a fit: r-hat, effective sample size, divergences.

The rank-normalised split r-hat and the bulk and tail ESS of Vehtari et al.
(2021) over the posterior's quantities, with ArviZ's definitions (``az.rhat(method=
"rank")``, ``az.ess(method="bulk")``, ``az.ess(method="tail")``; equal to them, tested)
computed for all quantities at once: ArviZ loops over the quantities in Python, about
4 ms each, which was a fifth of a NUTS fit of three tasks (2,000 quantities).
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


def _split(x: np.ndarray) -> np.ndarray:
    """(k, chain, draw) -> (k, 2 chain, draw // 2): each chain's halves as two chains."""
    half = x.shape[2] // 2
    return np.concatenate([x[:, :, :half], x[:, :, x.shape[2] - half :]], axis=1)


def _z_scale(x: np.ndarray) -> np.ndarray:
    """Rank-normalised values of each entry over all its chains and draws (ties averaged)."""
    from scipy.special import ndtri
    from scipy.stats import rankdata

    flat = x.reshape(x.shape[0], -1)
    rank = rankdata(flat, method="average", axis=-1)
    return ndtri((rank - 0.375) / (flat.shape[1] + 0.25)).reshape(x.shape)


def _rhat(x: np.ndarray) -> np.ndarray:
    """Split-chain r-hat of each entry of (k, chain, draw)."""
    n = x.shape[2]
    between = n * np.var(x.mean(axis=2), axis=1, ddof=1)
    within = np.mean(np.var(x, axis=2, ddof=1), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sqrt((between / within + n - 1) / n)


def _ess(x: np.ndarray) -> np.ndarray:
    """Effective sample size of each entry of (k, chain, draw), Geyer's monotone sequence.

    The definitions of ArviZ's ``_ess`` (Vehtari et al. 2021), for all entries at once.
    """
    from scipy.fft import next_fast_len

    x = np.asarray(x, dtype=float)
    k, m, n = x.shape
    size = m * n
    length = next_fast_len(2 * n)
    f = np.fft.rfft(x - x.mean(axis=2, keepdims=True), n=length, axis=2)
    f *= np.conjugate(f)
    acov = np.fft.irfft(f, n=length, axis=2)[:, :, :n] / n  # (k, m, n)
    mean_var = np.mean(acov[:, :, 0], axis=1) * n / (n - 1.0)  # (k,)
    var_plus = mean_var * (n - 1.0) / n
    if m > 1:
        var_plus = var_plus + np.var(x.mean(axis=2), axis=1, ddof=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = 1.0 - (mean_var[:, None] - acov.mean(axis=1)) / var_plus[:, None]  # (k, n)
    rho[:, 0] = 1.0
    n_pairs = n // 2
    pair = rho[:, 0 : 2 * n_pairs : 2] + rho[:, 1 : 2 * n_pairs : 2]  # (k, pair): S_p
    # the last pair Geyer's positive sequence computes: the first p >= 1 whose sum is
    # <= 0, or the last the chain's length allows
    p_max = max((n - 3) // 2, 0)
    ps = np.arange(pair.shape[1])[None, :]
    stop = (pair <= 0) & (ps >= 1) & (ps <= p_max)
    first_stop = np.where(stop.any(axis=1), np.argmax(stop, axis=1), p_max)
    p_last = np.where((pair[:, 0] > 0) & (p_max >= 1), np.minimum(first_stop, p_max), 0)
    # Geyer's monotone sequence: the running minimum of the pair sums before the last
    mono = np.minimum.accumulate(pair, axis=1)
    main = np.where(ps < p_last[:, None], mono, 0.0).sum(axis=1)
    idx = np.arange(k)
    even = rho[idx, 2 * p_last]
    last_sum = pair[idx, np.minimum(p_last, pair.shape[1] - 1)]
    tail = np.where((even > 0) | ((p_last >= 1) & (last_sum >= 0)), even, 0.0)
    tau = np.maximum(-1.0 + 2.0 * main + tail, 1.0 / np.log10(size))
    constant = (x.max(axis=(1, 2)) - x.min(axis=(1, 2))) < np.finfo(float).resolution
    ess = np.where(constant, float(size), size / tau)
    return np.where(np.isnan(x).any(axis=(1, 2)) & ~constant, np.nan, ess)


def rank_diagnostics(x: np.ndarray) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
    """Rank-normalised split r-hat, bulk ESS and tail ESS of each entry of (chain, draw, k).

    The definitions of ArviZ's ``az.rhat(method="rank")``, ``az.ess(method="bulk")`` and
    ``az.ess(method="tail")``, computed for all entries at once (ArviZ loops over them in
    Python). r-hat is None for one chain.
    """
    xt = np.ascontiguousarray(np.moveaxis(np.asarray(x, dtype=float), -1, 0))  # (k, m, n)
    split = _split(xt)
    z = _z_scale(split)
    rhat = None
    if xt.shape[1] > 1:
        folded = np.abs(split - np.median(split.reshape(xt.shape[0], -1), axis=1)[:, None, None])
        bulk_rhat, tail_rhat = _rhat(z), _rhat(_z_scale(folded))
        rhat = np.where(tail_rhat > bulk_rhat, tail_rhat, bulk_rhat)  # Python's max, as ArviZ
    bulk = _ess(z)
    flat = xt.reshape(xt.shape[0], -1)
    tails = [
        _ess(_split((xt <= np.quantile(flat, q, axis=1)[:, None, None]).astype(float)))
        for q in (0.05, 0.95)
    ]
    return rhat, bulk, np.minimum(*tails)


#: quantities diagnosed at once (bounds the memory of the autocovariances)
BLOCK = 512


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
    post = idata["posterior"]
    names = list(var_names) if var_names is not None else list(post.data_vars)
    varying = [str(n) for n in names if float(post[n].std(dim=("chain", "draw")).max()) > 0.0]
    rhat_max, rhat_var = -np.inf, ""
    ess_min, ess_var, ess_tail_min = np.inf, "", np.inf
    if varying and post.sizes["draw"] >= 4:
        arrays = [post[v].transpose("chain", "draw", ...).values for v in varying]
        x = np.concatenate([a.reshape(*a.shape[:2], -1) for a in arrays], axis=-1)
        owner = np.repeat(np.arange(len(varying)), [a[0, 0].size for a in arrays])
        parts = [rank_diagnostics(x[..., i : i + BLOCK]) for i in range(0, x.shape[-1], BLOCK)]
        bulk = np.concatenate([p[1] for p in parts])
        tail = np.concatenate([p[2] for p in parts])
        if post.sizes["chain"] > 1:
            rhat = np.concatenate([p[0] for p in parts if p[0] is not None])
            worst = {
                v: float(np.nanmax(rhat[owner == j], initial=-np.inf))
                for j, v in enumerate(varying)
            }
            rhat_var = max(worst, key=lambda v: worst[v])
            rhat_max = worst[rhat_var]
        least = {
            v: float(np.nanmin(bulk[owner == j], initial=np.inf)) for j, v in enumerate(varying)
        }
        ess_var = min(least, key=lambda v: least[v])
        ess_min = least[ess_var]
        ess_tail_min = float(np.nanmin(tail, initial=np.inf))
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
