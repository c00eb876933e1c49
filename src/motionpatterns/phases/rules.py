"""NumPy core of the phase segmentation: sensor predicates, event detection, constrained fit.

All arrays have **time as the first axis**, as in the trial Datasets: a total
force is ``(n,)``, an object position ``(n, 3)`` with columns x, y, z. Times
are seconds, positions inches, forces newtons. Nothing here knows about
xarray; :mod:`motionpatterns.phases.segment` is the xarray layer.

Boundaries are sample indices: a segmentation of ``n`` samples into ``m``
phases is an integer array ``b`` of length ``m + 1`` with ``b[0] = 0``,
``b[m] = n`` and ``b`` non-decreasing; phase ``j`` holds samples
``b[j] <= i < b[j + 1]`` (it is empty when ``b[j] == b[j + 1]``).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from motionpatterns.errors import InputError
from motionpatterns.features.core import path_length
from motionpatterns.phases.grammar import PREDICATES, PhaseGrammar

#: thresholds and windows of the segmentation, with their defaults
DEFAULT_CONFIG: dict[str, float] = {
    # smoothing window of the detection signals, seconds (Savitzky-Golay, order 2)
    "smoothing_s": 0.05,
    # smoothing window of the object velocity, seconds
    "velocity_smoothing_s": 0.1,
    # running-median window applied to the object tracker first (removes spikes), s
    "median_s": 0.05,
    # total tactile force above which the hand touches the object, N
    "force_on_N": 0.3,
    # total tactile force below which the hand has let go, N
    "force_off_N": 0.3,
    # total force a tactile system may report as zero (regions below ~0.05 N each), N
    "force_floor_N": 0.15,
    # object displacement from its rest position that counts as moving, inches
    "object_move_in": 0.1,
    # object speed below which the object is static, inches/s
    "object_speed_in_s": 0.5,
    # vertical velocity below which a rise is over, inches/s
    "rise_speed_in_s": 0.5,
    # smallest vertical rise that counts as a lift, inches
    "min_rise_in": 0.2,
    # half-width of the window searched when refining an event to its onset, s
    "refine_window_s": 0.4,
    # shortest duration of a required phase, s (at least one sample)
    "min_phase_s": 0.0,
    # smoothing window of the kinematic fallback, seconds
    "kinematic_smoothing_s": 0.1,
    # speed minima less prominent than this fraction of the peak speed are ignored
    "min_prominence": 0.02,
}


def make_config(config: Mapping[str, float] | None = None) -> dict[str, float]:
    """:data:`DEFAULT_CONFIG` updated with ``config``.

    Raises
    ------
    InputError
        For an unknown key or a value that is not a finite number >= 0.
    """
    out = dict(DEFAULT_CONFIG)
    for k, v in (config or {}).items():
        if k not in DEFAULT_CONFIG:
            raise InputError(f"unknown setting; known: {sorted(DEFAULT_CONFIG)}", field=k)
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise InputError(f"must be a number, got {v!r}", field=k) from None
        if not np.isfinite(f) or f < 0:
            raise InputError(f"must be a finite number >= 0, got {v!r}", field=k)
        out[k] = f
    return out


# -- signal preparation --------------------------------------------------------------
def fill_nan(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear interpolation over NaN samples along axis 0 (all-NaN columns become 0)."""
    x = np.array(x, dtype=float, copy=True)
    flat = x.reshape(x.shape[0], -1)
    for c in range(flat.shape[1]):
        col = flat[:, c]
        bad = ~np.isfinite(col)
        if bad.all():
            col[:] = 0.0
        elif bad.any():
            col[bad] = np.interp(t[bad], t[~bad], col[~bad])
    return flat.reshape(x.shape)


def _window(seconds: float, dt: float, n: int) -> int:
    w = round(seconds / dt) if dt > 0 else 1
    w = max(w, 3) | 1
    if w > n:
        w = n if n % 2 else n - 1
    return w


