"""DTW alignment of trial Datasets, dims addressed by name.

:func:`align_trials` aligns all trials of a task on one reference and returns one
Dataset with dims ``(trial, ntime, ...)``; :func:`to_trial_time` and
:func:`to_ntime` map results between normalised time and a trial's seconds.
"""

from __future__ import annotations

import itertools
from collections.abc import Hashable, Sequence
from typing import Any, Literal

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike, NDArray

from motionpatterns import dims
from motionpatterns.align import core
from motionpatterns.errors import InputError
from motionpatterns.io.format import hand_position

#: dim of the steps of a stored warping path
PATH_STEP = "path_step"
#: dim of the two indices of a path step
PATH_PAIR = "path_pair"
#: coordinate values of :data:`PATH_PAIR`: trial sample index, reference sample index
PATH_PAIR_VALUES = ("trial_index", "reference_index")
#: dim of the original samples of each trial (``original_time``)
TRIAL_SAMPLE = "trial_sample"
#: dim of the channels the alignment was computed on (``reference_features``)
ALIGN_CHANNEL = "align_channel"

WARPED_TIME = "warped_time"
ORIGINAL_TIME = "original_time"
WARPING_PATH = "warping_path"
PATH_LENGTH = "path_length"
DTW_DISTANCE = "dtw_distance"
REFERENCE_FEATURES = "reference_features"
#: attribute of trials registered phase by phase: the phase bounds (normalised time) every
#: trial's phases were mapped onto
PHASE_BOUNDS_ATTR = "phase_bounds"


def _trial_id(ds: xr.Dataset, k: int) -> str:
    return str(ds.attrs.get("trial_id", k))


def _check_trials(trials: Sequence[xr.Dataset]) -> list[str]:
    """Check that the trials can be aligned together; return their ids."""
    if isinstance(trials, xr.Dataset) or len(trials) == 0:
        raise InputError("need a list of at least two trials, got none", field="trials")
    if len(trials) < 2:
        raise InputError("need at least two trials to align, got 1", field="trials")
    for k, ds in enumerate(trials):
        if not isinstance(ds, xr.Dataset):
            raise InputError(f"trial {k} is a {type(ds).__name__}, not a Dataset", field="trials")
        if dims.TIME not in ds.coords or ds.sizes.get(dims.TIME, 0) == 0:
            raise InputError(
                f"trial {_trial_id(ds, k)!r} has no time samples",
                path=ds.attrs.get("source"),
                field=dims.TIME,
            )
    ids = [_trial_id(ds, k) for k, ds in enumerate(trials)]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise InputError(f"trial ids are not unique: {dup}", field="trial_id")
    first = trials[0]
    names = set(first.data_vars)
    for k, ds in enumerate(trials[1:], start=1):
        here = set(ds.data_vars)
        if here != names:
            missing = sorted(map(str, names - here))
            extra = sorted(map(str, here - names))
            raise InputError(
                f"trial {ids[k]!r} does not have the variables of trial {ids[0]!r}: "
                f"missing {missing}, extra {extra}",
                path=ds.attrs.get("source"),
                field="data_vars",
            )
        for name in first.data_vars:
            a, b = first[name], ds[name]
            if a.dims != b.dims:
                raise InputError(
                    f"has dims {b.dims} in trial {ids[k]!r} but {a.dims} in {ids[0]!r}",
                    path=ds.attrs.get("source"),
                    field=str(name),
                )
            for d in a.dims:
                if d == dims.TIME:
                    continue
                if a.sizes[d] != b.sizes[d] or (
                    d in first.coords
                    and d in ds.coords
                    and not np.array_equal(first[d].values, ds[d].values)
                ):
                    raise InputError(
                        f"dim {d!r} differs between trial {ids[k]!r} and {ids[0]!r}",
                        path=ds.attrs.get("source"),
                        field=str(name),
                    )
    return ids


def _labels(da: xr.DataArray) -> list[str]:
    rest = [d for d in da.dims if d != dims.TIME]
    if not rest:
        return [str(da.name)]
    values = [
        [str(v) for v in da[d].values] if d in da.coords else [str(v) for v in range(da.sizes[d])]
        for d in rest
    ]
    return ["/".join([str(da.name), *combo]) for combo in itertools.product(*values)]


