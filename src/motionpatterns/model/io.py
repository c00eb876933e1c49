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
    sha256 of every array of every group (values, dims, names);
``mp_format_version``
    the layout of the file (:data:`FORMAT_VERSION`); a file of a newer layout
    is refused.

A NUTS fit stores its draws, not what is derived from them: the sampler's
coordinates in the ``unconstrained_posterior`` group and, in ``posterior``, the
quantities it samples directly (``kappa0_*``, ``conc_mu_*``), all as float32 (the
precision the fit keeps its draws at). :func:`load` derives the rest of the
posterior (``theta_*``, ``base_*``, ``conc_*``, ``traj_*``) with the function
the fit used, so the posterior read back equals the fitted one bit for bit. A
closed-form or merged posterior has no sampler coordinates and is stored whole.

The netCDF bytes are followed by a trailer line of fixed format::

    b"\nMPSHA256 " + 64 lowercase hex digits + b"\n"

the sha256 of every byte before it (netCDF readers ignore bytes after the HDF5
data). :func:`load` checks the trailer before the file is parsed, so a damaged
file never reaches the netCDF library; a file without it (an older version, or
cut short) is refused with the advice to learn the model again.

The file is written to a temporary name and moved into place, so a reader sees
the old file or the complete new one. :func:`load` recomputes and compares every
hash, then checks the values (of the stored draws, and again of the posterior
derived from them): every posterior array finite, at least one chain
and one draw, probabilities in [0, 1] summing to 1, concentrations and spreads
positive, counts non-negative, and the labels of every group those of the
vocabulary. A file that fails is refused with
:class:`~motionpatterns.errors.ModelFileError` naming the file and the problem.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import ModelFileError
from motionpatterns.io.atomic import atomic_file
from motionpatterns.model.data import free_quantities

if TYPE_CHECKING:
    import arviz as az

    from motionpatterns.model.builder import TaskLibrary

