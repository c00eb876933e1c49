"""Discrete trajectory features on NumPy arrays: movement directions and hand orientation.

This is the array layer; :mod:`motionpatterns.features.dataset` wraps it for trial
Datasets with named dimensions. Array conventions: the Cartesian axis is always
the **last** axis (``(..., 3)`` or ``(..., 2)``) and, where there is one, the
sample (or resampled point) axis comes just before it: positions are
``(..., n, ndim)``. Functions whose output length depends on the data
(:func:`resample_arclength`) take a single path ``(n, ndim)``.

Movement directions ("curvatures" of the paper, section III-D)
---------------------------------------------------------------
Successive points of a path are compared in coordinates centred on a reference
origin ``o`` (see :func:`resolve_origin`). Each step gets three components, each
a signed *length* so that one dead zone applies to all of them:

``radial``
    change of the distance to ``o`` (positive = **further**, negative = **closer**).
    Cylindrical: the horizontal distance ``rho = hypot(x, y)``. Spherical: the
    3-D distance ``r = |p - o|``.
``lateral``
    the arc length ``rho * dtheta`` of the azimuth change about the vertical axis
    through ``o``, computed as the component of the step along the azimuthal unit
    vector at its midpoint (equal to ``rho * dtheta`` for small steps, exactly the
    chord on a circle about ``o``, and never longer than the step). Positive =
    counter-clockwise seen from above = **left** (the point moves to the left of an
    observer standing at ``o`` and facing it); negative = **right**. Same in both
    systems.
``vertical``
    cylindrical: the height change ``dh = dz``. Spherical: the elevation arc
    ``r * dphi``, ``phi`` the elevation angle above the horizontal plane of ``o``,
    computed likewise along the elevation unit vector at the midpoint. In the
    spherical system a step is therefore *further/closer* when ``r``
    changes while ``phi`` does not, *up/down* when ``phi`` changes, and
    *further-up*, *closer-down*, ... when both do: the combination of ``dr`` and
    ``dphi`` of the paper. A purely vertical step is plain "up" in the cylindrical
    system everywhere, and in the spherical system only at the height of ``o``;
    above it, it moves away from ``o`` as well ("further-up").

The side on which a step passes the vertical axis through ``o`` decides between
left and right, so steps passing within about a dead zone of that axis are
sensitive to noise; a step whose midpoint lies on it has lateral (and spherical
vertical) component 0.

A component whose magnitude is at most the dead zone is 0, so negligible motion
is "still". The default dead zone is :data:`DEAD_ZONE_FRACTION` of the step
length, ``sin(22.5 deg) ~ 0.383``: for a step of that length in a plane, a
component is non-zero exactly when the step is within 67.5 degrees of its axis,
which splits the plane into the eight 45-degree sectors of a compass rose.

Vocabulary
----------
Each component is -1, 0 or +1, mapped to a digit ``0 -> 0``, ``+1 -> 1``,
``-1 -> 2``. The code is ``9 * radial + 3 * lateral + vertical`` (digits) for 3-D
paths (27 classes, :data:`DIRECTIONS`) and ``3 * radial + lateral`` for 2-D paths
(9 classes, :data:`DIRECTIONS_2D`, no vertical component; a 2-D code ``c`` is the
3-D code ``3 * c`` of the same motion with vertical 0). Code 0 is "still" in both.
Names join the non-zero parts in the order radial, vertical, lateral with ``-``:
``"still"``, ``"up"``, ``"left"``, ``"up-left"``, ``"further-up-left"``,
``"closer-down-right"``. Steps that cannot be classified (NaN) get
:data:`MISSING` (-1).

Rate independence
-----------------
Successive *samples* are a poor basis for counting: a 240 Hz sensor yields 2.4
times as many steps as a 100 Hz one, and tiny steps drown in the dead zone.
The classes are therefore computed on the path resampled at a fixed arc-length
step (:func:`resample_arclength`). :data:`DEFAULT_STEP_IN` (0.25 in) suits the
hand trajectories in inches; for position-only data in unknown units, the
scale-free option :data:`DEFAULT_STEP_FRACTION` (1/200 of the total path length)
gives 200 steps per path whatever the unit. A still hand with sensor noise
accumulates path length slowly; the chords between its resampled points are
then far shorter than the step and fall in the dead zone ("still"). With a
scale-free step this distinction is lost (the step shrinks with the noise).

Hand orientation
----------------
The hand plane passes through the index, middle and ring fingertips; its unit
normal ``n = (middle - index) x (ring - index) / |...|`` is compared with the
tracker's z axis: ``|n . z| >= cos(top_deg)`` is "top", ``|n . z| <= cos(side_deg)``
is "side", otherwise "intermediate" (:data:`ORIENTATIONS`; defaults 30 and 60
degrees). Collinear or missing fingertips give :data:`MISSING`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from motionpatterns.errors import InputError

System = Literal["cylindrical", "spherical"]
OriginSpec = Literal["tracker", "start", "end", "centroid"] | ArrayLike

SYSTEMS: tuple[str, ...] = ("cylindrical", "spherical")
ORIGINS: tuple[str, ...] = ("tracker", "start", "end", "centroid")

#: integer code of a step or sample that cannot be classified
MISSING = -1
#: default arc-length step for trajectories in inches
DEFAULT_STEP_IN = 0.25
#: default scale-free step, as a fraction of the total path length
DEFAULT_STEP_FRACTION = 1.0 / 200.0
#: step of positions divided by the motion's mean distance from its centroid: 4.5 mm of a
#: handwritten shape whose points lie 30 mm from their centroid on average, a step coarse
#: enough that pen and tracker noise of a few tenths of a mm does not turn it
DEFAULT_STEP_SCALED = 0.15
#: default dead zone as a fraction of the step length: sin(22.5 degrees)
DEAD_ZONE_FRACTION = float(np.sin(np.pi / 8.0))

RADIAL_NAMES = {1: "further", -1: "closer"}
LATERAL_NAMES = {1: "left", -1: "right"}
VERTICAL_NAMES = {1: "up", -1: "down"}
_TRITS = (0, 1, -1)  # digit -> component value


def _direction_name(radial: int, lateral: int, vertical: int) -> str:
    parts = [
        RADIAL_NAMES.get(radial, ""),
        VERTICAL_NAMES.get(vertical, ""),
        LATERAL_NAMES.get(lateral, ""),
    ]
    return "-".join(p for p in parts if p) or "still"


#: the 27 direction classes of 3-D paths, indexed by code
DIRECTIONS: tuple[str, ...] = tuple(
    _direction_name(r, lat, v) for r in _TRITS for lat in _TRITS for v in _TRITS
)
#: the 9 direction classes of 2-D paths (no vertical component), indexed by code
DIRECTIONS_2D: tuple[str, ...] = tuple(_direction_name(r, lat, 0) for r in _TRITS for lat in _TRITS)
#: hand-orientation classes, indexed by code
ORIENTATIONS: tuple[str, ...] = ("top", "intermediate", "side")


def direction_vocabulary(ndim: int = 3, system: str = "cylindrical") -> tuple[str, ...]:
    """The fixed direction vocabulary of a feature set.

    Parameters
    ----------
    ndim : {2, 3}
        Number of Cartesian axes of the path.
    system : {"cylindrical", "spherical"}
        Coordinate system. Both use the same vocabulary; in 2-D they coincide
        (polar coordinates).

    Returns
    -------
    tuple of str
        :data:`DIRECTIONS` (27 classes) for ``ndim=3``, :data:`DIRECTIONS_2D`
        (9 classes) for ``ndim=2``; the position of a name is its code.
    """
    _check_system(system)
    if ndim == 3:
        return DIRECTIONS
    if ndim == 2:
        return DIRECTIONS_2D
    raise InputError(f"paths must have 2 or 3 axes, got {ndim}", field="axis")


def _check_system(system: str) -> None:
    if system not in SYSTEMS:
        raise InputError(f"unknown coordinate system {system!r}; use one of {SYSTEMS}")


def _digit(component: NDArray[np.int_]) -> NDArray[np.int_]:
    return np.where(component < 0, 2, component)


def encode_direction(
    radial: ArrayLike, lateral: ArrayLike, vertical: ArrayLike | None = None
) -> NDArray[np.int8]:
    """Direction codes from signed components.

    Parameters
    ----------
    radial, lateral : array_like of int
        -1, 0 or +1 (closer/further, right/left); broadcast together.
    vertical : array_like of int, optional
        -1, 0 or +1 (down/up). Omitted for the 9-class 2-D vocabulary.

    Returns
    -------
    numpy.ndarray of int8
        Codes into :data:`DIRECTIONS` (with ``vertical``) or
        :data:`DIRECTIONS_2D` (without).
    """
    comps = [np.asarray(radial), np.asarray(lateral)]
    if vertical is not None:
        comps.append(np.asarray(vertical))
    comps = list(np.broadcast_arrays(*comps))
    for c in comps:
        if c.size and not np.isin(c, (-1, 0, 1)).all():
            raise InputError("direction components must be -1, 0 or +1")
    code = np.zeros(comps[0].shape, dtype=np.int64)
    for c in comps:
        code = 3 * code + _digit(c.astype(np.int64))
    return code.astype(np.int8)


def decode_direction(
    codes: ArrayLike, ndim: int = 3
) -> tuple[NDArray[np.int8], NDArray[np.int8], NDArray[np.int8]]:
    """Signed components of direction codes (inverse of :func:`encode_direction`).

    Parameters
    ----------
    codes : array_like of int
        Codes into :data:`DIRECTIONS` (``ndim=3``) or :data:`DIRECTIONS_2D`
        (``ndim=2``).
    ndim : {2, 3}
        Vocabulary of the codes.

    Returns
    -------
    radial, lateral, vertical : numpy.ndarray of int8
        Each -1, 0 or +1; ``vertical`` is all 0 for ``ndim=2``.
    """
    vocab = direction_vocabulary(ndim)
    c = np.asarray(codes, dtype=np.int64)
    if c.size and ((c < 0) | (c >= len(vocab))).any():
        raise InputError(f"direction codes must lie in [0, {len(vocab) - 1}]")
    trits = np.array(_TRITS, dtype=np.int8)
    if ndim == 2:
        return trits[c // 3], trits[c % 3], np.zeros(c.shape, dtype=np.int8)
    return trits[c // 9], trits[(c // 3) % 3], trits[c % 3]


def class_names(codes: ArrayLike, vocabulary: Sequence[str], missing: str = "") -> NDArray:
    """Names of integer class codes; :data:`MISSING` (or any negative code) gives ``missing``.

    Parameters
    ----------
    codes : array_like of int
        Codes into ``vocabulary``.
    vocabulary : sequence of str
        Class names indexed by code.
    missing : str
        Name of a missing code.

    Returns
    -------
    numpy.ndarray of str
        Same shape as ``codes``.
    """
    c = np.asarray(codes, dtype=np.int64)
    table = np.array([*vocabulary, missing], dtype=object)
    return table[np.where(c < 0, len(vocabulary), c)].astype(str)


# -- reference origin and resampling --------------------------------------------


def _valid_rows(positions: NDArray[np.float64]) -> NDArray[np.bool_]:
    return np.all(np.isfinite(positions), axis=-1)


def path_centroid(positions: ArrayLike) -> NDArray[np.float64]:
    """Centroid of a polyline weighted by arc length (independent of the sampling rate).

    Parameters
    ----------
    positions : array_like, shape (n, ndim)
        Path; rows with NaN are skipped.

    Returns
    -------
    numpy.ndarray, shape (ndim,)
        Mean of the segment midpoints weighted by segment length; the plain mean
        of the points for a path of zero length.
    """
    p = _as_path(positions)
    p = p[_valid_rows(p)]
    if p.shape[0] == 0:
        raise InputError("path has no finite sample", field="position")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    total = seg.sum()
    if total == 0.0:
        return p.mean(axis=0)
    mid = 0.5 * (p[1:] + p[:-1])
    return (seg[:, None] * mid).sum(axis=0) / total


def resolve_origin(origin: OriginSpec, positions: ArrayLike) -> NDArray[np.float64]:
    """The reference origin of the direction classes of a path.

    Parameters
    ----------
    origin : {"tracker", "start", "end", "centroid"} or array_like
        ``"tracker"``: the tracker frame's origin (the emitter), all zeros;
        ``"start"`` / ``"end"``: the first / last finite sample of the path;
        ``"centroid"``: :func:`path_centroid`; or a point of shape ``(ndim,)``.
    positions : array_like, shape (n, ndim)
        The path.

    Returns
    -------
    numpy.ndarray, shape (ndim,)
    """
    p = _as_path(positions)
    ndim = p.shape[-1]
    if isinstance(origin, str):
        if origin == "tracker":
            return np.zeros(ndim)
        if origin == "centroid":
            return path_centroid(p)
        if origin in ("start", "end"):
            valid = p[_valid_rows(p)]
            if valid.shape[0] == 0:
                raise InputError("path has no finite sample", field="position")
            return valid[0].copy() if origin == "start" else valid[-1].copy()
        raise InputError(f"unknown origin {origin!r}; use one of {ORIGINS} or a point")
    o = np.asarray(origin, dtype=float)
    if o.shape != (ndim,):
        raise InputError(f"origin must have shape ({ndim},), got {o.shape}", field="origin")
    return o


def _as_path(positions: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise InputError(f"positions must have shape (n, 2) or (n, 3), got {p.shape}")
    return p


def resample_arclength(
    positions: ArrayLike,
    step: float | None = None,
    *,
    fraction: float | None = None,
    n_steps: int | None = None,
    time: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points of a path at a fixed arc-length step.

    The path is the polyline through the finite samples (rows with NaN are
    skipped). Points lie at arc lengths ``0, step, 2 step, ...`` up to the total
    length ``L``; the remainder shorter than a step is dropped.

    Parameters
    ----------
    positions : array_like, shape (n, ndim)
        Samples of the path, ``ndim`` 2 or 3.
    step : float, optional
        Step in the units of ``positions`` (e.g. :data:`DEFAULT_STEP_IN`).
    fraction : float, optional
        Scale-free step as a fraction of ``L`` (e.g. :data:`DEFAULT_STEP_FRACTION`).
    n_steps : int, optional
        Number of steps; the step is ``L / n_steps``.
    time : array_like, shape (n,), optional
        Sample times. Without it, times are fractional sample indices.

    Returns
    -------
    points : numpy.ndarray, shape (m, ndim)
        Resampled points; ``m - 1`` steps. ``m`` is 1 for a path shorter than a
        step and 0 for a path without a finite sample.
    time_at_points : numpy.ndarray, shape (m,)
        Time at which the path reaches each point (linear interpolation; the
        first arrival when the path pauses there).

    Notes
    -----
    Exactly one of ``step``, ``fraction`` and ``n_steps`` is given.
    """
    points, time_at_points, _ = _resample(positions, step, fraction, n_steps, time)
    return points, time_at_points


