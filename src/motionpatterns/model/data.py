"""Input arrays of the task model: validation and packing into model-ready arrays.

One task is described by an :class:`xarray.Dataset` with any of these variables:

``counts_dir`` (trial, phase, direction) int
    Movement-direction counts of each trial and phase.
``counts_ori`` (trial, phase, orientation) int, optional
    Hand-orientation counts (absent for position-only data).
``position`` (trial, ntime, axis) float, optional
    Trajectories on a normalised time grid ``ntime`` in [0, 1] (after alignment);
    NaN samples are ignored.
``phase_bounds`` (phase_edge,) float, required with ``position``
    Phase boundaries in normalised time, ``0 = b_0 < b_1 < ... < b_P = 1``.

Several tasks are packed into one :class:`PackedData` whose trials are stacked
along ``trial`` (labels ``"task/trial"``) with an index ``task_of_trial``; the
trajectory samples of all trials are stacked along ``obs``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError

#: dimension of the phase boundaries (``phase + 1`` values)
PHASE_EDGE = "phase_edge"
#: dimension of the stacked trajectory samples of all trials
OBS = dims.OBS
#: dimension of the trajectory basis functions
BASIS = "basis"
#: dimension of the powers (0, 1, 2) of a local quadratic
POWER = "power"

COUNTS_DIR = "counts_dir"
COUNTS_ORI = "counts_ori"
PHASE_BOUNDS = "phase_bounds"

#: the two count parts: kind -> (data variable, feature dimension)
COUNT_KINDS: dict[str, tuple[str, str]] = {
    "dir": (COUNTS_DIR, dims.DIRECTION),
    "ori": (COUNTS_ORI, dims.ORIENTATION),
}
#: the model quantities a NUTS fit samples directly: with the sampler's coordinates they
#: are a fit's stored draws, from which every other posterior variable is derived
FREE_QUANTITIES: tuple[str, ...] = tuple(
    f"{v}_{k}" for k in COUNT_KINDS for v in ("kappa0", "conc_mu")
)


def free_quantities(posterior: xr.Dataset) -> xr.Dataset:
    """The :data:`FREE_QUANTITIES` a posterior holds, with its attributes."""
    return posterior[[v for v in FREE_QUANTITIES if v in posterior]]


def concat_draws(parts: Sequence[xr.Dataset], *, keep_shared: bool) -> xr.Dataset:
    """Draws of fits of different tasks, per task and per trial concatenated.

    Variables with neither dimension (the shared hyperparameters) are those of
    the first part (``keep_shared``) or left out.
    """
    merged = {}
    for var, da in parts[0].data_vars.items():
        dim = next((d for d in (dims.TASK, dims.TRIAL) if d in da.dims), None)
        if dim is not None:
            merged[var] = xr.concat([p[var] for p in parts], dim=dim)
        elif keep_shared:
            merged[var] = da
    return xr.Dataset(merged)


@dataclass
class PackedData:
    """All tasks' arrays, stacked, with the coordinate labels of every dimension.

    Attributes
    ----------
    coords : dict
        Coordinate values of ``task``, ``phase``, ``trial`` and, where present,
        ``direction``, ``orientation``, ``axis``.
    task_of_trial : ndarray of int, shape (trial,)
        Index into ``coords["task"]`` of each trial.
    counts : dict
        ``kind -> (trial, phase, feature)`` integer counts for kinds ``"dir"``
        and ``"ori"`` that are present.
    t_obs, trial_of_obs, y : ndarray or None
        Normalised time (obs,), trial index (obs,) and positions (obs, axis) of
        the trajectory samples.
    phase_bounds : ndarray or None, shape (task, phase_edge)
    center, scale : ndarray or None, shape (task, axis)
        Per-task location and scale of each axis used to standardise the
        trajectory priors.
    """

    coords: dict[str, list[str]]
    task_of_trial: NDArray[np.int64]
    counts: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    t_obs: NDArray[np.float64] | None = None
    trial_of_obs: NDArray[np.int64] | None = None
    y: NDArray[np.float64] | None = None
    phase_bounds: NDArray[np.float64] | None = None
    center: NDArray[np.float64] | None = None
    scale: NDArray[np.float64] | None = None

    @property
    def has_trajectory(self) -> bool:
        """Whether trajectory samples are present."""
        return self.y is not None

    @property
    def n_trials(self) -> int:
        """Number of trials of all tasks together."""
        return len(self.coords[dims.TRIAL])

    def totals(self, kind: str) -> NDArray[np.int64]:
        """Total count per trial and phase, shape (trial, phase)."""
        return self.counts[kind].sum(axis=-1)

    # -- conversion to and from InferenceData groups ------------------------------
    def observed_dataset(self) -> xr.Dataset:
        """The observed arrays with named dims (the ``observed_data`` group)."""
        out: dict[str, xr.DataArray] = {}
        for kind, (name, fdim) in COUNT_KINDS.items():
            if kind in self.counts:
                out[name] = xr.DataArray(
                    self.counts[kind],
                    dims=(dims.TRIAL, dims.PHASE, fdim),
                    coords={
                        dims.TRIAL: self.coords[dims.TRIAL],
                        dims.PHASE: self.coords[dims.PHASE],
                        fdim: self.coords[fdim],
                    },
                )
        if self.y is not None:
            out[dims.POSITION] = xr.DataArray(
                self.y,
                dims=(OBS, dims.AXIS),
                coords={OBS: np.arange(len(self.y)), dims.AXIS: self.coords[dims.AXIS]},
            )
        return xr.Dataset(out)

    def constant_dataset(self) -> xr.Dataset:
        """The covariates and indices with named dims (the ``constant_data`` group)."""
        c = self.coords
        out: dict[str, xr.DataArray] = {
            "task_of_trial": xr.DataArray(
                self.task_of_trial, dims=(dims.TRIAL,), coords={dims.TRIAL: c[dims.TRIAL]}
            ),
            "task_names": xr.DataArray(
                np.arange(len(c[dims.TASK])), dims=(dims.TASK,), coords={dims.TASK: c[dims.TASK]}
            ),
        }
        for kind in self.counts:
            out[f"n_{kind}"] = xr.DataArray(
                self.totals(kind),
                dims=(dims.TRIAL, dims.PHASE),
                coords={dims.TRIAL: c[dims.TRIAL], dims.PHASE: c[dims.PHASE]},
            )
        if self.y is not None:
            assert self.t_obs is not None and self.trial_of_obs is not None
            obs = np.arange(len(self.y))
            out["t_obs"] = xr.DataArray(self.t_obs, dims=(OBS,), coords={OBS: obs})
            out["trial_of_obs"] = xr.DataArray(self.trial_of_obs, dims=(OBS,), coords={OBS: obs})
            out[PHASE_BOUNDS] = xr.DataArray(
                self.phase_bounds, dims=(dims.TASK, PHASE_EDGE), coords={dims.TASK: c[dims.TASK]}
            )
            ta = {dims.TASK: c[dims.TASK], dims.AXIS: c[dims.AXIS]}
            out["position_center"] = xr.DataArray(
                self.center, dims=(dims.TASK, dims.AXIS), coords=ta
            )
            out["position_scale"] = xr.DataArray(self.scale, dims=(dims.TASK, dims.AXIS), coords=ta)
        return xr.Dataset(out)

    @classmethod
    def from_groups(cls, observed: xr.Dataset, constant: xr.Dataset) -> PackedData:
        """Rebuild the packed arrays from ``observed_data`` and ``constant_data``."""
        coords: dict[str, list[str]] = {
            dims.TASK: [str(v) for v in constant[dims.TASK].values],
            dims.TRIAL: [str(v) for v in constant[dims.TRIAL].values],
        }
        counts: dict[str, NDArray[np.int64]] = {}
        for kind, (name, fdim) in COUNT_KINDS.items():
            if name in observed:
                counts[kind] = np.asarray(observed[name].values, dtype=np.int64)
                coords[fdim] = [str(v) for v in observed[fdim].values]
                coords[dims.PHASE] = [str(v) for v in observed[dims.PHASE].values]
        packed = cls(
            coords=coords,
            task_of_trial=np.asarray(constant["task_of_trial"].values, dtype=np.int64),
            counts=counts,
        )
        if dims.POSITION in observed:
            coords[dims.AXIS] = [str(v) for v in observed[dims.AXIS].values]
            packed.y = np.asarray(observed[dims.POSITION].values, dtype=np.float64)
            packed.t_obs = np.asarray(constant["t_obs"].values, dtype=np.float64)
            packed.trial_of_obs = np.asarray(constant["trial_of_obs"].values, dtype=np.int64)
            packed.phase_bounds = np.asarray(constant[PHASE_BOUNDS].values, dtype=np.float64)
            packed.center = np.asarray(constant["position_center"].values, dtype=np.float64)
            packed.scale = np.asarray(constant["position_scale"].values, dtype=np.float64)
            if dims.PHASE not in coords:
                coords[dims.PHASE] = [f"phase{i}" for i in range(packed.phase_bounds.shape[1] - 1)]
        return packed


def _labels(da: xr.DataArray | xr.Dataset, dim: str, n: int) -> list[str]:
    if dim in da.coords:
        return [str(v) for v in da.coords[dim].values]
    return [str(i) for i in range(n)]


def _check_counts(ds: xr.Dataset, name: str, fdim: str, task: str) -> NDArray[np.int64]:
    da = ds[name]
    want = (dims.TRIAL, dims.PHASE, fdim)
    if set(da.dims) != set(want):
        raise InputError(f"task '{task}': dims {da.dims} should be {want}", field=name)
    da = da.transpose(*want)
    values = np.asarray(da.values)
    if not np.all(np.isfinite(values)):
        raise InputError(f"task '{task}': counts must be finite", field=name)
    if np.any(values < 0) or np.any(values != np.round(values)):
        raise InputError(f"task '{task}': counts must be non-negative integers", field=name)
    return values.astype(np.int64)


def _positions(
    ds: xr.Dataset, task: str, coords: dict[str, list[str]]
) -> tuple[xr.DataArray, NDArray[np.float64]]:
    """A task's positions ``(trial, ntime, axis)`` and normalised times; records the axes."""
    pos = ds[dims.POSITION]
    want = (dims.TRIAL, dims.NTIME, dims.AXIS)
    if set(pos.dims) != set(want):
        raise InputError(f"task '{task}': dims {pos.dims} should be {want}", field=dims.POSITION)
    pos = pos.transpose(*want)
    if dims.NTIME not in pos.coords:
        raise InputError(
            f"task '{task}': a normalised time coordinate '{dims.NTIME}' is needed",
            field=dims.POSITION,
        )
    t = np.asarray(pos[dims.NTIME].values, dtype=np.float64)
    if np.any(t < 0) or np.any(t > 1):
        raise InputError(f"task '{task}': {dims.NTIME} outside [0, 1]", field=dims.NTIME)
    axes = _labels(pos, dims.AXIS, pos.sizes[dims.AXIS])
    if dims.AXIS in coords and coords[dims.AXIS] != axes:
        raise InputError(f"task '{task}': axis labels differ", field=dims.POSITION)
    coords[dims.AXIS] = axes
    return pos, t


