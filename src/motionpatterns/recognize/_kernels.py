"""Numba kernels of the per-query arithmetic of recognition.

The shape evidence evaluates a Student-t density at every comparison point,
axis and posterior draw (about a million terms for one trial against 30 tasks at
200 draws). In NumPy that is a chain of passes over the whole (draw, point,
axis) array; here it is one pass, with one logarithm per point instead of one
per axis (``sum_a log(1 + q_a) = log(prod_a (1 + q_a))``). The per-point
predictive (the mean over draws of the density, for the unknown score) and the
tempered sums per phase are taken in the same kernel.

The definitions these kernels compute are the NumPy functions they replace
(:func:`motionpatterns.recognize.shape.student_t_logpdf` and
:func:`motionpatterns.recognize.core.predictive_loglik`); tests hold them equal
to 1e-9. Numba compiles them on first use and caches them on disk (next to this
file, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)


@_jit
def t_point_loglik(loc, y, inv_scale, const, nu):  # pragma: no cover - compiled
    """Student-t log-density of each point summed over axes, per draw: (draw, point).

    ``loc`` (draw, point, axis) location draws; ``y`` (point, axis) the trial's
    positions; ``inv_scale`` (point, axis) ``1 / scale``; ``const`` (point,) the
    terms that do not depend on the draw (``sum_a c - log scale``); ``nu`` the
    degrees of freedom.
    """
    n_draw, n_point, n_axis = loc.shape
    out = np.empty((n_draw, n_point))
    half = 0.5 * (nu + 1.0)
    inv_nu = 1.0 / nu
    for s in range(n_draw):
        for p in range(n_point):
            prod = 1.0
            for a in range(n_axis):
                z = (y[p, a] - loc[s, p, a]) * inv_scale[p, a]
                prod *= 1.0 + z * z * inv_nu
            out[s, p] = const[p] - half * math.log(prod)
    return out


@_jit
def draw_mean_loglik(lp):  # pragma: no cover - compiled
    """``log mean_s exp(lp[s, p])`` for each point of (draw, point): (point,)."""
    n_draw, n_point = lp.shape
    top = np.full(n_point, -np.inf)
    for s in range(n_draw):
        for p in range(n_point):
            if lp[s, p] > top[p]:
                top[p] = lp[s, p]
    acc = np.zeros(n_point)
    for s in range(n_draw):
        for p in range(n_point):
            acc[p] += math.exp(lp[s, p] - top[p])
    out = np.empty(n_point)
    for p in range(n_point):
        if math.isfinite(top[p]):
            out[p] = top[p] + math.log(acc[p]) - math.log(n_draw)
        else:
            out[p] = top[p]
    return out


@_jit
def phase_sums(lp, phase, weight, n_phase):  # pragma: no cover - compiled
    """``weight`` times the sum of each phase's points, per draw: (draw, phase)."""
    n_draw, n_point = lp.shape
    out = np.zeros((n_draw, n_phase))
    for s in range(n_draw):
        for p in range(n_point):
            out[s, phase[p]] += lp[s, p]
    for s in range(n_draw):
        for k in range(n_phase):
            out[s, k] *= weight
    return out