def alignment_features(
    ds: xr.Dataset, on: str | Sequence[str] = "hand"
) -> tuple[NDArray[np.float64], list[str]]:
    """The ``(n_time, n_channels)`` array a trial is aligned on, with channel labels.

    Parameters
    ----------
    ds : xarray.Dataset
        A trial.
    on : "hand", a variable name or a list of variable names
        ``"hand"`` is :func:`motionpatterns.io.format.hand_position` (grasp centre, or
        ``position`` for position-only trials); variables are flattened to channels
        over their non-time dims.

    Returns
    -------
    features : numpy.ndarray, shape (n_time, n_channels)
    labels : list of str
    """
    if isinstance(on, str) and on == "hand":
        da = hand_position(ds).transpose(dims.TIME, ...)
        return np.asarray(da.values, dtype=float).reshape(da.shape[0], -1), _labels(da)
    names = [on] if isinstance(on, str) else list(on)
    if not names:
        raise InputError("no alignment variables given", field="on")
    cols, labels = [], []
    for name in names:
        if name not in ds.data_vars:
            raise InputError(
                f"alignment variable not in trial {ds.attrs.get('trial_id', '?')!r}",
                path=ds.attrs.get("source"),
                field=name,
            )
        da = ds[name]
        if dims.TIME not in da.dims:
            raise InputError("alignment variable has no time dim", field=name)
        da = da.transpose(dims.TIME, ...)
        cols.append(np.asarray(da.values, dtype=float).reshape(da.shape[0], -1))
        labels += _labels(da)
    return np.concatenate(cols, axis=1), labels