def _phase_bounds(
    ds: xr.Dataset, task: str, coords: dict[str, list[str]], bounds: list[NDArray[np.float64]]
) -> NDArray[np.float64]:
    """A task's checked phase bounds, from exactly 0 to 1; records the phase labels."""
    if PHASE_BOUNDS not in ds:
        raise InputError(
            f"task '{task}': '{PHASE_BOUNDS}' is needed with '{dims.POSITION}'",
            field=PHASE_BOUNDS,
        )
    b = np.asarray(ds[PHASE_BOUNDS].values, dtype=np.float64).ravel()
    if (
        b.size < 2
        or not np.all(np.diff(b) > 0)
        or not np.isclose(b[0], 0.0)
        or not np.isclose(b[-1], 1.0)
    ):
        raise InputError(
            f"task '{task}': phase bounds must increase from 0 to 1, got {b.tolist()}",
            field=PHASE_BOUNDS,
        )
    n_phase = b.size - 1
    if dims.PHASE in coords and len(coords[dims.PHASE]) != n_phase:
        raise InputError(
            f"task '{task}': {n_phase} phases in '{PHASE_BOUNDS}' but "
            f"{len(coords[dims.PHASE])} in the counts",
            field=PHASE_BOUNDS,
        )
    coords.setdefault(dims.PHASE, [f"phase{i}" for i in range(n_phase)])
    if bounds and bounds[0].size != b.size:
        raise InputError(f"task '{task}': number of phases differs", field=PHASE_BOUNDS)
    b = b.copy()
    b[0], b[-1] = 0.0, 1.0
    return b