def _savgol_weights(
    window: int, order: int, deriv: int, delta: float, at: np.ndarray
) -> np.ndarray:
    """Weights (len(at), window) giving, from ``window`` samples at ``0 .. window - 1``, the
    ``deriv``-th derivative at ``at`` of their least-squares polynomial of degree ``order``."""
    pos = np.arange(window, dtype=float)
    powers = np.arange(order + 1)
    fit = np.linalg.pinv(pos[:, None] ** powers)  # (order + 1, window)
    falling = np.array(
        [np.prod(np.arange(p - deriv + 1, p + 1)) if p >= deriv else 0 for p in powers]
    )
    at_powers = np.asarray(at, dtype=float)[:, None] ** np.maximum(powers - deriv, 0)
    return (falling * at_powers) @ fit / delta**deriv


def savgol(
    x: np.ndarray, window: int, order: int, deriv: int = 0, delta: float = 1.0
) -> np.ndarray:
    """Savitzky-Golay filter along axis 0 of ``x`` with an odd ``window`` of at most ``len(x)``.

    Equal (to rounding, tested) to ``scipy.signal.savgol_filter(x, window, order, deriv,
    delta, axis=0, mode="interp")``: each interior sample is the value (or derivative) at
    the centre of the polynomial fitted to the window around it, and the first and last
    ``window // 2`` samples are read off the polynomial fitted to the first and last
    window. In NumPy, because importing ``scipy.signal`` takes over a second, most of the
    start-up of a command that reads one trial.
    """
    x = np.asarray(x, dtype=float)
    half = window // 2
    if window % 2 == 0 or window > x.shape[0]:
        raise ValueError(f"window {window} must be odd and at most {x.shape[0]}")
    # one row per position in the window: the first half for the first samples, the centre
    # for every interior one, the last half for the last samples
    weights = _savgol_weights(window, order, deriv, delta, np.arange(window))
    inner = np.lib.stride_tricks.sliding_window_view(x, window, axis=0) @ weights[half]
    first = np.tensordot(weights[:half], x[:window], axes=1)
    last = np.tensordot(weights[half + 1 :], x[-window:], axes=1)
    return np.concatenate([first, inner, last], axis=0)


def smooth(x: np.ndarray, dt: float, seconds: float, deriv: int = 0) -> np.ndarray:
    """Savitzky-Golay smoothing (order 2) along axis 0, or its ``deriv``-th derivative."""
    n = x.shape[0]
    w = _window(seconds, dt, n)
    if w < 3:
        if deriv == 0:
            return np.array(x, dtype=float)
        return np.gradient(x, dt, axis=0) if n > 1 else np.zeros_like(x, dtype=float)
    return savgol(x, w, 2, deriv=deriv, delta=dt)


@dataclass
class Signals:
    """Detection signals of one trial (time first).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times, seconds.
    force : ndarray, shape (n,), optional
        Total tactile force, N.
    object_position : ndarray, shape (n, 3), optional
        Object position (x, y, z), inches.
    smoothing_s : float
        Smoothing window of the derived signals.
    velocity_smoothing_s : float
        Smoothing window of the object velocity.
    median_s : float
        Running-median window applied to the object position first.
    """

    t: np.ndarray
    force: np.ndarray | None = None
    object_position: np.ndarray | None = None
    smoothing_s: float = DEFAULT_CONFIG["smoothing_s"]
    velocity_smoothing_s: float = DEFAULT_CONFIG["velocity_smoothing_s"]
    median_s: float = DEFAULT_CONFIG["median_s"]
    dt: float = field(init=False)
    force_smooth: np.ndarray | None = field(init=False, default=None)
    object_smooth: np.ndarray | None = field(init=False, default=None)
    object_velocity: np.ndarray | None = field(init=False, default=None)
    object_speed: np.ndarray | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        n = self.t.size
        self.dt = float(np.median(np.diff(self.t))) if n > 1 else 1.0
        if self.force is not None:
            f = np.asarray(self.force, dtype=float)
            if f.shape != (n,):
                raise InputError(
                    f"total force must have shape ({n},), got {f.shape}", field="force"
                )
            self.force = fill_nan(self.t, f)
            self.force_smooth = smooth(self.force, self.dt, self.smoothing_s)
        if self.object_position is not None:
            p = np.asarray(self.object_position, dtype=float)
            if p.ndim != 2 or p.shape[0] != n or p.shape[1] != 3:
                raise InputError(
                    f"object position must have shape ({n}, 3), got {p.shape}",
                    field="object_position",
                )
            p = fill_nan(self.t, p)
            wm = round(self.median_s / self.dt) | 1 if self.dt > 0 else 1
            if 3 <= wm <= n:
                from scipy.ndimage import median_filter  # 0.2 s to import: only here

                p = median_filter(p, size=(wm, 1), mode="nearest")
            self.object_position = p
            self.object_smooth = smooth(p, self.dt, self.smoothing_s)
            self.object_velocity = smooth(p, self.dt, self.velocity_smoothing_s, 1)
            self.object_speed = np.linalg.norm(self.object_velocity, axis=1)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    def has(self, predicate: str) -> bool:
        """Whether the signals a predicate needs are present."""
        needs = PREDICATES[predicate].variables
        ok = True
        for v in needs:
            if v == "tactile_force":
                ok &= self.force is not None
            elif v == "object_position":
                ok &= self.object_position is not None
        return ok