def align_trials(
    trials: Sequence[xr.Dataset],
    *,
    on: str | Sequence[str] = "hand",
    reference: Literal["medoid", "dba", "time", "phases"] | int = "medoid",
    band: core.Band = None,
    radius: int | None = None,
    slope: float = 2.0,
    derivative: bool = False,
    n_samples: int | None = None,
    normalise: bool = True,
    max_candidates: int | None = core.DEFAULT_MAX_CANDIDATES,
    dba_max_iter: int = 30,
    n_jobs: int | None = None,
    phase_starts: Sequence[ArrayLike] | None = None,
) -> xr.Dataset:
    """Align all trials of a task on one reference with DTW.

    The alignment channels of every trial (``on``) are optionally replaced by their
    derivative estimate, z-scored per channel over all trials (``normalise``), and
    warped onto a reference; the same path then resamples every time-dependent
    variable of the trial, all sensors alike.

    Parameters
    ----------
    trials : sequence of xarray.Dataset
        At least two trials with the same data variables (multi-sensor or
        position-only, any lengths).
    on : "hand", a variable name or a list of variable names
        Channels the paths are computed on, see :func:`alignment_features`.
    reference : "medoid", "dba", "time", "phases" or int
        The DTW medoid trial (:func:`motionpatterns.align.core.medoid_index`), a DBA
        barycentre, or the trial at that position. ``"time"`` skips DTW: every trial
        is mapped linearly from its first to its last sample onto normalised time
        (for demonstrations whose timing is itself part of the motion, such as
        handwriting); its reference features are the mean of the resampled series
        and ``dtw_distance`` is NaN. ``"phases"`` skips DTW too but maps each
        phase of every trial (``phase_starts``) linearly onto the trials' mean
        phase bounds (:func:`motionpatterns.align.core.phase_registration`): the
        trials are registered as a new trial is read, phase by phase, and the
        timing within each phase is kept.
    band : {None, "sakoe_chiba", "itakura"}
        Global path constraint.
    radius : int, optional
        Sakoe-Chiba radius in samples; default 10 % of the longest trial (or of
        ``n_samples`` if longer).
    slope : float
        Itakura maximum slope.
    derivative : bool
        Derivative DTW on the alignment channels.
    n_samples : int, optional
        Number of normalised-time samples; the reference is resampled (or the DBA
        barycentre built) to this length. Default: the reference's length.
    normalise : bool
        Z-score every alignment channel over all trials before DTW.
    max_candidates : int or None
        Largest number of trials searched for the medoid (evenly spaced subset).
    dba_max_iter : int
        Iterations of DBA.
    n_jobs : int, optional
        Threads for the DTW computations.
    phase_starts : sequence of array_like, optional
        Each trial's phase starts in its seconds, (phase,), the first at its first
        sample; required by ``reference="phases"``, unused otherwise.

    Returns
    -------
    xarray.Dataset
        Dims ``trial`` and ``ntime`` (coordinate in [0, 1]). Every time-dependent data
        variable becomes ``(trial, ntime, ...)`` (floats averaged over the matched
        samples ignoring NaN, bool flags or-ed, integer codes by majority); other
        data variables are stacked along ``trial``. Registered phase by phase, attr
        ``phase_bounds`` holds the bounds every trial's phases were mapped onto.
        Added: ``warped_time`` (trial, ntime) seconds of the trial at each normalised
        time, ``original_time`` (trial, trial_sample) NaN-padded, ``warping_path``
        (trial, path_step, path_pair) padded with -1, ``path_length``, ``dtw_distance``, and
        ``reference_features`` (ntime, align_channel). Coordinates ``task`` and
        ``subject`` along ``trial``. Attrs ``reference`` (trial id or "dba"),
        ``reference_index`` (-1 for DBA), ``band`` ("none" for None), ``radius``
        (-1 unless Sakoe-Chiba), ``slope``, ``derivative``, ``normalise`` (0/1) and
        ``on``.

    Raises
    ------
    InputError
        Fewer than two trials, trials with different variables or shapes, a bad
        option, or NaN in the alignment channels.
    """
    trials = list(trials)
    ids = _check_trials(trials)
    if n_samples is not None and (int(n_samples) != n_samples or n_samples < 2):
        raise InputError(f"n_samples must be an integer >= 2, got {n_samples}", field="n_samples")
    feats: list[NDArray[np.float64]] = []
    labels: list[str] = []
    for k, ds in enumerate(trials):
        f, labels = alignment_features(ds, on)
        if not np.all(np.isfinite(f)):
            raise InputError(
                f"alignment channels of trial {ids[k]!r} contain NaN or infinity",
                path=ds.attrs.get("source"),
                field=str(on) if isinstance(on, str) else ",".join(on),
            )
        feats.append(f)
    if derivative:
        feats = [core.derivative_estimate(f) for f in feats]
    if normalise:
        feats = core.normalise(feats)
    lengths = [f.shape[0] for f in feats] + ([int(n_samples)] if n_samples else [])
    opts = core.dtw_options(band, radius, slope, *lengths)
    radius_used = opts.get("sakoe_chiba_radius")
    dtw_kw: dict[str, Any] = {"band": band, "radius": radius_used, "slope": slope, "n_jobs": n_jobs}

    if isinstance(reference, str) and reference in ("time", "phases"):
        m = int(n_samples) if n_samples is not None else max(f.shape[0] for f in feats)
        at, bounds = _registered_times(trials, ids, reference, phase_starts, m)
        series = zip(feats, trials, at, strict=True)
        ref = np.mean([_series_at(f, ds, a) for f, ds, a in series], axis=0)
        identity = np.repeat(np.arange(m, dtype=np.intp)[:, None], 2, axis=1)
        return _assemble(
            [_resample_trial(ds, a) for ds, a in zip(trials, at, strict=True)],
            ids,
            [identity] * len(trials),
            np.full(len(trials), np.nan),
            ref,
            labels,
            attrs={
                "reference": reference,
                "reference_index": -1,
                "band": "none",
                "radius": -1,
                "slope": float(slope),
                "derivative": int(bool(derivative)),
                "normalise": int(bool(normalise)),
                "on": on if isinstance(on, str) else ",".join(on),
                "n_samples": m,
                **({} if bounds is None else {PHASE_BOUNDS_ATTR: bounds}),
            },
        )
    if isinstance(reference, str) and reference == "medoid":
        ref_index = core.medoid_index(feats, max_candidates=max_candidates, **dtw_kw)
        ref = feats[ref_index]
        ref_name = ids[ref_index]
    elif isinstance(reference, str) and reference == "dba":
        ref_index = -1
        ref = core.dba_reference(
            feats, size=n_samples, max_iter=dba_max_iter, max_candidates=max_candidates, **dtw_kw
        )
        ref_name = "dba"
    elif isinstance(reference, (int, np.integer)) and not isinstance(reference, bool):
        if not -len(trials) <= reference < len(trials):
            raise InputError(
                f"reference {reference} out of range for {len(trials)} trials", field="reference"
            )
        ref_index = int(reference) % len(trials)
        ref = feats[ref_index]
        ref_name = ids[ref_index]
    else:
        raise InputError(
            "reference must be 'medoid', 'dba', 'time', 'phases' or a trial position, "
            f"got {reference!r}",
            field="reference",
        )
    if n_samples is not None and ref.shape[0] != n_samples:
        ref = core.resample(ref, int(n_samples))
    m = ref.shape[0]
    paths, dists = core.paths_to_reference(feats, ref, **dtw_kw)
    return _assemble(
        trials,
        ids,
        paths,
        dists,
        ref,
        labels,
        attrs={
            "reference": ref_name,
            "reference_index": ref_index,
            "band": "none" if band is None else band,
            "radius": -1 if radius_used is None else int(radius_used),
            "slope": float(slope),
            "derivative": int(bool(derivative)),
            "normalise": int(bool(normalise)),
            "on": on if isinstance(on, str) else ",".join(on),
            "n_samples": m,
        },
    )


