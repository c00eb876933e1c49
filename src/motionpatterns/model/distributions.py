"""The model's random variables in the forms the sampler moves through.

A Dirichlet as normalised Gamma variables, each Gamma either centred (its log)
or non-centred (``g = h u^(1/a)``), and normals centred or non-centred per
entry: PyMC variables for the model (:func:`dirichlet_rv`,
:func:`partly_centred_normal`) and the arithmetic from the sampler's
coordinates to the model's quantities, on NumPy arrays and PyTensor tensors
alike (:func:`log_gamma_from_raw`, :func:`normal_from_raw`). Which entries
take which form is decided in :mod:`motionpatterns.model.parameterisation`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from motionpatterns._lazy import LazyModule

# imported when a model is built (seconds)
pm = LazyModule("pymc")
pt = LazyModule("pytensor.tensor")


def _log_gamma_loc_scale(b: Any, xp: Any = np) -> tuple[Any, Any]:
    """Approximate mean and standard deviation of ``log g`` for ``g ~ Gamma(b, 1)``, ``b >= 1``.

    ``digamma(b) ~ log(b + 1/2) - 1/b`` and ``trigamma(b) ~ 1/b^2 + 1/(b + 1/2)``
    (within 4 % for ``b >= 1``, exact as ``b`` grows). Only elementary
    functions, so the graph stays small; any smooth choice keeps the prior exact.
    """
    loc = xp.log(b + 0.5) - 1.0 / b
    scale = xp.sqrt(1.0 / (b * b) + 1.0 / (b + 0.5))
    return loc, scale


def log_gamma_from_raw(
    raw: Any, raw_exp: Any, a: Any, noncentered: Any, xp: Any = np, shift: Any = 0.0
) -> Any:
    """``log g`` (``g ~ Gamma(a, 1)``) from the sampler's variables.

    Centred entries (``noncentered`` 0): ``log g = raw + shift``; ``shift`` is
    ``log kappa0`` for ``theta`` (see :func:`dirichlet_rv`). Non-centred entries
    (``noncentered`` 1) use ``g = h * u^(1/a)`` with ``h ~ Gamma(a + 1, 1)`` and
    ``u ~ Uniform(0, 1)`` independent, which is exactly ``Gamma(a, 1)``: ``raw``
    is ``log h`` standardised by its prior mean and standard deviation
    (:func:`_log_gamma_loc_scale`) and ``raw_exp`` is ``log(-log u)``, so that::

        log g = loc(a + 1) + scale(a + 1) * raw - exp(raw_exp) / a

    Both have unit-scale, smooth prior densities whatever ``a``; the ``1 / a``
    spread of ``log g`` for a small shape, which made a funnel with ``a``, is a
    deterministic factor. Works on NumPy arrays (``xp=np``) and PyTensor tensors
    (``xp=pytensor.tensor``).
    """
    loc, scale = _log_gamma_loc_scale(a + 1.0, xp)
    x_nc = loc + scale * raw - xp.exp(raw_exp) / a
    return raw + shift + noncentered * (x_nc - raw - shift)


def softmax(x: Any, xp: Any = np) -> Any:
    """Softmax along the last axis, on NumPy arrays or PyTensor tensors (``xp``)."""
    g = xp.exp(x - x.max(axis=-1, keepdims=True))
    return g / g.sum(axis=-1, keepdims=True)


def _raw_logp(value: Any, a: Any, noncentered: Any, shift: Any) -> Any:
    v0 = value + shift
    centred = a * v0 - pt.exp(v0) - pt.gammaln(a)
    b = a + 1.0
    loc, scale = _log_gamma_loc_scale(b, pt)
    v = loc + scale * value
    standardised = b * v - pt.exp(v) - pt.gammaln(b) + pt.log(scale)
    return centred + noncentered * (standardised - centred)


def _raw_random(
    a: np.ndarray,
    noncentered: np.ndarray,
    shift: np.ndarray,
    rng: np.random.Generator | None = None,
    size: Any = None,
) -> np.ndarray:
    assert rng is not None
    shape = np.broadcast_shapes(np.shape(a), np.shape(noncentered), np.shape(shift))
    if size is not None:
        shape = tuple(int(s) for s in np.atleast_1d(size))
    a_b = np.broadcast_to(np.asarray(a, dtype=np.float64), shape)
    nc_b = np.broadcast_to(np.asarray(noncentered, dtype=np.float64), shape)
    log_h = np.log(rng.gamma(a_b + 1.0))
    # log Gamma(a) = log Gamma(a + 1) + log(U) / a: no underflow for a small shape
    centred = log_h + np.log1p(-rng.uniform(size=shape)) / a_b
    loc, scale = _log_gamma_loc_scale(a_b + 1.0)
    return np.where(nc_b > 0.5, (log_h - loc) / scale, centred - shift)


def _exp_logp(value: Any) -> Any:
    return value - pt.exp(value)


def _exp_random(rng: np.random.Generator | None = None, size: Any = None) -> np.ndarray:
    assert rng is not None
    return np.log(rng.standard_exponential(size=size))


def dirichlet_rv(
    name: str,
    a: Any,
    noncentered: Any | None,
    dim_names: tuple[str, ...] | None,
    shift: Any = 0.0,
) -> Any:
    """A Dirichlet(``a``) variable along the last dim, as normalised Gamma variables.

    ``g_k ~ Gamma(a_k, 1)`` and ``theta = g / sum(g)`` is exactly ``Dirichlet(a)``
    (the sum is independent of ``theta``). The sampler's variables are
    ``{name}_raw`` and, when ``noncentered`` is given, ``{name}_raw_exp``; see
    :func:`log_gamma_from_raw` (``{name}_raw_exp`` is an unused standard variable
    for the centred entries, which keeps the shapes independent of the data).
    With a concentration that is itself a parameter this graph compiles in
    seconds where the simplex transform of :class:`pymc.Dirichlet` takes minutes
    in PyTensor's rewriter.

    Parameters
    ----------
    name : str
        Name of the Dirichlet variable (not created: the caller names it).
    a : tensor or array
        Concentrations, full shape.
    noncentered : tensor or array or None
        0 or 1 per entry (full shape); ``None``: all centred.
    dim_names : tuple of str or None
        Dims of the variable.
    shift : tensor or float
        Added to the centred entries' ``raw``: ``log g = raw + shift``. With
        ``a = kappa0 * base``, ``shift = log kappa0`` makes ``raw`` about
        ``log base``, which does not move with ``kappa0``: the Gamma variables
        of a row sum to about ``kappa0``, and a centred ``log g`` would have to
        move with it (a funnel with ``kappa0``). The Dirichlet is unchanged: a
        common shift of ``log g`` is a common rate of the Gamma variables.

    Returns
    -------
    tensor
        The normalised variable (last axis sums to 1).
    """
    nc = 0.0 if noncentered is None else noncentered
    raw = pm.CustomDist(
        f"{name}_raw", a, nc, shift, logp=_raw_logp, random=_raw_random, dims=dim_names
    )
    if noncentered is None:
        return softmax(raw + shift, pt)
    shape = None if dim_names is not None else tuple(np.shape(a))
    raw_exp = pm.CustomDist(
        f"{name}_raw_exp", logp=_exp_logp, random=_exp_random, dims=dim_names, shape=shape
    )
    return softmax(log_gamma_from_raw(raw, raw_exp, a, noncentered, pt, shift), pt)


def normal_from_raw(raw: Any, loc: Any, scale: Any, noncentered: Any) -> Any:
    """A ``Normal(loc, scale)`` value from its sampler variable, centred or not per entry.

    Centred entries (``noncentered`` 0) are ``raw`` itself, drawn from
    ``Normal(loc, scale)``; non-centred ones (1) are ``loc + scale * raw`` with
    ``raw ~ Normal(0, 1)`` (:func:`partly_centred_normal`). Arithmetic only, so it
    works on arrays and tensors alike.
    """
    return noncentered * (loc + scale * raw) + (1.0 - noncentered) * raw


def partly_centred_normal(
    name: str, loc: Any, scale: Any, noncentered: Any, dim_names: tuple[str, ...]
) -> Any:
    """The sampler variable of :func:`normal_from_raw` and the normal value it gives."""
    raw = pm.Normal(
        name,
        mu=(1.0 - noncentered) * loc,
        sigma=noncentered + (1.0 - noncentered) * scale,
        dims=dim_names,
    )
    return normal_from_raw(raw, loc, scale, noncentered)