# -- onset refinement -------------------------------------------------------------------
#: shapes of the rise tried by :func:`refine_onset`: powers of ``(t - t_k)`` fitted
#: jointly; ``(3, 4)`` is the start of a minimum-jerk profile
ONSET_SHAPES: tuple[tuple[int, ...], ...] = ((1,), (2,), (3,), (3, 4))


def refine_onset(
    t: np.ndarray,
    y: np.ndarray,
    i0: int,
    i1: int,
    *,
    backward: bool = False,
    base: float | None = None,
    shapes: Sequence[Sequence[int]] = ONSET_SHAPES,
    censor: float | None = None,
) -> int:
    """Change point of a rest-then-rise signal, by a least-squares hinge fit.

    The model is ``y = c`` before the change point ``t_k`` and
    ``y = c + sum_p a_p (t - t_k)^p`` after it, for each candidate ``k`` and
    each shape (set of powers ``p``); the pair with the smallest BIC wins. With
    ``backward`` time runs the other way (a fall onto a rest level at
    ``t_k``). ``c`` is fitted unless ``base`` is given.

    Parameters
    ----------
    t, y : ndarray, shape (n,)
        Times and signal.
    i0, i1 : int
        Fit window ``[i0, i1)``; for an onset it starts in the rest and ends in
        the rise, for a backward fit it starts in the fall and ends in the rest.
    backward : bool
        Fit a fall onto a rest level instead of a rise from it.
    base : float, optional
        Known rest level.
    shapes : sequence of sequence of int
        Candidate shapes of the rise.
    censor : float, optional
        Readings at or below the rest level are censored: they only say the
        signal was below ``rest + censor`` (a sensor that reports small values
        as zero). Fitted by a few Tobit-style iterations.

    Returns
    -------
    int
        ``k``: the first sample of the rise (onset) or of the rest (backward).
    """
    tw = np.asarray(t[i0:i1], dtype=float)
    yw = np.asarray(y[i0:i1], dtype=float)
    m = tw.size
    if m < 4:
        return i0 if not backward else i1
    if backward:
        tw = -tw[::-1]
        yw = yw[::-1]
    scale = max(tw[-1] - tw[0], 1e-12)
    # x[k, j] = (t_j - t_k)_+ / scale, candidates k = 1 .. m-2
    ks = np.arange(1, m - 1)
    x = np.clip(tw[None, :] - tw[ks, None], 0.0, None) / scale
    if base is None:
        yc = yw
    else:
        yc = yw - base
    best_bic, best_k = np.inf, int(ks[0])
    for shape in shapes:
        cols = [x**p for p in shape]
        if base is None:
            cols.append(np.ones_like(x))
        a_mat = np.stack(cols, axis=2)  # (K, m, q)
        g = np.einsum("kmi,kmj->kij", a_mat, a_mat)
        r = np.einsum("kmi,m->ki", a_mat, yc)
        q = a_mat.shape[2]
        g = g + 1e-12 * np.eye(q)[None]
        try:
            coef = np.linalg.solve(g, r[..., None])[..., 0]
        except np.linalg.LinAlgError:
            continue
        fit = np.einsum("kmi,ki->km", a_mat, coef)
        target = np.broadcast_to(yc, fit.shape)
        if censor is not None:
            low = yc <= 0
            for _ in range(3):
                target = np.where(low[None, :], np.clip(fit, 0.0, censor), yc[None, :])
                r = np.einsum("kmi,km->ki", a_mat, target)
                coef = np.linalg.solve(g, r[..., None])[..., 0]
                fit = np.einsum("kmi,ki->km", a_mat, coef)
            target = np.where(low[None, :], np.clip(fit, 0.0, censor), yc[None, :])
        # the rise must go up where it starts
        ok = coef[:, 0] >= 0
        sse = ((target - fit) ** 2).sum(axis=1)
        sse = np.where(ok, sse, np.inf)
        bic = m * np.log(np.maximum(sse, 1e-300) / m) + (q + 1) * np.log(m)
        j = int(np.argmin(bic))
        if bic[j] < best_bic:
            best_bic, best_k = float(bic[j]), int(ks[j])
    if backward:
        return i1 - best_k
    return i0 + best_k