def _registered_times(
    trials: Sequence[xr.Dataset],
    ids: list[str],
    reference: str,
    phase_starts: Sequence[ArrayLike] | None,
    m: int,
) -> tuple[list[NDArray[np.float64]], NDArray[np.float64] | None]:
    """Each trial's instants (seconds) at ``m`` evenly spaced normalised times: its span
    linearly (``"time"``), or phase by phase onto the trials' mean bounds (``"phases"``,
    returned with them)."""
    times = [np.asarray(ds[dims.TIME].values, dtype=float) for ds in trials]
    if reference == "time":
        return [np.linspace(t[0], t[-1], m) for t in times], None
    if phase_starts is None or len(phase_starts) != len(trials):
        raise InputError(
            "reference 'phases' needs the phase starts of every trial", field="phase_starts"
        )
    starts = [np.asarray(s, dtype=float).ravel() for s in phase_starts]
    for k, s in enumerate(starts):
        if s.size != starts[0].size or s.size < 1 or not np.all(np.isfinite(s)):
            raise InputError(
                f"trial {ids[k]!r}: {s.size} phase starts, finite and as many as every "
                f"trial's ({starts[0].size}) are needed",
                path=trials[k].attrs.get("source"),
                field="phase_starts",
            )
    bounds = core.mean_phase_bounds(times, starts)
    at = [core.phase_registration(t, s, bounds, m) for t, s in zip(times, starts, strict=True)]
    return at, bounds


def _series_at(f: NDArray[np.float64], ds: xr.Dataset, at: NDArray) -> NDArray[np.float64]:
    """Alignment features ``f`` (sample, channel) of trial ``ds`` at its instants ``at``."""
    t = np.asarray(ds[dims.TIME].values, dtype=float)
    return np.stack([np.interp(at, t, f[:, c]) for c in range(f.shape[1])], axis=-1)


def _resample_trial(ds: xr.Dataset, tn: NDArray[np.float64]) -> xr.Dataset:
    """A trial resampled at its instants ``tn`` (seconds, increasing).

    Float variables are interpolated linearly, others (codes, flags) take the
    nearest sample.
    """
    timed = [n for n, da in ds.data_vars.items() if dims.TIME in da.dims]
    out = ds.drop_vars([*timed, *(c for c in ds.coords if dims.TIME in ds[c].dims)])
    out = out.assign_coords({dims.TIME: (dims.TIME, tn, ds[dims.TIME].attrs)})
    for name in timed:
        da = ds[name]
        if np.issubdtype(da.dtype, np.floating):
            new = da.interp({dims.TIME: tn}, method="linear")
        else:
            new = da.sel({dims.TIME: tn}, method="nearest")
        out[name] = (da.dims, new.transpose(*da.dims).values, da.attrs)
    return out