#: the smallest spread of an axis in the data's units: an axis that never moves (a planar task
#: recorded in 3-D, a coordinate held constant) is standardised and spread by it, never by 0
SCALE_FLOOR = 1e-6


def pack_tasks(tasks: Mapping[str, xr.Dataset], scale_floor: float = SCALE_FLOOR) -> PackedData:
    """Validate the tasks' datasets and stack them into one :class:`PackedData`.

    Parameters
    ----------
    tasks : mapping of str to xarray.Dataset
        One dataset per task (see the module docstring for its variables). All
        tasks must hold the same variables, phases and feature vocabularies.
    scale_floor : float
        Smallest per-axis scale used for standardisation.

    Returns
    -------
    PackedData

    Raises
    ------
    InputError
        For a missing or inconsistent variable, dimension or value.
    """
    if not tasks:
        raise InputError("no task given", field=dims.TASK)
    names = [str(k) for k in tasks]
    if len(set(names)) != len(names):
        raise InputError("task names must be unique", field=dims.TASK)
    first = next(iter(tasks.values()))
    present = {v for v in (COUNTS_DIR, COUNTS_ORI, dims.POSITION) if v in first}
    if not present:
        raise InputError(
            f"a task needs at least one of {COUNTS_DIR}, {COUNTS_ORI}, {dims.POSITION}",
            field=names[0],
        )
    coords: dict[str, list[str]] = {dims.TASK: names, dims.TRIAL: []}
    task_of_trial: list[int] = []
    counts: dict[str, list[NDArray[np.int64]]] = {}
    t_list: list[NDArray[np.float64]] = []
    trial_list: list[NDArray[np.int64]] = []
    y_list: list[NDArray[np.float64]] = []
    bounds: list[NDArray[np.float64]] = []
    centers: list[NDArray[np.float64]] = []
    scales: list[NDArray[np.float64]] = []

    for ti, (task, ds) in enumerate(zip(names, tasks.values(), strict=True)):
        have = {v for v in (COUNTS_DIR, COUNTS_ORI, dims.POSITION) if v in ds}
        if have != present:
            raise InputError(
                f"task '{task}' has {_evidence_words(have)}, the library's tasks "
                f"{_evidence_words(present)}: one library holds one kind of recording "
                "(sensor sessions or position-only trials)",
                field=task,
            )
        n_trial: int | None = None
        trial_labels: list[str] | None = None
        for kind, (name, fdim) in COUNT_KINDS.items():
            if name not in ds:
                continue
            values = _check_counts(ds, name, fdim, task)
            da = ds[name]
            for dim, n in ((dims.PHASE, values.shape[1]), (fdim, values.shape[2])):
                labels = _labels(da, dim, n)
                if dim in coords and coords[dim] != labels:
                    raise InputError(
                        f"task '{task}': {dim} labels {labels} differ from {coords[dim]}",
                        field=name,
                    )
                coords[dim] = labels
            if n_trial is not None and values.shape[0] != n_trial:
                raise InputError(
                    f"task '{task}': trial count differs between variables", field=name
                )
            n_trial = values.shape[0]
            trial_labels = _labels(da, dims.TRIAL, n_trial)
            counts.setdefault(kind, []).append(values)
        if dims.POSITION in ds:
            pos, t = _positions(ds, task, coords)
            bounds.append(_phase_bounds(ds, task, coords, bounds))
            xyz = np.asarray(pos.values, dtype=np.float64)
            if n_trial is not None and xyz.shape[0] != n_trial:
                raise InputError(
                    f"task '{task}': trial count differs between variables", field=dims.POSITION
                )
            n_trial = xyz.shape[0]
            trial_labels = trial_labels or _labels(pos, dims.TRIAL, n_trial)
            ok = np.all(np.isfinite(xyz), axis=-1)  # (trial, ntime)
            if ok.sum() < 3:
                raise InputError(f"task '{task}': fewer than 3 finite samples", field=dims.POSITION)
            offset = len(coords[dims.TRIAL])
            tr, it = np.nonzero(ok)
            t_list.append(t[it])
            trial_list.append(tr.astype(np.int64) + offset)
            yy = xyz[tr, it]
            y_list.append(yy)
            centers.append(yy.mean(axis=0))
            scales.append(np.maximum(yy.std(axis=0), scale_floor))
        assert n_trial is not None and trial_labels is not None
        coords[dims.TRIAL].extend(f"{task}/{lab}" for lab in trial_labels)
        task_of_trial.extend([ti] * n_trial)

    packed = PackedData(
        coords=coords,
        task_of_trial=np.asarray(task_of_trial, dtype=np.int64),
        counts={k: np.concatenate(v, axis=0) for k, v in counts.items()},
    )
    if y_list:
        packed.t_obs = np.concatenate(t_list)
        packed.trial_of_obs = np.concatenate(trial_list)
        packed.y = np.concatenate(y_list, axis=0)
        packed.phase_bounds = np.stack(bounds)
        packed.center = np.stack(centers)
        packed.scale = np.stack(scales)
    return packed