#: samples closer than this multiple of the noise level to the last kept one are skipped
#: (whatever the arc-length step: noise larger than a step would otherwise turn its steps
#: and lengthen the path, and so add steps that are noise)
THIN_NOISE_MULTIPLE = 4.0
#: fewer samples than this give no noise estimate (the median of a handful of second
#: differences is the motion itself, not the noise)
NOISE_MIN_SAMPLES = 10


def noise_sd(positions: ArrayLike) -> NDArray[np.float64]:
    """Per-axis robust sd of the sensor noise of a path (point, axis): (axis,).

    The median absolute deviation of the sample-to-sample second differences,
    as a standard deviation of white noise per sample (a second difference of
    white noise has sd ``sqrt(6) sigma``).

    A path of fewer than :data:`NOISE_MIN_SAMPLES` finite samples has no robust
    estimate; its noise sd is 0.
    """
    p = np.asarray(positions, dtype=float)
    p = p[np.all(np.isfinite(p), axis=-1)]
    if p.shape[0] < NOISE_MIN_SAMPLES:
        return np.zeros(p.shape[-1])
    d2 = np.diff(p, n=2, axis=0)
    med = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return np.asarray(1.4826 * med / np.sqrt(6.0), dtype=float)


#: medians of the chi-square distribution with 1, 2 and 3 degrees of freedom
_CHI2_MEDIAN = {1: 0.454936423119572, 2: 1.386294361119891, 3: 2.365973884375338}


