"""DTW alignment on NumPy arrays.

Series are ``(sz, d)`` arrays (time first, channels last), as tslearn expects. A
warping path is an ``(k, 2)`` integer array whose column 0 indexes the trial and
column 1 the reference; both columns are non-decreasing, start at 0 and end at the
last sample, and consecutive steps advance each index by 0 or 1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from itertools import chain
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tslearn.barycenters import dtw_barycenter_averaging
from tslearn.metrics import cdist_dtw, dtw_path

from motionpatterns.align._jit_cache import enable_tslearn_jit_cache
from motionpatterns.errors import InputError

enable_tslearn_jit_cache()

Band = Literal["sakoe_chiba", "itakura"] | None
How = Literal["auto", "mean", "any", "majority", "nearest"]

#: admissible values of ``band``
BANDS: tuple[str | None, ...] = (None, "sakoe_chiba", "itakura")
#: fraction of the longest series used as Sakoe-Chiba radius when none is given
DEFAULT_RADIUS_FRACTION = 0.1
#: number of trials among which :func:`medoid_index` searches by default
DEFAULT_MAX_CANDIDATES = 64

# tslearn's integer codes of its global constraints, as its compiled kernels take them
_CONSTRAINT_CODE = {None: 0, "itakura": 1, "sakoe_chiba": 2}


# -- inputs -------------------------------------------------------------------
def as_series(x: ArrayLike, name: str = "series") -> NDArray[np.float64]:
    """Return ``x`` as a finite ``(sz, d)`` float array (a 1-D input becomes ``(sz, 1)``).

    Raises
    ------
    InputError
        If ``x`` is empty, has more than two dimensions or holds NaN or infinity.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise InputError(f"must have shape (sz, d), got {a.shape}", field=name)
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise InputError(f"is empty (shape {a.shape})", field=name)
    if not np.all(np.isfinite(a)):
        raise InputError("contains NaN or infinity; fill the gaps before alignment", field=name)
    return a


def _series_list(series: Sequence[ArrayLike], name: str = "series") -> list[NDArray[np.float64]]:
    if len(series) == 0:
        raise InputError("no series given", field=name)
    out = [as_series(s, f"{name}[{k}]") for k, s in enumerate(series)]
    d = {s.shape[1] for s in out}
    if len(d) != 1:
        raise InputError(f"series have different numbers of channels {sorted(d)}", field=name)
    return out


def default_radius(*lengths: int) -> int:
    """Sakoe-Chiba radius used when none is given: 10 % of the longest length, at least 1."""
    return max(1, math.ceil(DEFAULT_RADIUS_FRACTION * max(lengths)))


def dtw_options(band: Band, radius: int | None, slope: float, *lengths: int) -> dict[str, Any]:
    """Keyword arguments of tslearn's DTW functions for a band.

    Parameters
    ----------
    band : {None, "sakoe_chiba", "itakura"}
        Global constraint.
    radius : int or None
        Sakoe-Chiba radius in samples; None gives :func:`default_radius` of ``lengths``.
    slope : float
        Itakura maximum slope (>= 1).
    *lengths : int
        Lengths of the series concerned.

    Returns
    -------
    dict
        ``global_constraint``, ``sakoe_chiba_radius`` and ``itakura_max_slope`` as needed.
    """
    if band not in BANDS:
        raise InputError(f"unknown band {band!r}; use one of {BANDS}", field="band")
    if band is None:
        if radius is not None:
            raise InputError("radius given without band='sakoe_chiba'", field="radius")
        return {}
    if band == "sakoe_chiba":
        if radius is None:
            radius = default_radius(*lengths)
        if int(radius) != radius or radius < 0:
            raise InputError(f"radius must be a non-negative integer, got {radius}", field="radius")
        return {"global_constraint": band, "sakoe_chiba_radius": int(radius)}
    if not slope >= 1.0:
        raise InputError(f"Itakura slope must be >= 1, got {slope}", field="slope")
    return {"global_constraint": band, "itakura_max_slope": float(slope)}


