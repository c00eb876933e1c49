"""Model files: one netCDF file per fitted model, verified on reading.

A model file is the :class:`arviz.InferenceData` of the fit written with
``InferenceData.to_netcdf`` (netCDF4/HDF5 groups, no pickle). The attributes of
the ``posterior`` group hold

``mp_config``
    JSON of ``model_config`` and ``sampler_config``;
``mp_vocabulary``
    JSON of the task, phase, direction, orientation and axis labels;
``mp_version``, ``mp_model_type``, ``mp_name``
    package version, model class and model name;
``mp_model_id``
    sha256 of the configuration, version and model type;
``mp_data_hash``
    sha256 of the ``observed_data`` and ``constant_data`` arrays;
``mp_checksum``
    sha256 of every array of every group (values, dims, names).

The file is written to a temporary name and moved into place, so a reader sees
the old file or the complete new one. :func:`load` recomputes and compares every
hash and refuses a mismatching file with :class:`~motionpatterns.errors.ModelFileError`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import ModelFileError
from motionpatterns.io._atomic import atomic_file

if TYPE_CHECKING:
    import arviz as az

    from motionpatterns.model.builder import TaskLibrary

SUFFIX = ".nc"
_ATTRS = (
    "mp_config",
    "mp_vocabulary",
    "mp_version",
    "mp_model_type",
    "mp_name",
    "mp_model_id",
    "mp_data_hash",
    "mp_checksum",
)
_VOCAB_DIMS = (dims.TASK, dims.PHASE, dims.DIRECTION, dims.ORIENTATION, dims.AXIS)


def _canonical(values: np.ndarray) -> tuple[str, bytes]:
    arr = np.asarray(values)
    kind = arr.dtype.kind
    if kind in "OUSa":
        return "str", "\x1f".join(str(v) for v in arr.ravel()).encode()
    if kind == "b":
        return "bool", np.ascontiguousarray(arr, dtype=np.uint8).tobytes()
    if kind in "iu":
        return "int", np.ascontiguousarray(arr.astype(np.int64)).tobytes()
    if kind == "f":
        return "float", np.ascontiguousarray(arr, dtype=np.float64).tobytes()
    if kind == "M":
        return "datetime", np.ascontiguousarray(arr.astype("datetime64[ns]")).tobytes()
    return kind, np.ascontiguousarray(arr).tobytes()


def arrays_digest(groups: Iterable[tuple[str, xr.Dataset]]) -> str:
    """sha256 of the arrays (names, dims, shapes and values) of the given groups."""
    h = hashlib.sha256()
    for gname, ds in sorted(groups, key=lambda g: g[0]):
        h.update(f"<group {gname}>".encode())
        for name in sorted(str(v) for v in ds.variables):
            var = ds.variables[name]
            tag, data = _canonical(var.values)
            h.update(f"{name}|{','.join(map(str, var.dims))}|{var.shape}|{tag}|".encode())
            h.update(data)
    return h.hexdigest()


def _groups(idata: az.InferenceData) -> list[tuple[str, xr.Dataset]]:
    return [(g, idata[g]) for g in idata.groups()]


def data_digest(idata: az.InferenceData) -> str:
    """sha256 of the training data (``observed_data`` and ``constant_data``)."""
    return arrays_digest([(g, idata[g]) for g in ("observed_data", "constant_data")])


def _vocabulary(idata: az.InferenceData) -> dict[str, list[str]]:
    vocab: dict[str, list[str]] = {}
    for g in ("observed_data", "constant_data", "posterior"):
        ds = idata[g]
        for d in _VOCAB_DIMS:
            if d in ds.coords and d not in vocab:
                vocab[d] = [str(v) for v in ds.coords[d].values]
    return vocab


class Groups:
    """The groups of a model file as xarray Datasets, read without ArviZ.

    Recognition needs only the posterior draws and the training data, so a
    library read for classification does not pay for importing ArviZ (seconds);
    :meth:`to_arviz` gives the :class:`arviz.InferenceData` where one is needed
    (plots, diagnostics, new fits). Groups are reached as attributes
    (``groups.posterior``) or items, like an InferenceData.
    """

    def __init__(self, groups: dict[str, xr.Dataset]) -> None:
        self._groups = dict(groups)

    def groups(self) -> list[str]:
        """Names of the groups."""
        return list(self._groups)

    def __getitem__(self, name: str) -> xr.Dataset:
        return self._groups[name]

    def __contains__(self, name: object) -> bool:
        return name in self._groups

    def __getattr__(self, name: str) -> xr.Dataset:
        groups = self.__dict__.get("_groups", {})
        if name in groups:
            return groups[name]
        raise AttributeError(name)

    def to_arviz(self) -> az.InferenceData:
        """The same groups as an :class:`arviz.InferenceData`."""
        import arviz as az

        return az.InferenceData(**self._groups)


def read_groups(path: str | Path) -> Groups:
    """Every group of a netCDF model file, loaded into memory and closed."""
    import netCDF4

    with netCDF4.Dataset(str(path)) as nc:
        names = list(nc.groups)
    out = {}
    for g in names:
        with xr.open_dataset(str(path), group=g, engine="netcdf4") as ds:
            # the encoding read (fixed string widths, chunk sizes) describes this file
            # only: kept, it would cut longer labels and misfit new shapes on the next save
            out[g] = ds.load().drop_encoding()
    return Groups(out)


def model_path(path: str | Path, name: str) -> Path:
    """The file a model is written to: ``path`` itself or ``path/NAME.nc`` for a folder."""
    p = Path(path)
    if p.suffix != SUFFIX:
        return p / f"{name}{SUFFIX}"
    return p


def save(model: TaskLibrary, path: str | Path) -> Path:
    """Write a fitted model to a netCDF file, atomically.

    Parameters
    ----------
    model : TaskLibrary
        A fitted :class:`~motionpatterns.model.TaskLibrary` or
        :class:`~motionpatterns.model.TaskModel`.
    path : str or Path
        A ``.nc`` file, or a folder that receives ``NAME.nc``.

    Returns
    -------
    Path
        The file written.
    """
    from motionpatterns import __version__

    idata = model.idata
    target = model_path(path, model.name)
    import arviz as az

    # arrays are written from their values alone, never with the encoding of a file
    # they were read from (a '<U13' string width would cut a longer task name)
    groups = {g: idata[g].drop_encoding() for g in idata.groups()}
    posterior = groups["posterior"] = idata.posterior.copy().drop_encoding()
    out = az.InferenceData(**groups)
    vocab = _vocabulary(out)
    posterior.attrs.update(
        {
            "mp_config": json.dumps(
                {"model_config": model.model_config, "sampler_config": model.sampler_config},
                sort_keys=True,
            ),
            "mp_vocabulary": json.dumps(vocab, sort_keys=True),
            "mp_version": __version__,
            "mp_model_type": model.model_type,
            "mp_name": model.name,
            "mp_model_id": model.model_id,
            "mp_data_hash": data_digest(out),
            "mp_checksum": arrays_digest(_groups(out)),
        }
    )
    with atomic_file(target) as tmp:
        out.to_netcdf(str(tmp))
    return target


def load(path: str | Path) -> TaskLibrary:
    """Read and verify a model file written by :func:`save`.

    Parameters
    ----------
    path : str or Path
        The ``.nc`` file.

    Returns
    -------
    TaskLibrary
        A :class:`~motionpatterns.model.TaskLibrary` or
        :class:`~motionpatterns.model.TaskModel`, fitted.

    Raises
    ------
    ModelFileError
        When the file is missing, unreadable or truncated, of another package
        version or model type, or when its configuration, data or arrays do not
        match the stored hashes.
    """
    from motionpatterns import __version__
    from motionpatterns.model.builder import TaskLibrary, TaskModel

    p = Path(path)
    if not p.is_file():
        raise ModelFileError(f"{p}: no such model file")
    try:
        idata = read_groups(p)
    except Exception as exc:  # unreadable: truncated, not netCDF, corrupt HDF5
        raise ModelFileError(f"{p}: cannot be read as a model file (truncated?): {exc}") from exc
    for g in ("posterior", "observed_data", "constant_data"):
        if g not in idata.groups():
            raise ModelFileError(f"{p}: group '{g}' is missing")
    attrs = dict(idata.posterior.attrs)
    missing = [a for a in _ATTRS if a not in attrs]
    if missing:
        raise ModelFileError(f"{p}: attribute(s) {missing} missing: not a motionpatterns model")
    if str(attrs["mp_version"]) != __version__:
        raise ModelFileError(
            f"{p}: written by motionpatterns {attrs['mp_version']}, this is {__version__}"
        )
    classes = {c.model_type: c for c in (TaskLibrary, TaskModel)}
    mtype = str(attrs["mp_model_type"])
    if mtype not in classes:
        raise ModelFileError(f"{p}: unknown model type '{mtype}'")
    try:
        config = json.loads(str(attrs["mp_config"]))
        vocab_stored = json.loads(str(attrs["mp_vocabulary"]))
        model = classes[mtype](
            model_config=config["model_config"],
            sampler_config=config["sampler_config"],
            name=str(attrs["mp_name"]),
        )
    except Exception as exc:
        raise ModelFileError(f"{p}: configuration cannot be used: {exc}") from exc
    if model.model_id != str(attrs["mp_model_id"]):
        raise ModelFileError(f"{p}: model id does not match the stored configuration")
    if arrays_digest(_groups(idata)) != str(attrs["mp_checksum"]):
        raise ModelFileError(f"{p}: checksum of the stored arrays does not match (edited file)")
    if data_digest(idata) != str(attrs["mp_data_hash"]):
        raise ModelFileError(f"{p}: training-data hash does not match")
    if _vocabulary(idata) != vocab_stored:
        raise ModelFileError(f"{p}: feature vocabulary does not match the stored arrays")
    try:
        model._restore(idata)
    except Exception as exc:
        raise ModelFileError(f"{p}: stored data cannot be unpacked: {exc}") from exc
    return model