def noise_level(positions: ArrayLike) -> float:
    """The sensor noise of a path (point, axis) combined over the axes: one number.

    The standard deviation of white noise per sample, summed in square over the
    axes (the norm of :func:`noise_sd` for noise alike on every axis), from the
    median length of the second differences about their mean. Lengths do not
    change when the path is turned, so neither does the noise level, nor anything
    that thins a path by it. A path of fewer than :data:`NOISE_MIN_SAMPLES` finite
    samples has noise level 0.
    """
    p = np.asarray(positions, dtype=float)
    p = p[np.all(np.isfinite(p), axis=-1)]
    if p.shape[0] < NOISE_MIN_SAMPLES:
        return 0.0
    d = p.shape[-1]
    d2 = np.diff(p, n=2, axis=0)
    r = np.linalg.norm(d2 - d2.mean(axis=0), axis=-1)
    # |d2| of white noise is sqrt(6) sigma times a chi variable with d degrees of freedom
    chi_median = np.sqrt(_CHI2_MEDIAN.get(d, d * (1.0 - 2.0 / (9.0 * d)) ** 3))
    return float(np.sqrt(d) * np.median(r) / (np.sqrt(6.0) * chi_median))


def thin_path(positions: ArrayLike, spacing: float) -> NDArray[np.intp]:
    """Indices of the samples of a path kept at a minimum ``spacing`` (first and last kept).

    Walking along the path, a sample is kept when it lies at least ``spacing``
    from the last kept one. Noise smaller than ``spacing`` then neither lengthens
    the path nor turns its steps, whatever the sampling rate.
    """
    p = np.asarray(positions, dtype=float)
    n = p.shape[0]
    if n <= 2 or not spacing > 0:
        return np.arange(n)
    d2 = float(spacing) * float(spacing)
    # a sample that follows a kept one by at least the spacing is kept, and so on along a
    # run of such steps: runs are taken whole, and only the rest is walked
    big = np.sum((p[1:] - p[:-1]) ** 2, axis=-1) >= d2  # (n - 1,) step into sample i + 1
    small = np.flatnonzero(~big) + 1  # samples reached by a step shorter than the spacing
    # the walk in plain floats, not NumPy calls on 2- or 3-vectors (about ten times faster)
    rows: list[list[float]] | None = None
    keep = [0]
    last_i = 0
    i = 1
    while i < n - 1:
        if last_i == i - 1 and big[i - 1]:
            j = small[np.searchsorted(small, i)] if small.size and small[-1] >= i else n - 1
            j = min(int(j), n - 1)
            keep.extend(range(i, j))
            last_i, i = j - 1, j
            continue
        if rows is None:
            rows = p.reshape(n, -1).tolist()
        acc = 0.0
        for a, b in zip(rows[i], rows[last_i], strict=True):
            acc += (a - b) * (a - b)
        if acc >= d2:
            keep.append(i)
            last_i = i
        i += 1
    keep.append(n - 1)
    return np.asarray(keep, dtype=np.intp)


