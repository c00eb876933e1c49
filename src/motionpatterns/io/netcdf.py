"""Trials in NetCDF-4 files: one trial per file, or a set of trials as groups.

Files are written with the ``netcdf4`` engine, under a temporary name in the
target's folder and moved into place when complete. Reading never unpickles.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import xarray as xr

from motionpatterns.errors import InputError
from motionpatterns.io._attrs import check_netcdf_attrs
from motionpatterns.io.atomic import atomic_file
from motionpatterns.io.format import RESOLUTION, validate_trial

ENGINE: Final = "netcdf4"
#: root attribute marking a set of trials of earlier versions (one group per trial)
SET_MARKER = "motionpatterns_trial_set"
_OPEN: dict[str, Any] = {"engine": ENGINE, "decode_times": False, "decode_timedelta": False}


def _check_storable(ds: xr.Dataset, path: Path) -> None:
    problem = check_netcdf_attrs(ds.attrs, "the trial")
    for name, v in ds.variables.items():
        problem = problem or check_netcdf_attrs(v.attrs, f"'{name}'")
    if problem:
        raise InputError(f"cannot be stored in NetCDF: {problem}", path=path)


def _encoding(ds: xr.Dataset, compress: bool, pack: bool) -> dict[str, dict[str, object]]:
    """zlib compression (with byte shuffling) and, with ``pack``, 16-bit CF packing."""
    enc: dict[str, dict[str, object]] = {}
    for name, v in ds.variables.items():
        e: dict[str, object] = {}
        if compress and v.dtype.kind in "fiub" and v.ndim > 0:
            e.update(zlib=True, complevel=4, shuffle=True)
        step = RESOLUTION.get(str(name)) if pack else None
        if step is not None and v.dtype.kind == "f":
            limit = np.iinfo(np.int16).max * step
            if float(np.nanmax(np.abs(v.values), initial=0.0)) < limit:
                e.update(dtype="int16", scale_factor=step, _FillValue=np.iinfo(np.int16).min)
        if e:
            enc[str(name)] = e
    return enc


def save_trial(
    ds: xr.Dataset, path: str | Path, *, compress: bool = True, pack: bool = False
) -> Path:
    """Write one trial to a NetCDF-4 file, atomically.

    Parameters
    ----------
    ds : xarray.Dataset
        A trial (checked with :func:`motionpatterns.io.format.validate_trial`).
    path : str or Path
        The ``.nc`` file; replaced if it exists.
    compress : bool
        Lossless zlib compression of the numeric variables (default True).
    pack : bool
        Store the sensor variables as 16-bit integers at the resolution given by
        :data:`motionpatterns.io.format.RESOLUTION` (CF ``scale_factor``), a
        variable whose range does not fit staying a float. Lossy below that
        resolution; used for the embedded data set. Default False.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    validate_trial(ds)
    _check_storable(ds, path)
    with atomic_file(path) as tmp:
        encoding = _encoding(ds, compress, pack)
        ds.to_netcdf(tmp, engine=ENGINE, format="NETCDF4", encoding=encoding)
    return path


def _check_file(path: Path) -> None:
    if not path.exists():
        raise InputError("no such file", path=path)
    if not path.is_file():
        raise InputError("not a file", path=path)
    if path.stat().st_size == 0:
        raise InputError("empty file", path=path)


def _not_netcdf(path: Path, e: Exception) -> InputError:
    return InputError(f"not a NetCDF-4 file, or truncated ({type(e).__name__}: {e})", path=path)


def load_trial(path: str | Path) -> xr.Dataset:
    """Read one trial written by :func:`save_trial`.

    Raises
    ------
    InputError
        Missing, empty, truncated or non-NetCDF file; a file that holds a set of
        trials; or a dataset that is not a trial (names the missing variable,
        coordinate or attribute).
    """
    path = Path(path)
    _check_file(path)
    try:
        with xr.open_dataset(path, **_OPEN) as f:
            ds = f.load()
    except Exception as e:
        raise _not_netcdf(path, e) from None
    from motionpatterns.io.store import STORE_MARKER

    if SET_MARKER in ds.attrs or STORE_MARKER in ds.attrs:
        raise InputError("holds a set of trials; read it with load_trials", path=path)
    return validate_trial(ds, path=path)


def save_trials(trials: Sequence[xr.Dataset], path: str | Path) -> Path:
    """Write a set of trials (any lengths) to one NetCDF-4 file: a corpus store.

    The file is a :mod:`motionpatterns.io.store` (trials as contiguous ragged
    arrays, each read on its own by :class:`~motionpatterns.io.store.TrialStore`),
    written atomically; trial ids that repeat get ``_2``, ``_3``, ... appended.

    Returns
    -------
    Path
        ``path``.
    """
    from motionpatterns.io.store import write_store

    trials = list(trials)
    write_store(trials, path, total=len(trials))
    return Path(path)


def load_trials(path: str | Path) -> list[xr.Dataset]:
    """Read a set of trials written by :func:`save_trials` (or one trial), in order.

    Also reads the sets of earlier versions, one NetCDF group per trial.

    Raises
    ------
    InputError
        As :func:`load_trial`; a trial that is not one is named as
        ``FILE/TRIAL``.
    """
    from motionpatterns.io.store import TrialStore, is_store

    path = Path(path)
    _check_file(path)
    if is_store(path):
        with TrialStore(path) as store:
            return list(store)
    try:
        tree = xr.open_datatree(path, **_OPEN)
    except Exception as e:
        raise _not_netcdf(path, e) from None
    try:
        if SET_MARKER not in tree.attrs:
            if tree.children:
                order = list(tree.children)
            else:
                return [validate_trial(tree.to_dataset().load(), path=path)]
        else:
            try:
                order = [str(n) for n in json.loads(tree.attrs["trials"])]
            except (KeyError, TypeError, ValueError):
                raise InputError("bad 'trials' attribute", path=path, field="trials") from None
        out = []
        for name in order:
            if name not in tree.children:
                raise InputError("group listed in 'trials' is missing", path=path, field=name)
            ds = tree.children[name].to_dataset(inherit=False).load()
            out.append(validate_trial(ds, path=path / name))
        return out
    except InputError:
        raise
    except Exception as e:
        raise _not_netcdf(path, e) from None
    finally:
        tree.close()