def concat_packed(a: PackedData, b: PackedData) -> PackedData:
    """Stack two packed data sets with distinct tasks (trials and samples appended).

    Raises
    ------
    InputError
        When the parts, phases or vocabularies differ or a task name repeats.
    """
    for dim in (dims.PHASE, dims.DIRECTION, dims.ORIENTATION, dims.AXIS):
        if a.coords.get(dim) != b.coords.get(dim):
            raise InputError(f"{dim} labels differ from the library's", field=dim)
    if set(a.counts) != set(b.counts) or a.has_trajectory != b.has_trajectory:
        raise InputError("the new task holds other variables than the library", field=dims.TASK)
    clash = set(a.coords[dims.TASK]) & set(b.coords[dims.TASK])
    if clash:
        raise InputError(f"task(s) {sorted(clash)} already in the library", field=dims.TASK)
    coords = dict(a.coords)
    coords[dims.TASK] = a.coords[dims.TASK] + b.coords[dims.TASK]
    coords[dims.TRIAL] = a.coords[dims.TRIAL] + b.coords[dims.TRIAL]
    out = PackedData(
        coords=coords,
        task_of_trial=np.concatenate([a.task_of_trial, b.task_of_trial + len(a.coords[dims.TASK])]),
        counts={k: np.concatenate([a.counts[k], b.counts[k]]) for k in a.counts},
    )
    if a.has_trajectory:
        assert b.trial_of_obs is not None
        out.t_obs = np.concatenate([a.t_obs, b.t_obs])
        out.trial_of_obs = np.concatenate([a.trial_of_obs, b.trial_of_obs + a.n_trials])
        out.y = np.concatenate([a.y, b.y])
        out.phase_bounds = np.concatenate([a.phase_bounds, b.phase_bounds])
        out.center = np.concatenate([a.center, b.center])
        out.scale = np.concatenate([a.scale, b.scale])
    return out


def _evidence_words(names: set[str]) -> str:
    """The evidence a task holds, in words: ``direction counts, orientation counts, positions``."""
    words = {COUNTS_DIR: "direction counts", COUNTS_ORI: "orientation counts"}
    words[dims.POSITION] = "positions"
    return ", ".join(words[n] for n in (COUNTS_DIR, COUNTS_ORI, dims.POSITION) if n in names)