def _code_options(opts: dict[str, object]) -> dict[str, object]:
    out = dict(opts)
    if "global_constraint" in out:
        out["global_constraint"] = _CONSTRAINT_CODE[out["global_constraint"]]  # type: ignore[index]
    return out


def _path_array(path: list[tuple[int, int]]) -> NDArray[np.intp]:
    flat = np.fromiter(chain.from_iterable(path), dtype=np.intp, count=2 * len(path))
    return flat.reshape(-1, 2)


# -- preprocessing ------------------------------------------------------------
def derivative_estimate(x: ArrayLike) -> NDArray[np.float64]:
    """Derivative estimate of Keogh & Pazzani (2001) along axis 0.

    ``D[i] = ((x[i] - x[i-1]) + (x[i+1] - x[i-1]) / 2) / 2`` for interior samples; the
    first and last samples copy their neighbour's estimate.

    Parameters
    ----------
    x : array_like, shape (sz, ...)
        A series.

    Returns
    -------
    numpy.ndarray, shape (sz, ...)
        The estimate (zeros for a single sample).
    """
    a = np.asarray(x, dtype=float)
    out = np.zeros_like(a)
    n = a.shape[0]
    if n == 2:
        out[:] = a[1] - a[0]
    elif n > 2:
        out[1:-1] = ((a[1:-1] - a[:-2]) + (a[2:] - a[:-2]) / 2.0) / 2.0
        out[0] = out[1]
        out[-1] = out[-2]
    return out


@overload
def normalise(
    series: Sequence[ArrayLike], *, return_stats: Literal[False] = False
) -> list[NDArray[np.float64]]: ...
@overload
def normalise(
    series: Sequence[ArrayLike], *, return_stats: Literal[True]
) -> tuple[list[NDArray[np.float64]], NDArray, NDArray]: ...
def normalise(
    series: Sequence[ArrayLike], *, return_stats: bool = False
) -> list[NDArray[np.float64]] | tuple[list[NDArray[np.float64]], NDArray, NDArray]:
    """Z-score every channel with its mean and standard deviation over all trials.

    Parameters
    ----------
    series : sequence of array_like, each (sz_i, d)
        The trials; channels (last axis) may be in different units.
    return_stats : bool
        Also return the mean and standard deviation used.

    Returns
    -------
    list of numpy.ndarray
        The normalised series. A channel with zero spread is only centred.
    mean, std : numpy.ndarray, shape (d,)
        Only with ``return_stats``.
    """
    arrs = [np.asarray(s, dtype=float) for s in series]
    if not arrs:
        raise InputError("no series given", field="series")
    pooled = np.concatenate([a.reshape(a.shape[0], -1) for a in arrs], axis=0)
    mean = np.nanmean(pooled, axis=0)
    std = np.nanstd(pooled, axis=0)
    std = np.where(np.isfinite(std) & (std > 0), std, 1.0)
    shape = arrs[0].shape[1:]
    out = [(a - mean.reshape(shape)) / std.reshape(shape) for a in arrs]
    if return_stats:
        return out, mean.reshape(shape), std.reshape(shape)
    return out


def resample(x: ArrayLike, m: int) -> NDArray[np.float64]:
    """Linearly resample ``x`` (sz, ...) onto ``m`` evenly spaced samples of the same span."""
    a = np.asarray(x, dtype=float)
    if m < 1:
        raise InputError(f"number of samples must be >= 1, got {m}", field="n_samples")
    n = a.shape[0]
    if n == m:
        return a.copy()
    if n == 1:
        return np.repeat(a, m, axis=0)
    pos = np.linspace(0.0, n - 1.0, m)
    lo = np.minimum(np.floor(pos).astype(np.intp), n - 2)
    w = (pos - lo).reshape((m,) + (1,) * (a.ndim - 1))
    return a[lo] * (1.0 - w) + a[lo + 1] * w


# -- DTW ----------------------------------------------------------------------
def _dtw(x: NDArray, y: NDArray, opts: dict[str, object]) -> tuple[NDArray[np.intp], float]:
    try:
        path, dist = dtw_path(x, y, be="numpy", **opts)
    except RuntimeWarning as e:  # tslearn's infeasible-constraint signal
        raise InputError(str(e), field="band") from e
    return _path_array(path), float(dist)


