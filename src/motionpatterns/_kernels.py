"""Numba kernels of the per-trial loops of description and recognition.

Walking a path to thin it (:func:`motionpatterns.features.core.thin_path`) is a
loop in which each step depends on the last kept sample. The shape evidence
evaluates a Student-t density at every comparison point, axis and posterior
draw (about a million terms for one trial against 30 tasks at 200 draws). In
NumPy that is a chain of passes over the whole (draw, point, axis) array; here
it is one pass, with one logarithm per point instead of one per axis
(``sum_a log(1 + q_a) = log(prod_a (1 + q_a))``). The per-point predictive (the
mean over draws of the density, for the unknown score) and the tempered sums
per phase are single passes too.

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
def t_point_loglik(loc, y, inv_scale, const, half, inv_nu):  # pragma: no cover - compiled
    """Student-t log-density of each point summed over axes, per draw: (draw, point).

    ``loc`` (draw, point, axis) location draws; ``y`` (point, axis) the trial's
    positions; ``inv_scale`` (point, axis) ``1 / scale``; per point, ``const``
    the terms that do not depend on the draw (``sum_a c - log scale``), ``half``
    ``(nu + 1) / 2`` and ``inv_nu`` ``1 / nu`` of its degrees of freedom ``nu``.
    """
    n_draw, n_point, n_axis = loc.shape
    out = np.empty((n_draw, n_point))
    for s in range(n_draw):
        for p in range(n_point):
            prod = 1.0
            for a in range(n_axis):
                z = (y[p, a] - loc[s, p, a]) * inv_scale[p, a]
                prod *= 1.0 + z * z * inv_nu[p]
            out[s, p] = const[p] - half[p] * math.log(prod)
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
def slot_sums(lp, slot, weight, n_slot):  # pragma: no cover - compiled
    """Weighted sums of the points of each slot, per draw: (draw, slot).

    Point ``p`` adds ``weight[p] * lp[s, p]`` to slot ``slot[p]``.
    """
    n_draw, n_point = lp.shape
    out = np.zeros((n_draw, n_slot))
    for s in range(n_draw):
        for p in range(n_point):
            out[s, slot[p]] += weight[p] * lp[s, p]
    return out


@_jit
def thin_path(p, d2):  # pragma: no cover - compiled
    """Indices kept walking along ``p`` (point, axis) at a squared spacing ``d2``.

    The first and the last sample are kept; a sample is kept when it lies at
    least ``sqrt(d2)`` from the last kept one.
    """
    n, n_axis = p.shape
    keep = np.empty(n, dtype=np.intp)
    keep[0] = 0
    k = 1
    last = 0
    for i in range(1, n - 1):
        acc = 0.0
        for a in range(n_axis):
            dv = p[i, a] - p[last, a]
            acc += dv * dv
        if acc >= d2:
            keep[k] = i
            k += 1
            last = i
    keep[k] = n - 1
    return keep[: k + 1].copy()