#: positions are averaged over this many seconds either side of each sample where the
#: path, not the sensor's noise, is wanted (:func:`local_mean_path`)
SMOOTH_S = 0.05
#: ... and over at most this share of the path's duration (a short path keeps its shape)
SMOOTH_SHARE = 0.05


def local_mean_path(
    times: ArrayLike, positions: ArrayLike, half_width: float | None = None
) -> tuple[NDArray[np.float64], float]:
    """Each sample of a path replaced by the mean of the samples within ``half_width`` of it.

    Parameters
    ----------
    times : array_like, (time,)
        Sample times, seconds, increasing.
    positions : array_like, (time, axis)
        The path, without missing values.
    half_width : float, optional
        Seconds either side (default :data:`SMOOTH_S`, at most :data:`SMOOTH_SHARE`
        of the path's duration).

    Returns
    -------
    (ndarray (time, axis), float)
        The means and their noise level: the path's (:func:`noise_level`) over the
        square root of the median number of samples averaged.
    """
    t = np.asarray(times, dtype=float)
    p = np.asarray(positions, dtype=float)
    if half_width is None:
        half_width = min(SMOOTH_S, SMOOTH_SHARE * float(t[-1] - t[0])) if t.size else 0.0
    c = np.concatenate([np.zeros((1, p.shape[1])), np.cumsum(p, axis=0)])
    lo = np.searchsorted(t, t - half_width, side="left")
    hi = np.searchsorted(t, t + half_width, side="right")
    k = (hi - lo).astype(float)
    per_window = float(np.median(k)) if k.size else 1.0
    return (c[hi] - c[lo]) / k[:, None], noise_level(p) / np.sqrt(per_window)


