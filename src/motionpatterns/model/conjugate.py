"""Exact posterior of pooled counts under a Dirichlet prior (no sampling).

With a *fixed* Dirichlet prior ``theta ~ Dirichlet(alpha)`` and counts that are
multinomial given ``theta`` (trials pooled, no trial-to-trial overdispersion) the
posterior is ``Dirichlet(alpha + sum of counts)``. This is the fast path for the
direction and orientation distributions when overdispersion is not modelled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike

from motionpatterns import dims


@dataclass(frozen=True)
class DirichletPosterior:
    """A Dirichlet posterior per leading index.

    Attributes
    ----------
    alpha : xarray.DataArray
        Posterior Dirichlet parameters; the last dimension is the feature.
    draw : callable
        ``draw(n, seed=None) -> DataArray`` with a new leading ``sample`` dimension.
    """

    alpha: xr.DataArray
    draw: Callable[..., xr.DataArray]

    @property
    def mean(self) -> xr.DataArray:
        """Posterior mean ``alpha / alpha.sum()`` along the feature dimension."""
        fdim = self.alpha.dims[-1]
        return self.alpha / self.alpha.sum([fdim])


def conjugate_direction_posterior(
    counts: xr.DataArray | ArrayLike,
    alpha: float | ArrayLike = 1.0,
    feature_dim: str = dims.DIRECTION,
    pool_dim: str | None = dims.TRIAL,
) -> DirichletPosterior:
    """Exact Dirichlet posterior of pooled counts.

    Parameters
    ----------
    counts : xarray.DataArray or array_like
        Counts with the feature as last axis (an array) or along ``feature_dim``
        (a DataArray); for a DataArray the ``pool_dim`` axis, if present, is summed.
    alpha : float or array_like
        Dirichlet prior parameters, broadcast against the counts.
    feature_dim : str
        Name of the feature dimension.
    pool_dim : str or None
        Dimension pooled (summed) before the update.

    Returns
    -------
    DirichletPosterior
    """
    if isinstance(counts, xr.DataArray):
        da = counts
        if pool_dim is not None and pool_dim in da.dims:
            da = da.sum(pool_dim)
        da = da.transpose(..., feature_dim)
    else:
        arr = np.asarray(counts)
        names = [f"dim_{i}" for i in range(arr.ndim - 1)] + [feature_dim]
        da = xr.DataArray(arr, dims=names)
    if np.any(np.asarray(da.values) < 0):
        raise ValueError("counts must be non-negative")
    a = np.asarray(alpha, dtype=np.float64)
    if np.any(a <= 0):
        raise ValueError("alpha must be positive")
    post = (da.astype(np.float64) + a).rename("alpha")

    def draw(n: int, seed: int | np.random.Generator | None = None) -> xr.DataArray:
        rng = np.random.default_rng(seed)
        g = rng.standard_gamma(np.broadcast_to(post.values, (n, *post.shape)))
        g = g / g.sum(axis=-1, keepdims=True)
        return xr.DataArray(g, dims=(dims.SAMPLE, *post.dims), coords=post.coords)

    return DirichletPosterior(alpha=post, draw=draw)