def warping_path(
    x: ArrayLike,
    y: ArrayLike,
    *,
    band: Band = None,
    radius: int | None = None,
    slope: float = 2.0,
    derivative: bool = False,
) -> tuple[NDArray[np.intp], float]:
    """DTW warping path between a trial ``x`` and a reference ``y``.

    Parameters
    ----------
    x : array_like, shape (n, d)
        The trial.
    y : array_like, shape (m, d)
        The reference.
    band : {None, "sakoe_chiba", "itakura"}
        Global constraint of the path.
    radius : int, optional
        Sakoe-Chiba radius in samples (tslearn's definition: ``|i - j| <= radius`` for
        equal lengths, widened by the length difference otherwise). Default 10 % of the
        longer series.
    slope : float
        Itakura maximum slope.
    derivative : bool
        Derivative DTW (Keogh & Pazzani): DTW on :func:`derivative_estimate` of both series.

    Returns
    -------
    path : numpy.ndarray of int, shape (k, 2)
        Column 0 indexes ``x``, column 1 indexes ``y``.
    distance : float
        DTW distance (square root of the summed squared Euclidean costs along the path).
    """
    xs = as_series(x, "x")
    ys = as_series(y, "y")
    if xs.shape[1] != ys.shape[1]:
        raise InputError(f"x has {xs.shape[1]} channels, y has {ys.shape[1]}", field="y")
    if derivative:
        xs, ys = derivative_estimate(xs), derivative_estimate(ys)
    opts = dtw_options(band, radius, slope, xs.shape[0], ys.shape[0])
    return _dtw(xs, ys, opts)


def paths_to_reference(
    series: Sequence[ArrayLike],
    reference: ArrayLike,
    *,
    band: Band = None,
    radius: int | None = None,
    slope: float = 2.0,
    derivative: bool = False,
    n_jobs: int | None = None,
) -> tuple[list[NDArray[np.intp]], NDArray[np.float64]]:
    """Warping paths of every series to one reference.

    Parameters
    ----------
    series : sequence of array_like, each (n_i, d)
        The trials.
    reference : array_like, shape (m, d)
        The reference.
    band, radius, slope, derivative
        As in :func:`warping_path`; a default radius is taken from the longest series.
    n_jobs : int, optional
        Number of threads (tslearn's kernels release the GIL); None or 1 runs serially.

    Returns
    -------
    paths : list of numpy.ndarray, each (k_i, 2)
    distances : numpy.ndarray, shape (n_series,)
    """
    xs = _series_list(series)
    ref = as_series(reference, "reference")
    if ref.shape[1] != xs[0].shape[1]:
        raise InputError(
            f"reference has {ref.shape[1]} channels, series have {xs[0].shape[1]}",
            field="reference",
        )
    if derivative:
        xs = [derivative_estimate(s) for s in xs]
        ref = derivative_estimate(ref)
    opts = dtw_options(band, radius, slope, ref.shape[0], *(s.shape[0] for s in xs))
    if n_jobs is None or n_jobs == 1:
        res = [_dtw(s, ref, opts) for s in xs]
    else:
        workers = None if n_jobs < 0 else n_jobs
        with ThreadPoolExecutor(max_workers=workers) as pool:
            res = list(pool.map(lambda s: _dtw(s, ref, opts), xs))
    paths = [p for p, _ in res]
    return paths, np.array([d for _, d in res], dtype=float)


def candidate_indices(n: int, max_candidates: int | None = DEFAULT_MAX_CANDIDATES) -> NDArray:
    """Indices of the trials searched by :func:`medoid_index`: all, or evenly spaced ones."""
    if max_candidates is None or n <= max_candidates:
        return np.arange(n)
    if max_candidates < 1:
        raise InputError(
            f"max_candidates must be >= 1, got {max_candidates}", field="max_candidates"
        )
    return np.unique(np.rint(np.linspace(0, n - 1, max_candidates)).astype(np.intp))