SUFFIX = ".nc"
#: groups of a model's InferenceData that are recomputed when asked for, not stored
DERIVED_GROUPS = ("log_likelihood", "prior", "prior_predictive", "posterior_predictive")
#: layout of the model files this version writes and reads (3: a library's feature weight,
#: which older versions would not apply; files of version 2 are read with weight 1)
FORMAT_VERSION = 3
FORMAT_ATTR = "mp_format_version"
_TRAILER_TAG = b"\nMPSHA256 "
_TRAILER_SIZE = len(_TRAILER_TAG) + 64 + 1
_TRAILER = re.compile(re.escape(_TRAILER_TAG) + rb"([0-9a-f]{64})\n")
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_ATTRS = (
    FORMAT_ATTR,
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


def _groups(idata: az.InferenceData | Groups) -> list[tuple[str, xr.Dataset]]:
    return [(g, idata[g]) for g in idata.groups()]


def data_digest(idata: az.InferenceData | Groups) -> str:
    """sha256 of the training data (``observed_data`` and ``constant_data``)."""
    return arrays_digest([(g, idata[g]) for g in ("observed_data", "constant_data")])


def _vocabulary(idata: az.InferenceData | Groups) -> dict[str, list[str]]:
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

        return az.InferenceData(**self._groups)  # type: ignore[arg-type]


def read_groups(path: str | Path, data: bytes | None = None) -> Groups:
    """Every group of a netCDF model file, loaded into memory and closed.

    Parameters
    ----------
    path : str or Path
        The file.
    data : bytes, optional
        The file's bytes, already read (and verified): parsed instead of the
        file, so what is read is what was checked.
    """
    import netCDF4

    out = {}
    if data is None:
        nc = netCDF4.Dataset(str(path))
    else:
        nc = netCDF4.Dataset(str(path), memory=data)
    with nc:
        for g, group in nc.groups.items():
            # loaded while the file is open (which closes with it); the encoding read
            # (fixed string widths, chunk sizes) describes this file only: kept, it
            # would cut longer labels and misfit new shapes on the next save
            ds = xr.open_dataset(xr.backends.NetCDF4DataStore(group))
            out[g] = ds.load().drop_encoding()
    return Groups(out)


def trailer(content: bytes) -> bytes:
    """The trailer line that follows ``content`` in a model file: its sha256."""
    return _TRAILER_TAG + hashlib.sha256(content).hexdigest().encode() + b"\n"


def append_trailer(path: str | Path) -> None:
    """Append the trailer (:func:`trailer` of the whole file so far) to a netCDF file."""
    with open(path, "r+b") as f:
        line = trailer(f.read())
        f.seek(0, os.SEEK_END)
        f.write(line)
        f.flush()
        os.fsync(f.fileno())


def file_trailer(path: str | Path) -> str:
    """The checksum trailer a model file ends with (its content's sha256), unchecked.

    Reads only the end of the file; "" when it has none.
    """
    with open(path, "rb") as f:
        size = f.seek(0, os.SEEK_END)
        f.seek(max(size - _TRAILER_SIZE, 0))
        match = _TRAILER.fullmatch(f.read())
    return match.group(1).decode() if match else ""


def check_trailer(path: str | Path) -> bytes:
    """The bytes of a model file, refused when its trailer is missing or does not match.

    Returns
    -------
    bytes
        The whole file, trailer included.

    Raises
    ------
    ModelFileError
        Naming the file: no trailer (an older version, cut short, not a model
        file) or a digest that differs (damaged or edited).
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ModelFileError(f"{p}: cannot be read: {exc.strerror or exc}") from exc
    match = (
        _TRAILER.fullmatch(data, len(data) - _TRAILER_SIZE) if len(data) > _TRAILER_SIZE else None
    )
    if match is None:
        if data.startswith(_HDF5_SIGNATURE):
            raise ModelFileError(
                f"{p}: no MPSHA256 trailer: cut short, or written by an older "
                "motionpatterns; learn the model again"
            )
        raise ModelFileError(f"{p}: not a motionpatterns model file (no MPSHA256 trailer)")
    digest = hashlib.sha256(memoryview(data)[: len(data) - _TRAILER_SIZE]).hexdigest()
    if digest != match.group(1).decode():
        raise ModelFileError(
            f"{p}: file checksum (MPSHA256 trailer) does not match: damaged or edited file"
        )
    return data


def _labels(ds: xr.Dataset, dim: str) -> list[str]:
    return [str(v) for v in ds.coords[dim].values]


#: posterior variables that are probability vectors over their last dimension
_SIMPLEX = re.compile(r"(theta|base)_(dir|ori)")
#: posterior variables that are strictly positive
_POSITIVE = re.compile(r"(conc|kappa0)_(dir|ori)|.*_sd")


def _check_labels(p: Path, idata: Groups, vocab: dict[str, list[str]]) -> None:
    """Labels of each group's vocabulary and trial coordinates: distinct, as stored."""
    for g in idata.groups():
        ds = idata[g]
        for d in (*_VOCAB_DIMS, dims.TRIAL):
            if d not in ds.coords:
                continue
            labels = _labels(ds, d)
            if len(set(labels)) != len(labels):
                raise ModelFileError(f"{p}: group '{g}': labels of '{d}' repeat: {labels}")
            if d in vocab and labels != list(vocab[d]):
                raise ModelFileError(
                    f"{p}: group '{g}': labels of '{d}' {labels} differ from the "
                    f"vocabulary {vocab[d]}"
                )


def _check_posterior_variable(where: str, name: str, da: xr.DataArray) -> None:
    """One posterior variable: (chain, draw, ...), numeric, finite and in its range."""
    if tuple(da.dims[:2]) != ("chain", "draw"):
        raise ModelFileError(f"{where}: dimensions {da.dims} do not start with chain, draw")
    if da.dtype.kind not in "fiu":
        raise ModelFileError(f"{where}: not numeric ({da.dtype})")
    values = np.asarray(da.values, dtype=float)
    bad = int(np.size(values) - np.count_nonzero(np.isfinite(values)))
    if bad:
        raise ModelFileError(f"{where}: {bad} value(s) are not finite numbers")
    if _SIMPLEX.fullmatch(name):
        if values.ndim < 3 or values.min() < 0.0 or values.max() > 1.0:
            raise ModelFileError(f"{where}: probabilities out of [0, 1]")
        if not np.allclose(values.sum(axis=-1), 1.0, rtol=0.0, atol=1e-6):
            raise ModelFileError(f"{where}: probabilities do not sum to 1")
    elif _POSITIVE.fullmatch(name) and values.size and values.min() <= 0.0:
        raise ModelFileError(f"{where}: values must be positive")


def check_values(path: str | Path, idata: Groups, vocab: dict[str, list[str]]) -> None:
    """Refuse a model whose arrays cannot be a fit, naming the variable.

    Parameters
    ----------
    path : str or Path
        The file, for the message.
    idata : Groups
        Its groups.
    vocab : dict of str to list of str
        The stored vocabulary (``mp_vocabulary``).

    Raises
    ------
    ModelFileError
        No chain or no draw; a posterior variable without the ``chain`` and
        ``draw`` dimensions, not numeric or not finite; a probability vector out
        of [0, 1] or not summing to 1; a concentration or spread that is not
        positive; a negative count; labels of a group that repeat or differ
        from the vocabulary, or tasks of the posterior and of the training data
        that differ.
    """
    p = Path(path)
    _check_labels(p, idata, vocab)
    check_draws(p, idata, "posterior")
    if dims.SAMPLER_GROUP in idata.groups():
        check_draws(p, idata, dims.SAMPLER_GROUP)
    for g in ("observed_data", "constant_data"):
        for name, da in idata[g].data_vars.items():
            if da.dtype.kind not in "fiub":
                raise ModelFileError(f"{p}: {g} variable '{name}': not numeric ({da.dtype})")
            if str(name).startswith(("counts_", "n_")) and da.size and da.values.min() < 0:
                raise ModelFileError(f"{p}: {g} variable '{name}': negative counts")


def check_draws(path: str | Path, idata: Groups, group: str) -> None:
    """Refuse a group of draws that cannot be a fit's, naming the variable.

    At least one chain and one draw; every variable (chain, draw, ...),
    numeric, finite and in its range; the tasks those of the training data.
    Run on the stored groups and again on the posterior derived from them.
    """
    p = Path(path)
    post = idata[group]
    label = "posterior" if group == "posterior" else f"group '{group}'"
    for d in ("chain", "draw"):
        if post.sizes.get(d, 0) < 1:
            raise ModelFileError(f"{p}: the {label} has no {d} (dimension '{d}' is empty)")
    if dims.TASK in idata.constant_data.coords and dims.TASK in post.coords:
        if _labels(post, dims.TASK) != _labels(idata.constant_data, dims.TASK):
            raise ModelFileError(f"{p}: tasks of the {label} and of the training data differ")
    for name, da in post.data_vars.items():
        _check_posterior_variable(f"{p}: {label} variable '{name}'", str(name), da)


def _format_version(path: Path, attrs: dict) -> None:
    """Refuse a file whose layout this version does not know (a newer one)."""
    if FORMAT_ATTR not in attrs:
        return  # reported with the other missing attributes
    raw = attrs[FORMAT_ATTR]
    text = str(np.asarray(raw).item()).strip() if np.size(raw) == 1 else ""
    if not re.fullmatch(r"[0-9]+", text):
        raise ModelFileError(f"{path}: format version {raw!r} is not a whole number")
    version = int(text)
    if version > FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: format version {version} is newer than this motionpatterns reads "
            f"({FORMAT_VERSION}): update motionpatterns"
        )
    if version < 1:
        raise ModelFileError(f"{path}: unknown format version {version}")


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

    idata = model.stored_groups
    target = model_path(path, model.name)
    # arrays are written from their values alone, never with the encoding of a file
    # they were read from (a '<U13' string width would cut a longer task name)
    # the log-likelihood and predictive groups are recomputed when asked for
    groups = {g: idata[g].drop_encoding() for g in idata.groups() if g not in DERIVED_GROUPS}
    posterior = idata["posterior"].copy().drop_encoding()
    float32: tuple[str, ...] = ()
    if dims.SAMPLER_GROUP in groups:
        # a NUTS fit: its draws are stored, at the precision it keeps them
        # (model.deterministics.storage_precision); what is derived from them is not
        posterior = free_quantities(posterior)
        float32 = (dims.SAMPLER_GROUP, "posterior")
    groups["posterior"] = posterior
    out = Groups(groups)
    vocab = _vocabulary(out)
    posterior.attrs.update(
        {
            FORMAT_ATTR: FORMAT_VERSION,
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
    data = netcdf_bytes(out, float32)
    with atomic_file(target) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.write(trailer(data))
            f.flush()
            os.fsync(f.fileno())
    return target


def netcdf_bytes(idata: az.InferenceData | Groups, float32: Sequence[str] = ()) -> bytes:
    """The netCDF-4 file of an InferenceData (one group per group), in memory.

    The file is built in memory and written with one plain write, so a full
    disk is an ordinary :class:`OSError` naming the file rather than a failure
    inside the HDF5 library. The floating-point arrays of the groups named in
    ``float32`` are written as float32. Integer and boolean arrays are
    compressed (zlib); floating-point arrays are not: posterior draws do not
    compress (a 30-task library: 21.3 MB with zlib, 22.3 MB without) and
    inflating them took four fifths of the time to read the file.
    """
    buffer = io.BytesIO()
    with _local_locks():
        _write_groups(idata, buffer, float32)
    return buffer.getvalue()


def _local_locks() -> contextlib.AbstractContextManager[Any]:
    """Within a Dask cluster's worker or client, xarray guards file writes with the
    cluster's locks, keyed by the target: a file in memory has no such key. Writes here
    are in memory and in one thread, so the local scheduler's locks do."""
    if sys.modules.get("dask") is None:  # not imported, or kept out (cli._keep_dask_out)
        return contextlib.nullcontext()
    import dask

    return dask.config.set(scheduler="synchronous")


def _write_groups(
    idata: az.InferenceData | Groups, buffer: io.BytesIO, float32: Sequence[str]
) -> None:
    mode: Literal["w", "a"] = "w"
    for group in idata.groups():
        data = idata[group]
        encoding: dict[str, dict[str, Any]] = {}
        for name, v in data.variables.items():
            if v.dtype.kind in "iub" and v.ndim > 0:
                encoding[str(name)] = {"zlib": True}
            elif v.dtype.kind == "f" and group in float32:
                encoding[str(name)] = {"dtype": "float32"}
        data.to_netcdf(buffer, mode=mode, group=f"/{group}", engine="h5netcdf", encoding=encoding)
        mode = "a"


def load(path: str | Path, classes: Sequence[type[TaskLibrary]]) -> TaskLibrary:
    """Read and verify a model file written by :func:`save`.

    Parameters
    ----------
    path : str or Path
        The ``.nc`` file.
    classes : sequence of classes
        The model classes a file may hold, told apart by their ``model_type``
        (:meth:`motionpatterns.model.TaskLibrary.load` passes its own).

    Returns
    -------
    TaskLibrary
        A :class:`~motionpatterns.model.TaskLibrary` or
        :class:`~motionpatterns.model.TaskModel`, fitted.

    Raises
    ------
    ModelFileError
        When the file is missing, unreadable or truncated, of another package
        version, format version or model type, when its bytes, configuration,
        data or arrays do not match the stored hashes, or when its values cannot
        be a fit (:func:`check_values`).
    """
    from motionpatterns import __version__

    p = Path(path)
    if not p.is_file():
        raise ModelFileError(f"{p}: no such model file")
    data = check_trailer(p)
    try:
        idata = read_groups(p, data)
    except Exception as exc:  # unreadable: truncated, not netCDF, corrupt HDF5
        raise ModelFileError(f"{p}: cannot be read as a model file (truncated?): {exc}") from exc
    for g in ("posterior", "observed_data", "constant_data"):
        if g not in idata.groups():
            raise ModelFileError(f"{p}: group '{g}' is missing")
    attrs = dict(idata.posterior.attrs)
    _format_version(p, attrs)
    missing = [a for a in _ATTRS if a not in attrs]
    if missing:
        raise ModelFileError(f"{p}: attribute(s) {missing} missing: not a motionpatterns model")
    if str(attrs["mp_version"]) != __version__:
        raise ModelFileError(
            f"{p}: written by motionpatterns {attrs['mp_version']}, this is {__version__}"
        )
    by_type = {c.model_type: c for c in classes}
    mtype = str(attrs["mp_model_type"])
    if mtype not in by_type:
        raise ModelFileError(f"{p}: unknown model type '{mtype}'")
    try:
        config = json.loads(str(attrs["mp_config"]))
        vocab_stored = json.loads(str(attrs["mp_vocabulary"]))
        model = by_type[mtype](
            model_config=config["model_config"],
            sampler_config=config["sampler_config"],
            name=str(attrs["mp_name"]),
        )
    except Exception as exc:
        raise ModelFileError(f"{p}: configuration cannot be used: {exc}") from exc
    if model.model_id != str(attrs["mp_model_id"]):
        raise ModelFileError(
            f"{p}: model id does not match the stored configuration (edited, or written with "
            "the settings of another motionpatterns); learn the model again"
        )
    if arrays_digest(_groups(idata)) != str(attrs["mp_checksum"]):
        raise ModelFileError(f"{p}: checksum of the stored arrays does not match (edited file)")
    if data_digest(idata) != str(attrs["mp_data_hash"]):
        raise ModelFileError(f"{p}: training-data hash does not match")
    if _vocabulary(idata) != vocab_stored:
        raise ModelFileError(f"{p}: feature vocabulary does not match the stored arrays")
    check_values(p, idata, vocab_stored)
    try:
        model._restore(idata)
        restored = model._idata
    except Exception as exc:
        raise ModelFileError(f"{p}: stored data cannot be unpacked: {exc}") from exc
    if dims.SAMPLER_GROUP in idata.groups():
        assert isinstance(restored, Groups)
        check_draws(p, restored, "posterior")  # what the stored draws give
    return model