def path_length(positions: ArrayLike, times: ArrayLike | None = None) -> NDArray[np.float64]:
    """Length of a path (time, axis) from its first sample to each sample: (time,).

    Sensor noise does not lengthen it: with ``times``, the path is first averaged
    locally (:func:`local_mean_path`, its default width); then its samples are
    thinned to :data:`THIN_NOISE_MULTIPLE` times the noise level left
    (:func:`thin_path`, :func:`noise_level`), as the direction steps are. A clean
    path keeps its samples but where its own curvature varies faster than a few
    of its steps. A sample the thinning skips gets the length
    interpolated between its kept neighbours by sample index. Rows with a
    missing value must have been filled first.
    """
    p = _as_path(positions)
    n = p.shape[0]
    if n < 2:
        return np.zeros(n)
    if times is None:
        sigma = noise_level(p)
    else:
        p, sigma = local_mean_path(times, p)
    keep = thin_path(p, THIN_NOISE_MULTIPLE * sigma)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[keep], axis=0), axis=1))])
    return np.interp(np.arange(n, dtype=float), keep.astype(float), s)


def code_index(codes: ArrayLike, values: ArrayLike) -> NDArray[np.int64]:
    """Position of each of ``codes`` among a vocabulary's codes ``values``; -1 outside it."""
    v = np.asarray(values, dtype=np.int64)
    c = np.asarray(codes, dtype=np.int64)
    order = np.argsort(v)
    pos = np.clip(np.searchsorted(v[order], c), 0, len(v) - 1)
    return np.where(v[order][pos] == c, order[pos], -1)