# -- event predicates -------------------------------------------------------------------
def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def _last(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[-1]) if idx.size else None


def _w(sig: Signals, seconds: float) -> int:
    return max(3, round(seconds / sig.dt)) if sig.dt > 0 else 3


def force_onset(sig: Signals, lo: int, hi: int, cfg: Mapping[str, float]) -> int | None:
    """First contact in ``[lo, hi)``: see :data:`PREDICATES` ``force_onset``."""
    fs = sig.force_smooth
    assert fs is not None and sig.force is not None
    c = _first(fs[lo:hi] > cfg["force_on_N"])
    if c is None:
        return None
    c += lo
    w = _w(sig, cfg["refine_window_s"])
    i0 = max(lo, c - w)
    # extend past the crossing into the rise, up to three times the threshold
    up = _first(fs[c : min(hi, c + w)] > 3 * cfg["force_on_N"])
    i1 = min(hi, c + (up if up is not None else w // 2) + 1)
    pre = sig.force[lo:i0]
    base = float(np.median(pre)) if pre.size >= 5 else None
    k = refine_onset(sig.t, sig.force, i0, i1, base=base, censor=cfg["force_floor_N"])
    return min(max(k, lo), c)


def force_offset(sig: Signals, lo: int, hi: int, cfg: Mapping[str, float]) -> int | None:
    """Let-go in ``[lo, hi]``: see :data:`PREDICATES` ``force_offset``."""
    fs = sig.force_smooth
    assert fs is not None and sig.force is not None
    c = _last(fs[lo:hi] > cfg["force_off_N"])
    if c is None:
        return None
    c += lo
    w = _w(sig, cfg["refine_window_s"])
    i1 = min(hi, c + 1 + w)
    dn = _last(fs[max(lo, c - w) : c + 1] > 3 * cfg["force_off_N"])
    i0 = max(lo, (c - w + dn) if dn is not None and c - w >= lo else c - w // 2)
    i0 = max(lo, min(i0, c))
    post = sig.force[i1:hi]
    base = float(np.median(post)) if post.size >= 5 else None
    k = refine_onset(
        sig.t, sig.force, i0, i1, backward=True, base=base, censor=cfg["force_floor_N"]
    )
    return max(min(k, hi), c + 1)


def _projection(p: np.ndarray, rest: np.ndarray, far: np.ndarray) -> np.ndarray:
    d = far - rest
    nd = float(np.linalg.norm(d))
    if nd == 0:
        return np.linalg.norm(p - rest, axis=1)
    return (p - rest) @ (d / nd)


def motion_onset(sig: Signals, lo: int, hi: int, cfg: Mapping[str, float]) -> int | None:
    """Object leaves its rest position in ``[lo, hi)``."""
    ps, p = sig.object_smooth, sig.object_position
    assert ps is not None and p is not None
    if hi - lo < 3:
        return None
    rest = np.median(ps[lo : min(hi, lo + max(3, _w(sig, 0.1)))], axis=0)
    c = None
    for _ in range(2):
        d = np.linalg.norm(ps[lo:hi] - rest, axis=1)
        c = _first(d > cfg["object_move_in"])
        if c is None:
            return None
        c += lo
        if c - lo >= 3:
            rest = np.median(ps[lo:c], axis=0)
    assert c is not None
    w = _w(sig, cfg["refine_window_s"])
    i0 = max(lo, c - w)
    d = np.linalg.norm(ps[c:hi] - rest, axis=1)
    up = _first(d[:w] > 3 * cfg["object_move_in"])
    i1 = min(hi, c + (up if up is not None else w // 2) + 1)
    y = _projection(p, rest, ps[i1 - 1])
    return min(max(refine_onset(sig.t, y, i0, i1, base=0.0), lo), c)


def motion_end(sig: Signals, lo: int, hi: int, cfg: Mapping[str, float]) -> int | None:
    """Object static again from the returned index up to ``hi``."""
    ps, p = sig.object_smooth, sig.object_position
    assert ps is not None and p is not None
    if hi - lo < 3:
        return None
    rest = np.median(ps[max(lo, hi - max(3, _w(sig, 0.1))) : hi], axis=0)
    c = None
    for _ in range(2):
        d = np.linalg.norm(ps[lo:hi] - rest, axis=1)
        c = _last(d > cfg["object_move_in"])
        if c is None:
            return None
        c += lo
        if hi - c - 1 >= 3:
            rest = np.median(ps[c + 1 : hi], axis=0)
    assert c is not None
    w = _w(sig, cfg["refine_window_s"])
    i1 = min(hi, c + 1 + w)
    d = np.linalg.norm(ps[max(lo, c - w) : c + 1] - rest, axis=1)
    dn = _last(d > 3 * cfg["object_move_in"])
    i0 = max(lo, c - w + dn) if dn is not None and c - w >= lo else max(lo, c - w // 2)
    i0 = min(i0, c)
    y = _projection(p, rest, ps[i0])
    return max(min(refine_onset(sig.t, y, i0, i1, backward=True, base=0.0), hi), c + 1)


def rise_end(sig: Signals, lo: int, hi: int, cfg: Mapping[str, float]) -> int | None:
    """End of the vertical rise of the object in ``[lo, hi)``.

    The rise starts where the height exceeds its rest level at ``lo`` by
    ``min_rise_in`` and ends where the vertical velocity falls back below
    ``rise_speed_in_s``; the end is then refined to the first sample within
    the noise of the minimum of the object speed near that point (a held
    object comes to rest, or turns into the next primitive, at the top).
    """
    ps, v, sp = sig.object_smooth, sig.object_velocity, sig.object_speed
    assert ps is not None and v is not None and sp is not None
    if hi - lo < 3:
        return None
    w = _w(sig, cfg["refine_window_s"])
    z = ps[:, 2]
    z_rest = float(np.median(z[max(0, lo - w // 4) : lo + 1]))
    up = _first(z[lo:hi] - z_rest > cfg["min_rise_in"])
    if up is None:
        return None
    up += lo
    thr = cfg["rise_speed_in_s"]
    down = _first(v[up:hi, 2] <= thr)
    c = up + down if down is not None else hi - 1
    i0 = max(up + 1, c - w // 4)
    i1 = min(hi, c + w // 2)
    if i1 <= i0:
        return min(c, hi)
    speed = sp[i0:i1]
    # first sample within the noise of the minimum: the start of a rest, or the turn
    pre = sp[max(0, lo - w) : lo]
    noise = float(np.median(pre)) if pre.size >= 5 else 0.0
    tol = float(speed.min()) + max(2.0 * noise, 0.1 * thr)
    return int(i0 + np.flatnonzero(speed <= tol)[0])


EVENT_DETECTORS = {
    "force_onset": force_onset,
    "force_offset": force_offset,
    "motion_onset": motion_onset,
    "motion_end": motion_end,
    "rise_end": rise_end,
}


def _present(values: np.ndarray | None) -> np.ndarray:
    """A sensor's derived signal, which :meth:`Signals.has` found present."""
    assert values is not None
    return values


def state_masks(sig: Signals, predicate: str, cfg: Mapping[str, float]) -> np.ndarray | None:
    """Per-sample truth of a state predicate (None when its sensor is missing)."""
    if not sig.has(predicate):
        return None
    if predicate == "contact":
        return _present(sig.force_smooth) > cfg["force_on_N"]
    if predicate == "no_contact":
        return _present(sig.force_smooth) <= cfg["force_on_N"]
    if predicate == "object_static":
        return _present(sig.object_speed) <= cfg["object_speed_in_s"]
    if predicate == "object_moving":
        return _present(sig.object_speed) > cfg["object_speed_in_s"]
    if predicate == "object_rising":
        return _present(sig.object_velocity)[:, 2] > cfg["rise_speed_in_s"]
    raise InputError(f"not a state predicate: {predicate!r}", field="predicate")


# -- constrained fit --------------------------------------------------------------------
def _isotonic(y: np.ndarray) -> np.ndarray:
    """Least-squares non-decreasing fit (pool adjacent violators)."""
    vals: list[float] = []
    wts: list[int] = []
    for v in y:
        vals.append(float(v))
        wts.append(1)
        while len(vals) > 1 and vals[-2] > vals[-1]:
            w = wts[-2] + wts[-1]
            vals[-2] = (vals[-2] * wts[-2] + vals[-1] * wts[-1]) / w
            wts[-2] = w
            vals.pop()
            wts.pop()
    return np.repeat(vals, wts)


def fit_boundaries(
    candidates: Sequence[float | None],
    n: int,
    optional: Sequence[bool],
    min_len: int = 1,
) -> np.ndarray:
    """Boundaries that obey the grammar, closest to the detected event indices.

    Parameters
    ----------
    candidates : sequence of float or None
        Detected index of each event (``len(optional) - 1`` of them); None for
        an event not found.
    n : int
        Number of samples.
    optional : sequence of bool
        Per phase: may it be empty.
    min_len : int
        Minimum number of samples of a required phase (reduced when the trial
        is too short).

    Returns
    -------
    ndarray of int, shape (len(optional) + 1,)
        ``b[0] = 0``, ``b[-1] = n``; phase ``j`` is ``[b[j], b[j+1])``; every
        required phase has at least ``min(min_len, ...)`` >= 1 samples.

    Raises
    ------
    InputError
        When there are fewer samples than required phases.
    """
    m = len(optional)
    if len(candidates) != m - 1:
        raise InputError(f"need {m - 1} event candidates, got {len(candidates)}", field="events")
    n_req = sum(not o for o in optional)
    if n < n_req:
        raise InputError(
            f"trial has {n} samples, fewer than the {n_req} required phases", field="time"
        )
    min_len = max(1, int(min_len))
    if n_req * min_len > n:
        min_len = max(1, n // max(n_req, 1))
    lens = np.array([0 if o else min_len for o in optional], dtype=float)
    d = [None if c is None or not np.isfinite(c) else float(c) for c in candidates]
    # undetected events: an optional last phase becomes empty; others spread evenly
    filled = list(d)
    for i in range(m - 2, -1, -1):
        if filled[i] is None and optional[i + 1] and (i == m - 2 or filled[i + 1] is not None):
            filled[i] = float(n) if i == m - 2 else filled[i + 1]
    anchors = [(-1, 0.0)] + [(i, v) for i, v in enumerate(filled) if v is not None]
    anchors.append((m - 1, float(n)))
    for (ia, va), (ib, vb) in itertools.pairwise(anchors):
        for i in range(ia + 1, ib):
            filled[i] = va + (vb - va) * (i - ia) / (ib - ia)
    x = np.array(filled, dtype=float)
    # b[j+1] - b[j] >= lens[j]  <=>  c = b[1:-1] - cumsum(lens)[:-1] non-decreasing in [0, n-sum]
    cum = np.cumsum(lens)[:-1]
    c = _isotonic(x - cum)
    c = np.clip(np.round(c), 0, n - lens.sum())
    c = np.maximum.accumulate(c)
    b = np.concatenate([[0], c + cum, [n]]).astype(int)
    return b


def labels_from_boundaries(b: np.ndarray) -> np.ndarray:
    """Per-sample phase codes (int16) from boundaries."""
    b = np.asarray(b, dtype=int)
    return np.repeat(np.arange(b.size - 1, dtype=np.int16), np.diff(b))


def detect_events(
    sig: Signals, grammar: PhaseGrammar, cfg: Mapping[str, float]
) -> list[int | None]:
    """Candidate index of each event of ``grammar``, searched in grammar order.

    Events with a backward predicate are located first, from the end of the
    trial towards its start, each before the next one found; forward events
    are then located from the start, each after the previous one and before
    the next backward event. The result may still be out of order on bad
    signals; :func:`fit_boundaries` makes it obey the grammar.
    """
    m = len(grammar.events)
    found: list[int | None] = [None] * m
    n = sig.n
    direction = [PREDICATES[e.rule.predicate].direction for e in grammar.events]

    def nxt(i: int) -> int:
        for j in range(i + 1, m):
            f = found[j]
            if f is not None:
                return int(f)
        return n

    def prv(i: int) -> int:
        for j in range(i - 1, -1, -1):
            f = found[j]
            if f is not None:
                return int(f)
        return 0

    for i in range(m - 1, -1, -1):
        if direction[i] == "backward":
            e = grammar.events[i]
            found[i] = EVENT_DETECTORS[e.rule.predicate](sig, 0, nxt(i), e.rule.config(cfg))
    for i in range(m):
        if direction[i] == "forward":
            e = grammar.events[i]
            lo, hi = prv(i), nxt(i)
            if hi - lo >= 1:
                found[i] = EVENT_DETECTORS[e.rule.predicate](sig, lo, hi, e.rule.config(cfg))
    return found


def segment_signals(
    sig: Signals, grammar: PhaseGrammar, config: Mapping[str, float] | None = None
) -> tuple[np.ndarray, list[int | None]]:
    """Boundaries of a multi-sensor trial after ``grammar``.

    Returns
    -------
    boundaries : ndarray of int, shape (n_phases + 1,)
        Always allowed by the grammar (see :func:`fit_boundaries`).
    detected : list of int or None
        The raw event detections before the constrained fit.
    """
    cfg = make_config(config)
    detected = detect_events(sig, grammar, cfg)
    min_len = int(np.ceil(cfg["min_phase_s"] / sig.dt)) if sig.dt > 0 else 1
    b = fit_boundaries(detected, sig.n, grammar.optional, max(1, min_len))
    return b, detected


def rule_agreement(
    sig: Signals, grammar: PhaseGrammar, labels: np.ndarray, cfg: Mapping[str, float]
) -> float:
    """Fraction of samples whose phase's state predicates all hold (NaN if none apply)."""
    ok = np.ones(sig.n, dtype=bool)
    checked = np.zeros(sig.n, dtype=bool)
    for j, ph in enumerate(grammar.phases):
        sel = labels == j
        for r in ph.state:
            mask = state_masks(sig, r.predicate, r.config(cfg))
            if mask is None:
                continue
            checked |= sel
            ok[sel] &= mask[sel]
    if not checked.any():
        return float("nan")
    return float(ok[checked].mean())


# -- kinematic fallback -------------------------------------------------------------------
def path_speed(t: np.ndarray, position: np.ndarray, smoothing_s: float) -> np.ndarray:
    """Speed (n,) of a smoothed path (n, d)."""
    t = np.asarray(t, dtype=float)
    p = fill_nan(t, np.asarray(position, dtype=float))
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    if t.size < 3:
        return np.zeros(t.size)
    return np.linalg.norm(smooth(p, dt, smoothing_s, 1), axis=1)


def curvature(t: np.ndarray, position: np.ndarray, smoothing_s: float) -> np.ndarray:
    """Unsigned curvature (n,) of a smoothed path (n, d), 1/length units."""
    t = np.asarray(t, dtype=float)
    p = fill_nan(t, np.asarray(position, dtype=float))
    if t.size < 3:
        return np.zeros(t.size)
    dt = float(np.median(np.diff(t)))
    v = smooth(p, dt, smoothing_s, 1)
    a = smooth(p, dt, smoothing_s, 2)
    sp = np.linalg.norm(v, axis=1)
    vv = (v * v).sum(1)
    cross2 = np.maximum(vv * (a * a).sum(1) - (v * a).sum(1) ** 2, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.sqrt(cross2) / sp**3
    return np.where(sp > 1e-9 * max(sp.max(), 1e-300), k, 0.0)


def speed_minima_cuts(
    t: np.ndarray,
    position: np.ndarray,
    n_phases: int,
    smoothing_s: float = DEFAULT_CONFIG["kinematic_smoothing_s"],
    min_prominence: float = DEFAULT_CONFIG["min_prominence"],
) -> np.ndarray:
    """Boundaries at the ``n_phases - 1`` most prominent speed minima.

    Minima less prominent than ``min_prominence`` times the peak speed are
    skipped; missing cuts are taken at the most prominent curvature maxima,
    then by halving the longest phase. Returns boundaries as in
    :func:`fit_boundaries` (phases are never empty when ``n >= n_phases``).
    """
    n = int(np.asarray(t).size)
    if n_phases < 1:
        raise InputError(f"n_phases must be >= 1, got {n_phases}", field="n_phases")
    if n < n_phases:
        raise InputError(f"trial has {n} samples, fewer than {n_phases} phases", field="time")
    from scipy.signal import find_peaks  # imported here: over a second, rarely needed

    need = n_phases - 1
    cuts: list[int] = []
    if need and n >= 3:
        sp = path_speed(t, position, smoothing_s)
        top = float(sp.max()) if sp.size else 0.0
        if top > 0:
            pk, prop = find_peaks(-sp, prominence=min_prominence * top)
            order = np.argsort(-prop["prominences"], kind="stable")
            cuts = [int(pk[i]) for i in order[:need]]
        if len(cuts) < need:
            k = curvature(t, position, smoothing_s)
            if np.isfinite(k).all() and k.max() > 0:
                pk, prop = find_peaks(k, prominence=min_prominence * float(k.max()))
                order = np.argsort(-prop["prominences"], kind="stable")
                for i in order:
                    c = int(pk[i])
                    if all(abs(c - u) > 1 for u in cuts):
                        cuts.append(c)
                    if len(cuts) == need:
                        break
    b = sorted({0, n, *(c for c in cuts if 0 < c < n)})
    while len(b) - 1 < n_phases:
        gaps = np.diff(b)
        j = int(np.argmax(gaps))
        b.insert(j + 1, b[j] + gaps[j] // 2)
    return np.asarray(b, dtype=int)


def arclength_cuts(position: np.ndarray, n_phases: int, t: np.ndarray | None = None) -> np.ndarray:
    """Boundaries that cut the path into ``n_phases`` pieces of equal length.

    A cut is the first sample at or beyond ``k L / n_phases`` of the
    cumulative path length ``L`` (:func:`~motionpatterns.features.core.path_length`:
    sensor noise does not lengthen it); phases are never empty when
    ``n >= n_phases``. Returns boundaries as in :func:`fit_boundaries`.
    """
    p = np.asarray(position, dtype=float)
    n = p.shape[0]
    if n_phases < 1:
        raise InputError(f"n_phases must be >= 1, got {n_phases}", field="n_phases")
    if n < n_phases:
        raise InputError(f"trial has {n} samples, fewer than {n_phases} phases", field="time")
    if t is not None:
        p = fill_nan(np.asarray(t, dtype=float), p)
    s = path_length(p, t)
    total = s[-1]
    if total <= 0:
        cuts = np.linspace(0, n, n_phases + 1).round().astype(int)[1:-1]
    else:
        targets = total * np.arange(1, n_phases) / n_phases
        cuts = np.searchsorted(s, targets, side="left")
    b = np.concatenate([[0], cuts, [n]]).astype(int)
    # keep every phase non-empty
    lens = np.ones(n_phases)
    cum = np.cumsum(lens)[:-1]
    c = np.clip(np.maximum.accumulate(b[1:-1] - cum), 0, n - n_phases)
    return np.concatenate([[0], c + cum, [n]]).astype(int)
