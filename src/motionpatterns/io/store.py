"""A corpus store: many trials in one NetCDF-4 file, each read on its own.

A file per trial costs the file system and NetCDF one open per trial, and one
NetCDF group per trial does not scale either: the NetCDF library reads every
group's metadata when a file is opened, so a file of thousands of groups takes
seconds to open and longer to write. A store therefore keeps trials as
*contiguous ragged arrays* (CF conventions, discrete sampling geometries):

- trials with the same *layout* (the same variables with the same dimensions,
  types and attributes, and the same coordinates other than ``time``) share one
  group, ``layout_0``, ``layout_1``, ...;
- in a layout group every variable along ``time`` (``time`` itself included) is
  stored with ``time`` replaced by :data:`~motionpatterns.dims.OBS`, the trials
  one after another; ``row_size(trial)`` (CF's ``sample_dimension``) says how many
  samples each trial has. Variables without ``time`` are stacked along
  ``trial``;
- per trial, the index variables ``trial_id``, ``trial_task``,
  ``trial_subject``, ``trial_order`` (its place in the store) and
  ``trial_attrs`` (the trial's and its variables' attributes as JSON text).

:func:`write_store` streams trials into a store (memory bounded by one trial);
:class:`TrialStore` opens one lazily: only the index is read at open, and
:meth:`TrialStore.read` reads one trial's rows (a few chunk reads), checks it
like every trial read from a file (:func:`~motionpatterns.io.format.validate_trial`)
and returns the trial as it was written.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Final

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io._attrs import check_netcdf_attrs, to_json
from motionpatterns.io.atomic import atomic_file
from motionpatterns.io.format import FORMAT_VERSION, validate_trial

#: root attribute marking a corpus store, its value the store's format version
STORE_MARKER: Final = "motionpatterns_trial_store"
STORE_VERSION: Final = 1
#: per-trial index variables of a layout group
INDEX_VARS: Final = (
    "trial_id",
    "trial_task",
    "trial_subject",
    "trial_attrs",
    "row_size",
    "trial_order",
)
#: samples per chunk along ``obs`` (a trial of a few hundred samples touches one or two)
OBS_CHUNK: Final = 512
#: bytes of HDF5 chunk cache per variable. NetCDF's default, 64 MiB per variable, lets a long
#: write or read keep hundreds of chunks of every variable: a writer of 10,000 trials grew by
#: 650 MiB. A trial touches one or two chunks of a variable, so a few suffice.
CHUNK_CACHE_BYTES: Final = 1 << 20
#: attribute of a stored variable that held booleans (NetCDF has no boolean type)
_BOOL: Final = "motionpatterns_bool"
_LAYOUT: Final = "layout"
_INDEX_NAME: Final = {"trial_id": "trial_id", "task": "trial_task", "subject": "trial_subject"}


def _layout(ds: xr.Dataset) -> str:
    """What trials must share to be stored in one layout group (JSON text)."""
    variables = []
    for name, v in sorted(ds.variables.items(), key=lambda kv: str(kv[0])):
        entry: dict[str, Any] = {
            "name": str(name),
            "dims": [str(d) for d in v.dims],
            "dtype": v.dtype.str if v.dtype.kind not in "OU" else "str",
        }
        if dims.TIME not in v.dims and name in ds.coords:
            entry["values"] = to_json(np.asarray(v.values))
        variables.append(entry)
    return json.dumps(variables, sort_keys=True)


def _check_trial(ds: Any, k: int, path: Path) -> xr.Dataset:
    if not isinstance(ds, xr.Dataset):
        raise InputError(f"trial {k} is a {type(ds).__name__}, not a Dataset", path=path)
    validate_trial(ds)
    if ds[dims.TIME].dims != (dims.TIME,):
        raise InputError("'time' must be a coordinate along 'time'", path=path, field="time")
    problem = check_netcdf_attrs(ds.attrs, "the trial")
    for name, v in ds.variables.items():
        problem = problem or check_netcdf_attrs(v.attrs, f"'{name}'")
        if v.dtype.kind not in "fiub" and dims.TIME in v.dims:
            problem = problem or f"'{name}' along time is of type {v.dtype}, not numeric"
        if dims.TIME in v.dims and v.dims[0] != dims.TIME:
            problem = problem or f"'{name}' does not have 'time' as its first dimension"
        if dims.OBS in v.dims or str(name) in INDEX_VARS:
            problem = problem or f"'{name}' uses a name the store reserves"
    if problem:
        tid = ds.attrs.get("trial_id", k)
        raise InputError(f"trial {tid} cannot be stored: {problem}", path=path)
    return ds


class _Writer:
    """Layout groups of an open NetCDF-4 file, trials appended to them."""

    def __init__(self, nc: Any) -> None:
        self.nc = nc
        self.groups: dict[str, Any] = {}
        self.ids: set[str] = set()
        self.count = 0
        #: per layout group, per variable along time: the samples not written yet
        self.pending: dict[str, dict[str, list[np.ndarray]]] = {}

    def group(self, ds: xr.Dataset) -> Any:
        key = _layout(ds)
        g = self.groups.get(key)
        if g is None:
            g = self.nc.createGroup(f"layout_{len(self.groups)}")
            g.setncattr(_LAYOUT, key)
            g.setncattr("coordinates_of_trial", to_json([str(c) for c in ds.coords]))
            g.createDimension(dims.TRIAL, None)
            g.createDimension(dims.OBS, None)
            for name in (str(d) for d in ds.dims if d != dims.TIME):
                g.createDimension(name, ds.sizes[name])
            for name in ("trial_id", "trial_task", "trial_subject", "trial_attrs"):
                g.createVariable(name, str, (dims.TRIAL,))
            rows = g.createVariable("row_size", "i8", (dims.TRIAL,))
            rows.setncattr("sample_dimension", dims.OBS)
            g.createVariable("trial_order", "i8", (dims.TRIAL,))  # in the whole store
            for var_name, v in ds.variables.items():
                self._define(g, str(var_name), v)
            self.groups[key] = g
        return g

    @staticmethod
    def _define(g: Any, name: str, v: xr.Variable) -> None:
        along_time = dims.TIME in v.dims
        shape = [str(d) for d in v.dims]
        if along_time:
            shape[0] = dims.OBS
        elif name not in v.dims:  # per-trial values; coordinates are stored once
            shape = [dims.TRIAL, *shape]
        if v.dtype.kind in "OU":
            var = g.createVariable(name, str, tuple(shape))
        else:
            dtype = "i1" if v.dtype.kind == "b" else v.dtype
            chunks = None
            if along_time:
                chunks = (OBS_CHUNK, *v.shape[1:])
            elif shape[0] == dims.TRIAL:
                chunks = (64, *v.shape)
            var = g.createVariable(
                name,
                dtype,
                tuple(shape),
                zlib=bool(chunks),
                complevel=4,
                shuffle=True,
                chunksizes=chunks,
                fill_value=False,
            )
            var.set_var_chunk_cache(size=CHUNK_CACHE_BYTES)
            if v.dtype.kind == "b":
                var.setncattr(_BOOL, 1)
        if shape == [str(d) for d in v.dims] and not along_time:
            var[...] = np.asarray(v.values)

    def append(self, ds: xr.Dataset) -> str:
        g = self.group(ds)
        k = len(g.dimensions[dims.TRIAL])
        n = ds.sizes[dims.TIME]
        tid = base = str(ds.attrs.get("trial_id", "") or f"trial_{self.count}")
        suffix = 2
        while tid in self.ids:
            tid, suffix = f"{base}_{suffix}", suffix + 1
        self.ids.add(tid)
        pending = self.pending.setdefault(g.name, {})
        for name, v in ds.variables.items():
            if dims.TIME in v.dims:
                pending.setdefault(str(name), []).append(np.asarray(v.values))
            elif name not in v.dims:
                g[str(name)][k] = np.asarray(v.values)
        g["trial_id"][k] = tid
        g["trial_task"][k] = str(ds.attrs.get("task", ""))
        g["trial_subject"][k] = str(ds.attrs.get("subject", ""))
        g["trial_attrs"][k] = to_json(
            {
                "trial": {**ds.attrs, "trial_id": tid},
                "variables": {str(n): v.attrs for n, v in ds.variables.items() if v.attrs},
            }
        )
        g["row_size"][k] = n
        g["trial_order"][k] = self.count
        self.count += 1
        self.flush(g, final=False)
        return tid

    def flush(self, g: Any, final: bool) -> None:
        """Write the group's pending samples in whole chunks (all of them if ``final``).

        A chunk written part-full is written again, compressed anew, when the next
        trial fills it, and HDF5 does not reuse the space of the old copy: writing
        whole chunks keeps the file the size of its data.
        """
        pending = self.pending.get(g.name, {})
        if not pending:
            return
        held = sum(a.shape[0] for a in pending[dims.TIME])
        upto = held if final else held - held % OBS_CHUNK
        if upto == 0:
            return
        o = len(g.dimensions[dims.OBS])
        for name, parts in pending.items():
            block = np.concatenate(parts) if len(parts) > 1 else parts[0]
            g[name][o : o + upto] = block[:upto]
            pending[name] = [block[upto:]] if upto < held else []
        if upto == held:
            del self.pending[g.name]

    def close(self) -> None:
        for g in self.groups.values():
            self.flush(g, final=True)


def write_store(
    trials: Iterable[xr.Dataset], path: str | Path, *, total: int | None = None
) -> list[str]:
    """Write trials into a corpus store, one after another, atomically.

    Parameters
    ----------
    trials : iterable of xarray.Dataset
        Trials (checked with :func:`~motionpatterns.io.format.validate_trial`),
        consumed one at a time: a generator keeps memory bounded by one trial.
        Every variable along ``time`` must have ``time`` first.
    path : str or Path
        The store file (``.nc``); replaced if it exists, and only once complete.
    total : int, optional
        Number of trials, for the progress bar of the command line.

    Returns
    -------
    list of str
        The trials' ids in the store, in order: their ``trial_id``, with ``_2``,
        ``_3``, ... appended where an id repeats.
    """
    import netCDF4

    from motionpatterns._progress import progress

    path = Path(path)
    ids: list[str] = []
    with atomic_file(path) as tmp:
        nc = netCDF4.Dataset(tmp, "w", format="NETCDF4")
        try:
            nc.setncattr(STORE_MARKER, STORE_VERSION)
            nc.setncattr("format_version", FORMAT_VERSION)
            writer = _Writer(nc)
            for k, ds in enumerate(progress(trials, desc="store", total=total)):
                ids.append(writer.append(_check_trial(ds, k, path)))
            writer.close()
        finally:
            nc.close()
        if not ids:
            raise InputError("no trial to store", path=path)
    return ids


def is_store(path: str | Path) -> bool:
    """Whether ``path`` is a corpus store (reads the root attributes only)."""
    import netCDF4

    try:
        with netCDF4.Dataset(path, "r") as nc:
            return STORE_MARKER in nc.ncattrs()
    except (OSError, RuntimeError):
        return False


class TrialStore:
    """A corpus store opened for reading: its index at once, each trial on demand.

    Parameters
    ----------
    path : str or Path
        A file written by :func:`write_store`.

    Attributes
    ----------
    index : xarray.Dataset
        Along ``trial``, in the store's order: ``trial_id``, ``task``,
        ``subject``, ``n_time`` (samples). Indexed by ``trial_id``.

    Use as a context manager, or :meth:`close` it. One open store serves many
    reads; open one per process (NetCDF handles are not shared between processes).
    """

    def __init__(self, path: str | Path) -> None:
        import netCDF4

        self.path = Path(path)
        if not self.path.is_file():
            raise InputError("no such file", path=self.path)
        try:
            self._nc = netCDF4.Dataset(self.path, "r")
        except (OSError, RuntimeError) as e:
            raise InputError(f"not a NetCDF-4 file, or truncated ({e})", path=self.path) from None
        try:
            self._nc.set_auto_mask(False)
            self._layouts: dict[str, _Layout] = {}
            self.index = self._read_index()
        except InputError:
            self.close()
            raise
        except Exception as e:
            self.close()
            raise InputError(f"not a readable trial store ({e})", path=self.path) from None

    def _read_index(self) -> xr.Dataset:
        nc = self._nc
        version = nc.__dict__.get(STORE_MARKER)
        if version is None:
            raise InputError("not a trial store (no store marker)", path=self.path)
        if int(version) > STORE_VERSION:
            raise InputError(
                f"written by a newer version (store format {version}, "
                f"this one reads up to {STORE_VERSION})",
                path=self.path,
            )
        cols: dict[str, list[Any]] = {n: [] for n in ("trial_id", "task", "subject")}
        where: list[tuple[str, int, int, int]] = []  # (group, row, first sample, samples)
        positions: list[int] = []
        for gname, g in nc.groups.items():
            missing = [v for v in INDEX_VARS if v not in g.variables]
            if missing or dims.OBS not in g.dimensions:
                raise InputError(
                    f"layout group lacks {', '.join(missing) or dims.OBS}",
                    path=self.path,
                    field=gname,
                )
            rows = np.asarray(g["row_size"][:], dtype=np.int64)
            n_obs = len(g.dimensions[dims.OBS])
            if rows.size != len(g.dimensions[dims.TRIAL]) or np.any(rows < 1):
                raise InputError("bad row sizes", path=self.path, field=f"{gname}/row_size")
            if int(rows.sum()) != n_obs:
                raise InputError(
                    f"row sizes add up to {int(rows.sum())} samples, the group has {n_obs}",
                    path=self.path,
                    field=f"{gname}/row_size",
                )
            first = np.concatenate([[0], np.cumsum(rows)[:-1]])
            for name in cols:
                cols[name].extend(str(s) for s in g[_INDEX_NAME[name]][:])
            positions.extend(int(p) for p in g["trial_order"][:])
            where.extend(
                (gname, k, int(f), int(n)) for k, (f, n) in enumerate(zip(first, rows, strict=True))
            )
        if not where:
            raise InputError("the store holds no trial", path=self.path)
        if sorted(positions) != list(range(len(where))):
            raise InputError("bad trial positions", path=self.path, field="trial_order")
        order = np.argsort(positions)
        where = [where[k] for k in order]
        cols = {name: [c[k] for k in order] for name, c in cols.items()}
        ids = cols["trial_id"]
        if len(set(ids)) != len(ids):
            raise InputError("trial ids repeat", path=self.path, field="trial_id")
        self._where = where
        self._position = {tid: k for k, tid in enumerate(ids)}
        index = xr.Dataset(
            {
                "task": (dims.TRIAL, cols["task"]),
                "subject": (dims.TRIAL, cols["subject"]),
                "n_time": (dims.TRIAL, [w[3] for w in where]),
            },
            coords={dims.TRIAL: ids},
        )
        index[dims.TRIAL].attrs["long_name"] = "trial_id"
        return index

    def __len__(self) -> int:
        return len(self._where)

    def __iter__(self) -> Iterator[xr.Dataset]:
        for k in range(len(self)):
            yield self.read(k)

    def __enter__(self) -> TrialStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        nc = getattr(self, "_nc", None)
        if nc is not None and nc.isopen():
            nc.close()

    @property
    def trial_ids(self) -> list[str]:
        return list(self._position)

    def read(self, trial: int | str) -> xr.Dataset:
        """One trial, by position or by ``trial_id``, checked as a trial file is.

        Raises
        ------
        InputError
            An unknown trial (naming it), or stored values that are not a trial
            (naming ``STORE/TRIAL_ID`` and the variable).
        """
        if isinstance(trial, str):
            if trial not in self._position:
                raise InputError(f"no trial {trial!r} in this store", path=self.path)
            trial = self._position[trial]
        k = int(trial)
        if not 0 <= k < len(self._where):
            raise InputError(f"no trial number {k} in this store", path=self.path)
        gname, row, first, n = self._where[k]
        tid = self.trial_ids[k]
        where = self.path / tid
        try:
            ds = self._trial(self._group(gname), row, first, n)
        except InputError:
            raise
        except Exception as e:
            raise InputError(f"stored values are not readable ({e})", path=where) from None
        return validate_trial(ds, path=where)

    def _group(self, name: str) -> _Layout:
        layout = self._layouts.get(name)
        if layout is None:
            layout = self._layouts[name] = _Layout(self._nc.groups[name])
        return layout

    @staticmethod
    def _trial(layout: _Layout, row: int, first: int, n: int) -> xr.Dataset:
        stored = json.loads(str(layout.group["trial_attrs"][row]))
        attrs = stored["variables"]
        variables: dict[str, xr.Variable] = {}
        for name, var in layout.along_time.items():
            values = var[first : first + n]
            if name in layout.booleans:
                values = values.astype(bool)
            shape = (dims.TIME, *var.dimensions[1:])
            variables[name] = xr.Variable(shape, values, attrs.get(name))
        for name, var in layout.per_trial.items():
            values = var[row]
            if name in layout.booleans:
                values = values.astype(bool)
            elif values.dtype.kind == "O":
                values = values.astype(str)
            variables[name] = xr.Variable(var.dimensions[1:], values, attrs.get(name))
        for name, (shape, values) in layout.fixed.items():
            variables[name] = xr.Variable(shape, values, attrs.get(name))
        if dims.TIME not in variables or dims.TIME not in layout.coords:
            raise InputError("no 'time' coordinate", field="time")
        return xr.Dataset(
            {k: v for k, v in variables.items() if k not in layout.coords},
            coords={k: variables[k] for k in layout.coords if k in variables},
            attrs=stored["trial"],
        )


class _Layout:
    """A layout group's variables, sorted by how a trial's values are found."""

    def __init__(self, g: Any) -> None:
        self.group = g
        self.coords = [str(c) for c in json.loads(g.getncattr("coordinates_of_trial"))]
        self.along_time: dict[str, Any] = {}
        self.per_trial: dict[str, Any] = {}
        self.fixed: dict[str, tuple[tuple[str, ...], np.ndarray]] = {}
        self.booleans = {n for n, v in g.variables.items() if _BOOL in v.ncattrs()}
        for name, var in g.variables.items():
            if name in INDEX_VARS:
                continue
            first = var.dimensions[0] if var.dimensions else None
            if first in (dims.OBS, dims.TRIAL):
                var.set_var_chunk_cache(size=CHUNK_CACHE_BYTES)
            if first == dims.OBS:
                self.along_time[name] = var
            elif first == dims.TRIAL:
                self.per_trial[name] = var
            else:  # the same in every trial: read once
                values = np.asarray(var[...])
                values = values.astype(str) if values.dtype.kind == "O" else values
                self.fixed[name] = (tuple(var.dimensions), values)