def medoid_index(
    series: Sequence[ArrayLike],
    *,
    band: Band = None,
    radius: int | None = None,
    slope: float = 2.0,
    derivative: bool = False,
    max_candidates: int | None = DEFAULT_MAX_CANDIDATES,
    n_jobs: int | None = None,
) -> int:
    """Index of the DTW medoid: the series with the smallest summed DTW distance to the others.

    With more than ``max_candidates`` series the search runs among
    ``max_candidates`` evenly spaced series (index order), and the sums are over those
    candidates only; this keeps the cost at ``max_candidates**2 / 2`` DTW computations
    instead of ``n**2 / 2``. ``max_candidates=None`` searches all series.

    Parameters
    ----------
    series : sequence of array_like, each (n_i, d)
        The trials.
    band, radius, slope, derivative
        As in :func:`warping_path`; a default radius is taken from the longest series.
    max_candidates : int or None
        Largest number of series compared pairwise.
    n_jobs : int, optional
        Passed to :func:`tslearn.metrics.cdist_dtw`.

    Returns
    -------
    int
        Index into ``series``.
    """
    xs = _series_list(series)
    if derivative:
        xs = [derivative_estimate(s) for s in xs]
    if len(xs) == 1:
        return 0
    cand = candidate_indices(len(xs), max_candidates)
    opts = dtw_options(band, radius, slope, *(s.shape[0] for s in xs))
    sub = [xs[i] for i in cand]
    try:
        if len({s.shape[0] for s in sub}) == 1:
            dist = cdist_dtw(np.stack(sub), n_jobs=n_jobs, be="numpy", **opts)
        else:
            dist = cdist_dtw(sub, n_jobs=n_jobs, be="numpy", **opts)
    except RuntimeWarning as e:
        raise InputError(str(e), field="band") from e
    return int(cand[int(np.argmin(dist.sum(axis=1)))])


def dba_reference(
    series: Sequence[ArrayLike],
    *,
    size: int | None = None,
    init: Literal["medoid", "mean"] | ArrayLike = "medoid",
    band: Band = None,
    radius: int | None = None,
    slope: float = 2.0,
    derivative: bool = False,
    max_iter: int = 30,
    tol: float = 1e-5,
    max_candidates: int | None = DEFAULT_MAX_CANDIDATES,
    n_jobs: int | None = None,
) -> NDArray[np.float64]:
    """DTW barycentre (DBA, Petitjean et al. 2011) of the series, by tslearn.

    Parameters
    ----------
    series : sequence of array_like, each (n_i, d)
        The trials.
    size : int, optional
        Number of samples of the barycentre; default the length of the initial one.
    init : {"medoid", "mean"} or array_like
        Initial barycentre: the DTW medoid (:func:`medoid_index`), tslearn's
        resampled point-wise mean, or a given ``(sz, d)`` array; resampled to ``size``.
    band, radius, slope, derivative
        As in :func:`warping_path`. With ``derivative`` the barycentre is that of the
        derivative estimates.
    max_iter, tol : int, float
        Stopping rule of tslearn's majorise-minimise iterations.
    max_candidates : int or None
        Passed to :func:`medoid_index` for ``init="medoid"``.
    n_jobs : int, optional
        Passed to tslearn.

    Returns
    -------
    numpy.ndarray, shape (size, d)
    """
    xs = _series_list(series)
    if derivative:
        xs = [derivative_estimate(s) for s in xs]
    lengths = [s.shape[0] for s in xs]
    if size is not None:
        size = int(size)
        lengths.append(size)
    opts = dtw_options(band, radius, slope, *lengths)
    if isinstance(init, str) and init == "mean":
        start = None
    elif isinstance(init, str) and init == "medoid":
        k = medoid_index(
            xs,
            band=band,
            radius=opts.get("sakoe_chiba_radius"),
            slope=slope,
            max_candidates=max_candidates,
            n_jobs=n_jobs,
        )
        start = xs[k]
    elif isinstance(init, str):
        raise InputError(f"unknown init {init!r}", field="init")
    else:
        start = as_series(init, "init")
    if start is not None and size is not None:
        start = resample(start, size)
    try:
        out = dtw_barycenter_averaging(
            xs if len(set(lengths)) > 1 else np.stack(xs),
            barycenter_size=size,
            init_barycenter=start,
            max_iter=max_iter,
            tol=tol,
            metric_params=_code_options(opts) or None,
            n_jobs=n_jobs,
        )
    except RuntimeWarning as e:
        raise InputError(str(e), field="band") from e
    return np.asarray(out, dtype=float)