def _assemble(
    trials: Sequence[xr.Dataset],
    ids: list[str],
    paths: list[NDArray[np.intp]],
    dists: NDArray[np.float64],
    ref: NDArray[np.float64],
    labels: list[str],
    attrs: dict,
) -> xr.Dataset:
    m = ref.shape[0]
    n_trials = len(trials)
    groups = [core._groups(p, m) for p in paths]
    first = trials[0]
    data_vars: dict[Hashable, xr.Variable] = {}
    for name, da0 in first.data_vars.items():
        if dims.TIME in da0.dims:
            rest = tuple(d for d in da0.dims if d != dims.TIME)
            stack = [
                core._warp_grouped(
                    np.asarray(ds[name].transpose(dims.TIME, *rest).values), *g, "auto"
                )
                for ds, g in zip(trials, groups, strict=True)
            ]
            data_vars[name] = xr.Variable(
                (dims.TRIAL, dims.NTIME, *rest), np.stack(stack), da0.attrs
            )
        else:
            stack = [np.asarray(ds[name].transpose(*da0.dims).values) for ds in trials]
            data_vars[name] = xr.Variable((dims.TRIAL, *da0.dims), np.stack(stack), da0.attrs)

    n_max = max(ds.sizes[dims.TIME] for ds in trials)
    original = np.full((n_trials, n_max), np.nan)
    warped = np.empty((n_trials, m))
    k_max = max(p.shape[0] for p in paths)
    path_arr = np.full((n_trials, k_max, 2), -1, dtype=np.int64)
    for k, (ds, p, (i, starts, counts)) in enumerate(zip(trials, paths, groups, strict=True)):
        t = np.asarray(ds[dims.TIME].values, dtype=float)
        original[k, : t.size] = t
        idx = np.add.reduceat(i.astype(float), starts) / counts
        warped[k] = np.interp(idx, np.arange(t.size, dtype=float), t)
        path_arr[k, : p.shape[0]] = p
    time_units = first[dims.TIME].attrs.get("units", "s")
    data_vars[WARPED_TIME] = xr.Variable(
        (dims.TRIAL, dims.NTIME),
        warped,
        {"units": time_units, "long_name": "trial time at each normalised time"},
    )
    data_vars[ORIGINAL_TIME] = xr.Variable(
        (dims.TRIAL, TRIAL_SAMPLE),
        original,
        {"units": time_units, "long_name": "original sample times, NaN-padded"},
    )
    data_vars[WARPING_PATH] = xr.Variable(
        (dims.TRIAL, PATH_STEP, PATH_PAIR),
        path_arr,
        {"long_name": "DTW path (trial index, reference index), padded with -1"},
    )
    data_vars[PATH_LENGTH] = xr.Variable(
        (dims.TRIAL,), np.array([p.shape[0] for p in paths], dtype=np.int64)
    )
    data_vars[DTW_DISTANCE] = xr.Variable(
        (dims.TRIAL,), np.asarray(dists, dtype=float), {"long_name": "DTW distance to reference"}
    )
    data_vars[REFERENCE_FEATURES] = xr.Variable(
        (dims.NTIME, ALIGN_CHANNEL),
        ref,
        {"long_name": "reference series of the alignment channels (after preprocessing)"},
    )
    coords: dict[Hashable, object] = {
        dims.TRIAL: (dims.TRIAL, np.array(ids), {"long_name": "trial_id"}),
        dims.NTIME: (dims.NTIME, np.linspace(0.0, 1.0, m), {"long_name": "normalised time"}),
        "task": (dims.TRIAL, np.array([str(ds.attrs.get("task", "")) for ds in trials])),
        "subject": (dims.TRIAL, np.array([str(ds.attrs.get("subject", "")) for ds in trials])),
        PATH_PAIR: (PATH_PAIR, list(PATH_PAIR_VALUES)),
        ALIGN_CHANNEL: (ALIGN_CHANNEL, labels),
    }
    for name, c in first.coords.items():
        if name == dims.TIME or dims.TIME in c.dims or name in coords:
            continue
        coords[name] = c.variable
    tasks = {str(ds.attrs.get("task", "")) for ds in trials}
    if len(tasks) == 1:
        attrs = {"task": tasks.pop(), **attrs}
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def _trial_position(aligned: xr.Dataset, trial: str | int) -> int:
    if isinstance(trial, (int, np.integer)) and not isinstance(trial, bool):
        n = aligned.sizes[dims.TRIAL]
        if not -n <= trial < n:
            raise InputError(f"trial position {trial} out of range for {n} trials", field="trial")
        return int(trial) % n
    ids = [str(v) for v in aligned[dims.TRIAL].values]
    if str(trial) not in ids:
        raise InputError(f"no trial {trial!r} in the aligned Dataset", field="trial")
    return ids.index(str(trial))