def count_classes(
    phase: ArrayLike, cls: ArrayLike, n_phases: int, n_classes: int
) -> NDArray[np.int64]:
    """Steps per (phase, class) from each step's phase and class index: (phase, class).

    A step whose phase or class is missing (negative) is not counted.
    """
    p = np.asarray(phase, dtype=np.int64)
    c = np.asarray(cls, dtype=np.int64)
    ok = (c >= 0) & (p >= 0)
    counts = np.zeros((int(n_phases), int(n_classes)), dtype=np.int64)
    np.add.at(counts, (p[ok], c[ok]), 1)
    return counts


def nearest_sample(times: ArrayLike, at: ArrayLike) -> NDArray[np.intp]:
    """Index of the sample of ``times`` (sorted, non-empty) nearest to each of ``at``.

    A tie goes to the earlier sample.
    """
    t = np.asarray(times, dtype=float)
    tq = np.asarray(at, dtype=float)
    if t.size == 1:
        return np.zeros(tq.shape, dtype=np.intp)
    right = np.clip(np.searchsorted(t, tq), 1, max(t.size - 1, 1))
    left = right - 1
    return np.where(np.abs(tq - t[left]) <= np.abs(t[right] - tq), left, right)


def _resample(
    positions: ArrayLike,
    step: float | None,
    fraction: float | None,
    n_steps: int | None,
    time: ArrayLike | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    p = _as_path(positions)
    t = np.arange(p.shape[0], dtype=float) if time is None else np.asarray(time, dtype=float)
    if t.shape != (p.shape[0],):
        raise InputError(f"time has shape {t.shape}, positions {p.shape}", field="time")
    given = [x is not None for x in (step, fraction, n_steps)]
    if sum(given) != 1:
        raise InputError("give exactly one of step, fraction and n_steps")
    keep = _valid_rows(p) & np.isfinite(t)
    p, t = p[keep], t[keep]
    if p.shape[0] == 0:
        return np.empty((0, p.shape[1])), np.empty(0), float(step or 0.0)
    # the noise of the sensor's samples, repeated ones included: whether a sample repeats
    # its predecessor can depend on rounding, and so on where the path lies
    sigma = noise_level(p)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    moving = np.concatenate([[True], seg > 0])
    p, t = p[moving], t[moving]
    s = np.concatenate([[0.0], np.cumsum(seg[seg > 0])])
    total = s[-1]
    if step is not None:
        if not step > 0:
            raise InputError(f"step must be positive, got {step}", field="step")
        h = float(step)
    elif fraction is not None:
        if not 0 < fraction <= 1:
            raise InputError(f"fraction must lie in (0, 1], got {fraction}", field="fraction")
        h = fraction * total
    else:
        if n_steps is None or int(n_steps) < 1:
            raise InputError(f"n_steps must be a positive integer, got {n_steps}")
        h = total / int(n_steps)
    if total == 0.0 or h == 0.0:
        return p[:1].copy(), t[:1].copy(), h
    # sensor noise on a slow, densely sampled stretch would add length and turn the steps:
    # the arc length is that of the samples thinned to a few times the noise level; clean
    # samples are all kept
    keep = thin_path(p, THIN_NOISE_MULTIPLE * sigma)
    p, t = p[keep], t[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    total = s[-1]
    m = int(np.floor(total / h + 1e-9))
    targets = np.minimum(np.arange(m + 1) * h, total)
    points = np.column_stack([np.interp(targets, s, p[:, k]) for k in range(p.shape[1])])
    return points, np.interp(targets, s, t), h


# -- direction classes ------------------------------------------------------------


def step_components(
    points: ArrayLike, origin: ArrayLike | None = None, system: System = "cylindrical"
) -> NDArray[np.float64]:
    """Signed length components (radial, lateral[, vertical]) of successive steps.

    Parameters
    ----------
    points : array_like, shape (..., n, ndim)
        Points of a path (usually resampled by :func:`resample_arclength`).
    origin : array_like, shape (..., ndim), optional
        Reference origin (zeros when omitted); broadcast against the leading axes.
    system : {"cylindrical", "spherical"}
        See the module docstring.

    Returns
    -------
    numpy.ndarray, shape (..., n - 1, ndim)
        Last axis: radial, lateral and (3-D only) vertical, in length units.
    """
    _check_system(system)
    p = np.asarray(points, dtype=float)
    if p.ndim < 2 or p.shape[-1] not in (2, 3):
        raise InputError(f"points must have shape (..., n, 2 or 3), got {p.shape}")
    o = np.zeros(p.shape[-1]) if origin is None else np.asarray(origin, dtype=float)
    rel = p - o[..., None, :]
    rho = np.hypot(rel[..., 0], rel[..., 1])
    d = np.diff(rel, axis=-2)  # step vectors
    m = 0.5 * (rel[..., 1:, :] + rel[..., :-1, :])  # step midpoints
    rho_m = np.hypot(m[..., 0], m[..., 1])
    on_axis = ~(rho_m > 0)
    safe_rho = np.where(on_axis, 1.0, rho_m)
    # component along the azimuthal unit vector (-m_y, m_x) / rho_m at the midpoint
    lateral = np.where(on_axis, 0.0, (m[..., 0] * d[..., 1] - m[..., 1] * d[..., 0]) / safe_rho)
    if p.shape[-1] == 2:
        return np.stack([np.diff(rho, axis=-1), lateral], axis=-1)
    if system == "cylindrical":
        radial = np.diff(rho, axis=-1)
        vertical = d[..., 2]
    else:
        radial = np.diff(np.linalg.norm(rel, axis=-1), axis=-1)
        # component along the elevation unit vector (z - sin(phi) m_hat) / cos(phi)
        m2 = np.sum(m * m, axis=-1)
        dm = np.sum(d * m, axis=-1)
        norm_m = np.sqrt(m2)
        vertical = np.where(
            on_axis,
            0.0,
            (m2 * d[..., 2] - m[..., 2] * dm) / (np.where(on_axis, 1.0, norm_m) * safe_rho),
        )
    return np.stack([radial, lateral, vertical], axis=-1)


def classify_components(components: ArrayLike, dead_zone: float) -> NDArray[np.int8]:
    """Direction codes from step components with a dead zone.

    Parameters
    ----------
    components : array_like, shape (..., 2 or 3)
        Output of :func:`step_components`.
    dead_zone : float
        A component with ``|c| <= dead_zone`` counts as 0.

    Returns
    -------
    numpy.ndarray of int8, shape (...)
        Codes into :func:`direction_vocabulary` (``ndim`` = last axis length);
        :data:`MISSING` where a component is NaN.
    """
    c = np.asarray(components, dtype=float)
    if dead_zone < 0:
        raise InputError(f"dead zone must be >= 0, got {dead_zone}", field="dead_zone")
    bad = ~np.all(np.isfinite(c), axis=-1)
    sign = np.where(np.abs(c) <= dead_zone, 0, np.sign(np.nan_to_num(c))).astype(np.int64)
    vertical = sign[..., 2] if c.shape[-1] == 3 else None
    code = encode_direction(sign[..., 0], sign[..., 1], vertical)
    return np.where(bad, np.int8(MISSING), code).astype(np.int8)


def classify_steps(
    points: ArrayLike,
    origin: ArrayLike | None = None,
    system: System = "cylindrical",
    *,
    dead_zone: float,
) -> NDArray[np.int8]:
    """Direction codes of the steps between successive points.

    Parameters
    ----------
    points : array_like, shape (..., n, ndim)
        Points of a path.
    origin : array_like, shape (..., ndim), optional
        Reference origin (zeros when omitted).
    system : {"cylindrical", "spherical"}
        Coordinate system.
    dead_zone : float
        Components of at most this length count as 0.

    Returns
    -------
    numpy.ndarray of int8, shape (..., n - 1)
        Codes into :func:`direction_vocabulary`.
    """
    return classify_components(step_components(points, origin, system), dead_zone)


class PathDirections(NamedTuple):
    """Direction classes of a resampled path (see :func:`path_directions`)."""

    codes: NDArray[np.int8]  #: (m - 1,) direction code of each step
    points: NDArray[np.float64]  #: (m, ndim) resampled points
    time: NDArray[np.float64]  #: (m,) time at which the path reaches each point
    step: float  #: arc-length step used, in length units
    dead_zone: float  #: dead zone used, in length units
    origin: NDArray[np.float64]  #: (ndim,) reference origin used


def path_directions(
    positions: ArrayLike,
    *,
    system: System = "cylindrical",
    step: float | None = None,
    fraction: float | None = None,
    n_steps: int | None = None,
    origin: OriginSpec = "end",
    dead_zone: float | None = None,
    time: ArrayLike | None = None,
) -> PathDirections:
    """Resample a path at a fixed arc-length step and classify its steps.

    Parameters
    ----------
    positions : array_like, shape (n, ndim)
        Samples of the path.
    system : {"cylindrical", "spherical"}
        Coordinate system.
    step, fraction, n_steps : optional
        Arc-length step, see :func:`resample_arclength`; ``fraction`` defaults
        to :data:`DEFAULT_STEP_FRACTION` when none is given.
    origin : {"tracker", "start", "end", "centroid"} or array_like
        See :func:`resolve_origin`; resolved on the original samples.
    dead_zone : float, optional
        In length units; default :data:`DEAD_ZONE_FRACTION` times the step.
    time : array_like, shape (n,), optional
        Sample times.

    Returns
    -------
    PathDirections
        Step ``k`` goes from ``points[k]`` to ``points[k + 1]`` and has class
        ``codes[k]``.
    """
    p = _as_path(positions)
    if step is None and fraction is None and n_steps is None:
        fraction = DEFAULT_STEP_FRACTION
    points, tp, h = _resample(p, step, fraction, n_steps, time)
    if dead_zone is None:
        dead_zone = DEAD_ZONE_FRACTION * h
    if points.shape[0] == 0:
        return PathDirections(
            np.empty(0, dtype=np.int8), points, tp, h, dead_zone, np.full(p.shape[1], np.nan)
        )
    o = resolve_origin(origin, p)
    codes = classify_steps(points, o, system, dead_zone=dead_zone)
    return PathDirections(codes, points, tp, h, float(dead_zone), o)


# -- hand orientation -------------------------------------------------------------


def hand_normal(
    index: ArrayLike, middle: ArrayLike, ring: ArrayLike, *, collinear_tol: float = 1e-3
) -> NDArray[np.float64]:
    """Unit normal of the plane through three fingertips.

    Parameters
    ----------
    index, middle, ring : array_like, shape (..., 3)
        Fingertip positions; broadcast together.
    collinear_tol : float
        The fingertips count as collinear when twice the area of their triangle is
        at most this times the square of its longest side (a value independent
        of the order of the fingertips; for two equal sides it is the sine of
        the angle between them).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        ``(middle - index) x (ring - index)`` normalised; NaN where the fingertips
        are collinear, coincide or are missing.
    """
    i, m, r = (np.asarray(a, dtype=float) for a in (index, middle, ring))
    a = m - i
    b = r - i
    n = np.cross(a, b)
    norm = np.linalg.norm(n, axis=-1)
    scale = np.maximum(
        np.maximum(np.sum(a * a, axis=-1), np.sum(b * b, axis=-1)), np.sum((r - m) ** 2, axis=-1)
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(norm) & (scale > 0) & (norm > collinear_tol * scale)
        out = n / np.where(ok, norm, 1.0)[..., None]
    return np.where(ok[..., None], out, np.nan)


def orientation_codes(
    index: ArrayLike,
    middle: ArrayLike,
    ring: ArrayLike,
    *,
    top_deg: float = 30.0,
    side_deg: float = 60.0,
    vertical: ArrayLike = (0.0, 0.0, 1.0),
    collinear_tol: float = 1e-3,
) -> NDArray[np.int8]:
    """Hand-orientation codes from the index, middle and ring fingertips.

    Parameters
    ----------
    index, middle, ring : array_like, shape (..., 3)
        Fingertip positions in the tracker frame.
    top_deg, side_deg : float
        Angles between the hand normal and ``vertical``: at most ``top_deg`` is
        "top", at least ``side_deg`` is "side", in between "intermediate"
        (``0 <= top_deg <= side_deg <= 90``). The sign of the normal is ignored.
    vertical : array_like, shape (3,)
        The tracker's z axis.
    collinear_tol : float
        See :func:`hand_normal`.

    Returns
    -------
    numpy.ndarray of int8, shape (...)
        Codes into :data:`ORIENTATIONS`; :data:`MISSING` for degenerate planes.
    """
    if not 0.0 <= top_deg <= side_deg <= 90.0:
        raise InputError(
            f"need 0 <= top_deg <= side_deg <= 90, got {top_deg} and {side_deg}", field="top_deg"
        )
    v = np.asarray(vertical, dtype=float)
    v = v / np.linalg.norm(v)
    n = hand_normal(index, middle, ring, collinear_tol=collinear_tol)
    c = np.abs(n @ v)
    cos_top = np.cos(np.deg2rad(top_deg))
    cos_side = np.cos(np.deg2rad(side_deg))
    code = np.full(c.shape, 1, dtype=np.int8)
    with np.errstate(invalid="ignore"):
        code[c >= cos_top] = 0
        code[(c <= cos_side) & (c < cos_top)] = 2
    code[~np.isfinite(c)] = MISSING
    return code