# -- paths onto the reference grid ---------------------------------------------
def _groups(path: ArrayLike, m: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray]:
    """Trial indices, start of each reference index's run in the path, run lengths."""
    p = np.asarray(path)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
        raise InputError(f"path must have shape (k, 2), got {p.shape}", field="path")
    j = p[:, 1]
    dj = np.diff(j)
    if j[0] != 0 or j[-1] != m - 1 or np.any(dj < 0) or np.any(dj > 1):
        raise InputError(f"path does not cover reference indices 0..{m - 1} in order", field="path")
    starts = np.flatnonzero(np.concatenate(([True], dj != 0)))
    counts = np.diff(np.append(starts, j.size))
    return p[:, 0], starts, counts


def warp_index(path: ArrayLike, m: int) -> NDArray[np.float64]:
    """Warp function: mean trial sample index matched to each of the ``m`` reference indices.

    The result is non-decreasing; evaluated on ``ntime = j / (m - 1)`` it maps
    normalised time to (fractional) trial samples.
    """
    i, starts, counts = _groups(path, m)
    return np.add.reduceat(i.astype(float), starts) / counts


def warp_time(path: ArrayLike, time: ArrayLike, m: int) -> NDArray[np.float64]:
    """The trial's time (e.g. seconds) at each of the ``m`` reference indices.

    ``time`` (n,) is interpolated linearly at :func:`warp_index`.
    """
    t = np.asarray(time, dtype=float)
    return np.interp(warp_index(path, m), np.arange(t.size, dtype=float), t)


def increasing_bounds(inner: ArrayLike) -> NDArray[np.float64]:
    """Phase bounds ``0, inner..., 1`` in normalised time, kept strictly increasing even
    where a phase collapses in a mean."""
    bounds = np.concatenate([[0.0], np.asarray(inner, dtype=float), [1.0]])
    eps = 1e-3
    for i in range(1, bounds.size):
        bounds[i] = max(bounds[i], bounds[i - 1] + eps)
    return np.clip(bounds / bounds[-1], 0.0, 1.0)


def mean_phase_bounds(
    times: Sequence[ArrayLike], phase_starts: Sequence[ArrayLike]
) -> NDArray[np.float64]:
    """Trials' mean phase bounds in normalised time, (phase + 1,).

    Each trial's phase starts (seconds, (phase,), the first at its first sample)
    over its span, averaged over the trials (:func:`increasing_bounds`).
    """
    inner = []
    for t, s in zip(times, phase_starts, strict=True):
        t = np.asarray(t, dtype=float)
        inner.append((np.asarray(s, dtype=float)[1:] - t[0]) / max(t[-1] - t[0], 1e-12))
    return increasing_bounds(np.mean(inner, axis=0))


def phase_registration(
    time: ArrayLike, phase_starts: ArrayLike, bounds: ArrayLike, m: int
) -> NDArray[np.float64]:
    """A trial's instants at ``m`` evenly spaced normalised times, (m,) seconds.

    Each phase of the trial (``phase_starts``, seconds, (phase,)) is mapped
    linearly onto its span ``bounds[i]..bounds[i + 1]`` of normalised time
    (``bounds`` (phase + 1,) increasing from 0 to 1): the trial's phase bounds
    land on the given ones, as a new trial is read phase by phase.
    """
    t = np.asarray(time, dtype=float)
    s = np.clip(np.asarray(phase_starts, dtype=float)[1:], t[0], t[-1])
    knots = np.maximum.accumulate(np.concatenate([[t[0]], s, [t[-1]]]))
    return np.interp(np.linspace(0.0, 1.0, int(m)), np.asarray(bounds, dtype=float), knots)


