"""Piecewise-quadratic trajectory basis with exact continuity at the knots.

Normalised time ``t`` in [0, 1] is cut at the phase boundaries (each phase split
into ``k`` equal sub-segments). The raw basis is a truncated-power basis

* ``C1`` (default): ``1, t, t^2`` and ``((t - k_j)_+ / w_j)^2`` per interior knot
  ``k_j``; every piece is a quadratic and value *and* slope are continuous at each
  knot, only the curvature jumps;
* ``C0``: in addition ``(t - k_j)_+ / w_j`` per knot, so the slope may jump too.

``w_j`` is the width of the segment that starts at knot ``j``, so each knot
coefficient is the displacement it adds at the end of that segment. Because
continuity is built into the basis it holds exactly for every coefficient vector,
for the task curve and for each trial's curve.

The raw basis is then orthonormalised (QR on a uniform grid of ``t``) so that the
columns are orthonormal in ``L2[0, 1]`` and the first one is the constant 1. The
sampler works with coefficients on this basis: they are nearly uncorrelated in
the likelihood, and a coefficient deviation of ``d`` moves the curve by ``d`` in
root-mean-square, which gives the hierarchical scales a direct meaning.
:func:`local_coefficient_map` converts coefficients to ``b0 + b1 u + b2 u^2`` of
each segment's local normalised time ``u`` in [0, 1].
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray

_GRID = 512


def segment_edges(phase_bounds: ArrayLike, segments_per_phase: int) -> NDArray[np.float64]:
    """Segment edges in normalised time: each phase cut into equal sub-segments.

    Parameters
    ----------
    phase_bounds : array_like, shape (phase + 1,)
    segments_per_phase : int

    Returns
    -------
    ndarray, shape (phase * segments_per_phase + 1,)
    """
    b = np.asarray(phase_bounds, dtype=np.float64)
    k = int(segments_per_phase)
    if k < 1:
        raise ValueError("segments_per_phase must be >= 1")
    inner = [np.linspace(b[i], b[i + 1], k + 1)[:-1] for i in range(b.size - 1)]
    return np.concatenate([*inner, b[-1:]])


def n_basis(n_segments: int, continuity: str) -> int:
    """Number of basis functions for ``n_segments`` pieces."""
    knots = n_segments - 1
    if continuity == "C1":
        return 3 + knots
    if continuity == "C0":
        return 3 + 2 * knots
    raise ValueError(f"continuity must be 'C0' or 'C1', got {continuity!r}")


def raw_basis(t: ArrayLike, edges: ArrayLike, continuity: str = "C1") -> NDArray[np.float64]:
    """Truncated-power basis evaluated at ``t``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Normalised time.
    edges : array_like, shape (segment + 1,)
        Segment edges from :func:`segment_edges`.
    continuity : {"C1", "C0"}

    Returns
    -------
    ndarray, shape (n, n_basis)
    """
    t = np.asarray(t, dtype=np.float64)
    e = np.asarray(edges, dtype=np.float64)
    knots = e[1:-1]
    widths = np.diff(e)[1:]
    if continuity not in ("C0", "C1"):
        raise ValueError(f"continuity must be 'C0' or 'C1', got {continuity!r}")
    out = np.empty((t.size, n_basis(e.size - 1, continuity)))
    out[:, 0] = 1.0
    out[:, 1] = t
    out[:, 2] = t**2
    plus = np.clip(t[:, None] - knots[None, :], 0.0, None) / widths[None, :]
    if continuity == "C0":  # the kinks, then the squares
        out[:, 3 : 3 + knots.size] = plus
    out[:, out.shape[1] - knots.size :] = plus**2
    return out


def orthonormaliser(edges: ArrayLike, continuity: str = "C1") -> NDArray[np.float64]:
    """Matrix ``T`` such that ``raw_basis(t) @ T`` is orthonormal in ``L2[0, 1]``.

    The first orthonormal column is the constant function 1. The matrix depends
    on the edges alone, so it is computed once per edges (read-only).
    """
    e = np.ascontiguousarray(edges, dtype=np.float64)
    return _orthonormaliser(e.tobytes(), e.shape, str(continuity))


@functools.lru_cache(maxsize=256)
def _orthonormaliser(edges: bytes, shape: tuple[int, ...], continuity: str) -> NDArray[np.float64]:
    e = np.frombuffer(edges, dtype=np.float64).reshape(shape)
    grid = (np.arange(_GRID) + 0.5) / _GRID
    b = raw_basis(grid, e, continuity) / np.sqrt(_GRID)
    _, r = np.linalg.qr(b)
    signs = np.sign(np.diag(r))
    signs[signs == 0] = 1.0
    r = r * signs[:, None]
    out = np.linalg.inv(r)
    out.setflags(write=False)
    return out


def design(t: ArrayLike, edges: ArrayLike, continuity: str = "C1") -> NDArray[np.float64]:
    """Orthonormal basis evaluated at ``t``, shape (n, n_basis)."""
    return raw_basis(t, edges, continuity) @ orthonormaliser(edges, continuity)


def local_coefficient_map(edges: ArrayLike, continuity: str = "C1") -> NDArray[np.float64]:
    """Map from orthonormal coefficients to each segment's local quadratic.

    Returns
    -------
    ndarray, shape (segment, 3, n_basis)
        ``L[s] @ c`` gives ``(b0, b1, b2)`` with the curve on segment ``s`` equal to
        ``b0 + b1 u + b2 u^2`` for local time ``u = (t - e_s) / (e_{s+1} - e_s)``.
    """
    e = np.asarray(edges, dtype=np.float64)
    u = np.array([0.0, 0.5, 1.0])
    vander_inv = np.linalg.inv(np.vander(u, 3, increasing=True))
    tmat = orthonormaliser(e, continuity)
    out = []
    for s in range(e.size - 1):
        t = e[s] + u * (e[s + 1] - e[s])
        out.append(vander_inv @ raw_basis(t, e, continuity) @ tmat)
    return np.stack(out)


def block_design(
    t_obs: NDArray[np.float64],
    trial_of_obs: NDArray[np.int64],
    task_of_trial: NDArray[np.int64],
    edges_per_task: list[NDArray[np.float64]],
    continuity: str,
) -> NDArray[np.float64]:
    """Dense design matrix of all samples against all trials' coefficients.

    Column ``trial * n_basis + b`` holds basis function ``b`` (of the trial's task)
    for the samples of that trial and zero elsewhere, so that
    ``X @ C.reshape(trial * n_basis, axis)`` evaluates every trial's curve in one
    matrix product.

    Returns
    -------
    ndarray, shape (obs, trial * n_basis)
    """
    nb = n_basis(edges_per_task[0].size - 1, continuity)
    n_trial = task_of_trial.size
    x = np.zeros((t_obs.size, n_trial * nb))
    task_of_obs = task_of_trial[trial_of_obs]
    for task, edges in enumerate(edges_per_task):
        rows = np.nonzero(task_of_obs == task)[0]
        if rows.size == 0:
            continue
        values = design(t_obs[rows], edges, continuity)
        cols = trial_of_obs[rows][:, None] * nb + np.arange(nb)[None, :]
        x[rows[:, None], cols] = values
    return x


def trial_coefficients(
    t: ArrayLike, y: ArrayLike, trial: ArrayLike, edges: ArrayLike, continuity: str = "C1"
) -> NDArray[np.float64]:
    """Least-squares coefficients (trial, axis, basis) of each trial's curve.

    ``t`` (obs,) normalised times, ``y`` (obs, axis) positions and ``trial``
    (obs,) the trial of each observation; trials in increasing label order.
    Observations with a non-finite position are left out.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    trial = np.asarray(trial)
    ok = np.all(np.isfinite(y), axis=1)
    x = design(t[ok], edges, continuity)  # once for every trial's observations
    labels, which = np.unique(trial, return_inverse=True)
    which = which.ravel()[ok]
    y = y[ok]
    out = []
    for r in range(labels.size):
        sel = which == r
        beta, *_ = np.linalg.lstsq(x[sel], y[sel], rcond=None)
        out.append(beta.T)
    return np.stack(out)