def trial_path(aligned: xr.Dataset, trial: str | int) -> NDArray[np.intp]:
    """The stored warping path (k, 2) of one trial, padding removed."""
    t = _trial_position(aligned, trial)
    k = int(aligned[PATH_LENGTH].values[t])
    return np.asarray(aligned[WARPING_PATH].values[t, :k], dtype=np.intp)


def to_trial_time(
    aligned: xr.Dataset,
    trial: str | int,
    values: xr.DataArray | ArrayLike,
    *,
    how: core.How = "auto",
) -> xr.DataArray:
    """Map values on normalised time back onto one trial's original samples (seconds).

    Parameters
    ----------
    aligned : xarray.Dataset
        Result of :func:`align_trials`.
    trial : str or int
        Trial id (``trial`` coordinate) or position.
    values : xarray.DataArray with an ``ntime`` dim, or array_like (ntime, ...)
        Values on the aligned grid, e.g. a smoothed trajectory or a phase code.
    how : {"auto", "mean", "any", "majority", "nearest"}
        How the normalised-time samples matched to one trial sample are combined,
        see :func:`motionpatterns.align.core.warp`.

    Returns
    -------
    xarray.DataArray
        Dims ``(time, ...)`` with the trial's time coordinate.
    """
    t = _trial_position(aligned, trial)
    path = trial_path(aligned, t)
    time = aligned[ORIGINAL_TIME].values[t]
    time = time[np.isfinite(time)]
    m = aligned.sizes[dims.NTIME]
    if isinstance(values, xr.DataArray):
        if dims.NTIME not in values.dims:
            raise InputError(f"values have no {dims.NTIME!r} dim", field="values")
        if dims.TRIAL in values.dims:
            values = values.isel({dims.TRIAL: t})
        values = values.transpose(dims.NTIME, ...)
        rest = values.dims[1:]
        arr = np.asarray(values.values)
        coords: dict[Hashable, Any] = {d: values[d] for d in rest if d in values.coords}
        attrs = values.attrs
        name = values.name
    else:
        arr = np.asarray(values)
        rest = tuple(f"dim_{k}" for k in range(1, arr.ndim))
        coords, attrs, name = {}, {}, None
    if arr.ndim == 0 or arr.shape[0] != m:
        raise InputError(
            f"values have {arr.shape[0] if arr.ndim else 0} samples, aligned grid has {m}",
            field="values",
        )
    out = core.unwarp(arr, path, time.size, how=how)
    coords[dims.TIME] = (dims.TIME, time, {"units": aligned[ORIGINAL_TIME].attrs.get("units")})
    return xr.DataArray(out, dims=(dims.TIME, *rest), coords=coords, attrs=attrs, name=name)


def to_ntime(aligned: xr.Dataset, trial: str | int, seconds: ArrayLike) -> NDArray[np.float64]:
    """Normalised time of instants of one trial given in its seconds.

    Interpolates the trial's ``warped_time``; instants outside the trial clip to 0 or 1.
    """
    t = _trial_position(aligned, trial)
    wt = aligned[WARPED_TIME].values[t]
    return np.interp(np.asarray(seconds, dtype=float), wt, aligned[dims.NTIME].values)