def _auto_how(dtype: np.dtype) -> str:
    if dtype == np.bool_:
        return "any"
    if np.issubdtype(dtype, np.integer):
        return "majority"
    if np.issubdtype(dtype, np.floating) or np.issubdtype(dtype, np.complexfloating):
        return "mean"
    return "nearest"


def _warp_grouped(values: NDArray, i: NDArray, starts: NDArray, counts: NDArray, how: str):
    m = starts.size
    if how == "auto":
        how = _auto_how(values.dtype)
    if how == "mean":
        v = values[i]
        if not np.issubdtype(v.dtype, np.inexact):
            v = v.astype(float)
        shape = (m,) + (1,) * (v.ndim - 1)
        nan = np.isnan(v)
        if not nan.any():
            return np.add.reduceat(v, starts, axis=0) / counts.reshape(shape)
        s = np.add.reduceat(np.where(nan, 0.0, v), starts, axis=0)
        c = np.add.reduceat((~nan).astype(np.intp), starts, axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(c > 0, s / np.maximum(c, 1), np.nan)
    if how == "any":
        return np.logical_or.reduceat(values[i].astype(bool), starts, axis=0)
    nearest = np.floor(np.add.reduceat(i.astype(float), starts) / counts + 0.5).astype(np.intp)
    if how == "nearest":
        return values[nearest]
    if how != "majority":
        raise InputError(f"unknown warp method {how!r}", field="how")
    v = values[i]
    k = v.shape[0]
    flat = v.reshape(k, -1)
    near = values[nearest].reshape(m, -1)
    out = np.empty((m, flat.shape[1]), dtype=values.dtype)
    group = np.repeat(np.arange(m), counts)
    for col in range(flat.shape[1]):
        uniq, inv = np.unique(flat[:, col], return_inverse=True)
        u = uniq.size
        tally = np.bincount(group * u + inv.ravel(), minlength=m * u).reshape(m, u)
        best = tally.argmax(axis=1)
        near_code = np.searchsorted(uniq, near[:, col])
        keep = tally[np.arange(m), near_code] == tally[np.arange(m), best]
        out[:, col] = uniq[np.where(keep, near_code, best)]
    return out.reshape((m, *values.shape[1:]))


def warp(values: ArrayLike, path: ArrayLike, m: int, *, how: How = "auto") -> NDArray:
    """Resample a trial's channel onto the reference's ``m`` samples along a warping path.

    Parameters
    ----------
    values : array_like, shape (n, ...)
        Any channel of the trial, time first; the same path serves every channel.
    path : array_like of int, shape (k, 2)
        Warping path (column 0 trial, column 1 reference).
    m : int
        Number of reference samples.
    how : {"auto", "mean", "any", "majority", "nearest"}
        How the trial samples matched to one reference index are combined: their
        mean ignoring NaN (float; "auto" for floats), logical or (bool flags; "auto"
        for bools), the most frequent value with ties going to the sample nearest the
        mean matched index, halves rounded up (integer codes; "auto" for integers), or
        that nearest sample (other dtypes).

    Returns
    -------
    numpy.ndarray, shape (m, ...)
    """
    a = np.asarray(values)
    i, starts, counts = _groups(path, m)
    if a.ndim == 0 or i.max() >= a.shape[0]:
        raise InputError(
            f"values have {a.shape[0] if a.ndim else 0} samples but the path reaches {i.max()}",
            field="values",
        )
    return _warp_grouped(a, i, starts, counts, how)


def unwarp(values: ArrayLike, path: ArrayLike, n: int, *, how: How = "auto") -> NDArray:
    """Map values on the reference's samples (m, ...) back onto the trial's ``n`` samples.

    The inverse direction of :func:`warp`: each trial sample receives the combination
    of the reference samples it is matched to.
    """
    p = np.asarray(path)
    return warp(values, p[:, ::-1], n, how=how)
