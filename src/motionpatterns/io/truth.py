"""Ground-truth phases of simulated trials, as trial variables and back."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError

#: code of ``phase_true`` for samples outside every phase
NO_PHASE = -1


def _check_phases(phases_true: Sequence[dict[str, Any]]) -> list[tuple[str, float, float]]:
    out: list[tuple[str, float, float]] = []
    if isinstance(phases_true, str | bytes) or not isinstance(phases_true, Sequence):
        raise InputError("must be a list of {name, start, end}", field="phases_true")
    seen: set[str] = set()
    for i, p in enumerate(phases_true):
        if not isinstance(p, dict) or not {"name", "start", "end"} <= set(p):
            raise InputError(f"entry {i} must have name, start and end", field="phases_true")
        name = str(p["name"])
        if not name or any(c.isspace() for c in name):
            raise InputError(f"entry {i}: bad phase name {name!r}", field="phases_true")
        if name in seen:
            raise InputError(f"entry {i}: phase {name!r} appears twice", field="phases_true")
        seen.add(name)
        try:
            start, end = float(p["start"]), float(p["end"])
        except (TypeError, ValueError):
            raise InputError(f"entry {i}: start/end must be numbers", field="phases_true") from None
        if not (math.isfinite(start) and math.isfinite(end)) or end < start:
            raise InputError(
                f"entry {i} ({name}): needs finite start <= end, got {start}, {end}",
                field="phases_true",
            )
        out.append((name, start, end))
    return out


def phase_truth_variables(
    time: np.ndarray, phases_true: Sequence[dict[str, Any]]
) -> dict[str, xr.DataArray]:
    """The ground-truth variables of a trial from its list of true phases.

    Parameters
    ----------
    time : numpy.ndarray
        The trial's time coordinate (seconds, trial start = 0).
    phases_true : list of dict
        ``{"name": str, "start": float, "end": float}`` in seconds, in phase order.
        Names are unique and contain no white space. A sample at time ``t`` belongs
        to the phase with ``start <= t < end`` (the last phase also includes its
        end); where phases overlap the later one in the list wins.

    Returns
    -------
    dict of str to xarray.DataArray
        ``phase_true`` (time,) int16, the index of the phase in ``phases_true``
        (-1 outside every phase), with CF ``flag_values``/``flag_meanings``;
        ``phase_start_true`` and ``phase_end_true`` (phase,) seconds with the
        ``phase`` coordinate holding the names.
    """
    phases = _check_phases(phases_true)
    t = np.asarray(time, dtype=float)
    code = np.full(t.shape, NO_PHASE, dtype=np.int16)
    for k, (_, start, end) in enumerate(phases):
        inside = (t >= start) & (t < end)
        if k == len(phases) - 1:
            inside |= t == end
        code[inside] = k
    names = np.array([p[0] for p in phases], dtype=str)
    phase_coord = {dims.PHASE: (dims.PHASE, names)}
    return {
        dims.PHASE_TRUE: xr.DataArray(
            code,
            dims=(dims.TIME,),
            attrs={
                "long_name": "true phase (index into the phase coordinate, -1: none)",
                "flag_values": np.arange(len(phases), dtype=np.int16),
                "flag_meanings": " ".join(names.tolist()),
            },
        ),
        dims.PHASE_START_TRUE: xr.DataArray(
            np.array([p[1] for p in phases], dtype=float),
            dims=(dims.PHASE,),
            coords=phase_coord,
            attrs={"units": "s", "long_name": "true phase start"},
        ),
        dims.PHASE_END_TRUE: xr.DataArray(
            np.array([p[2] for p in phases], dtype=float),
            dims=(dims.PHASE,),
            coords=phase_coord,
            attrs={"units": "s", "long_name": "true phase end"},
        ),
    }


def phases_from_truth(ds: xr.Dataset) -> list[dict[str, Any]]:
    """The list of true phases ``{"name", "start", "end"}`` of a trial ([] if none).

    Inverse of :func:`phase_truth_variables`: reads ``phase_start_true`` and
    ``phase_end_true`` and the ``phase`` coordinate.
    """
    if dims.PHASE_START_TRUE not in ds.variables or dims.PHASE_END_TRUE not in ds.variables:
        return []
    start = ds[dims.PHASE_START_TRUE]
    end = ds[dims.PHASE_END_TRUE]
    names = [str(n) for n in ds[dims.PHASE].values]
    return [
        {"name": n, "start": float(s), "end": float(e)}
        for n, s, e in zip(names, start.values, end.values, strict=True)
    ]
