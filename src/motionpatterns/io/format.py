"""The recording format: one :class:`xarray.Dataset` per trial.

The sensors, their variables, dimensions, units and CSV columns are declared once
here (:data:`SENSORS`); readers, writers, the simulator and the validator all use
this table. See ARCHITECTURE.md for the prose description.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError

FORMAT_VERSION = "1"

#: largest magnitude of a value of a trial (time in seconds, positions, angles, forces):
#: a larger one is a corrupt or misread file, and squares of it would overflow to infinity
MAX_ABS_VALUE = 1e12
#: highest sampling rate of a common timeline (Hz); the sensors record at 60 to 1000 Hz
MAX_RATE_HZ = 10_000.0
#: most samples of one trial's timeline: a longer one is refused rather than allocated
#: (10 million samples are over 23 hours at 120 Hz)
MAX_SAMPLES = 10_000_000


def check_rate_hz(
    value: object, *, path: str | Path | None = None, field: str = "rate_hz"
) -> float:
    """``value`` as a sampling rate in Hz, a number in ``(0, MAX_RATE_HZ]``.

    Raises
    ------
    InputError
        Not a number (a string, a boolean, null), not finite, not positive or
        above :data:`MAX_RATE_HZ`; naming ``path`` and ``field``.
    """
    allowed = f"a number of samples per second in (0, {MAX_RATE_HZ:g}]"
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(f"must be {allowed}, got {value!r}", path=path, field=field)
    rate = float(value)
    if not (math.isfinite(rate) and 0 < rate <= MAX_RATE_HZ):
        raise InputError(f"must be {allowed}, got {value!r}", path=path, field=field)
    return rate


def check_samples(n: int | float, what: str, *, path: str | Path | None = None) -> int:
    """``n`` as an int; InputError naming ``path`` when it exceeds :data:`MAX_SAMPLES`.

    ``what`` says which timeline would have ``n`` samples and why, for the message.
    """
    if not n <= MAX_SAMPLES:
        raise InputError(
            f"{what} would have {float(n):.3g} samples, more than {MAX_SAMPLES:,}",
            path=path,
            field=dims.TIME,
        )
    return int(n)


@dataclass(frozen=True)
class Variable:
    """A data variable of one sensor: its name, the dims after ``time`` and unit."""

    name: str
    dims: tuple[str, ...]
    coords: tuple[tuple[str, ...], ...]
    units: str

    def columns(self) -> list[str]:
        """CSV column names of this variable, in storage order."""
        if not self.dims:
            return [self.name]
        if len(self.dims) == 1:
            return list(self.coords[0])
        return [f"{a}_{b}" for a in self.coords[0] for b in self.coords[1]]


@dataclass(frozen=True)
class Sensor:
    """A physical sensor: one CSV file in a session folder, one or more variables."""

    name: str
    device: str
    variables: tuple[Variable, ...]
    default_rate_hz: float

    @property
    def csv_name(self) -> str:
        return f"{self.name}.csv"

    def columns(self) -> list[str]:
        """All data columns of the sensor's CSV (``time`` excluded)."""
        out: list[str] = []
        if self.name == "fingers":
            # finger-major: thumb_x, thumb_y, thumb_z, thumb_azimuth, ...
            for f in dims.FINGERS:
                out += [f"{f}_{a}" for a in dims.AXES_3D]
                out += [f"{f}_{a}" for a in dims.ANGLES]
            return out
        for v in self.variables:
            out += v.columns()
        return out


SENSORS: dict[str, Sensor] = {
    "fingers": Sensor(
        "fingers",
        "Polhemus Liberty magnetic tracker, one 6-DoF sensor per fingertip",
        (
            Variable(
                dims.FINGER_POSITION, (dims.FINGER, dims.AXIS), (dims.FINGERS, dims.AXES_3D), "in"
            ),
            Variable(
                dims.FINGER_ORIENTATION,
                (dims.FINGER, dims.ANGLE),
                (dims.FINGERS, dims.ANGLES),
                "deg",
            ),
        ),
        240.0,
    ),
    "object": Sensor(
        "object",
        "Polhemus Liberty 6-DoF sensor on the object",
        (
            Variable(dims.OBJECT_POSITION, (dims.AXIS,), (dims.AXES_3D,), "in"),
            Variable(dims.OBJECT_ORIENTATION, (dims.ANGLE,), (dims.ANGLES,), "deg"),
        ),
        240.0,
    ),
    "tactile": Sensor(
        "tactile",
        "TekScan Grip tactile system, force per hand region",
        (Variable(dims.TACTILE_FORCE, (dims.REGION,), (dims.REGIONS,), "N"),),
        100.0,
    ),
    "glove": Sensor(
        "glove",
        "CyberGlove II, 22 bend sensors",
        (Variable(dims.GLOVE_FLEXURE, (dims.JOINT,), (dims.JOINTS,), "deg"),),
        90.0,
    ),
}

#: resolution at which :func:`motionpatterns.io.netcdf.save_trial` packs a variable into
#: 16-bit integers when asked to (``pack=True``; CF ``scale_factor``): far finer than the
#: sensors' noise, and decoded back to floats on load.
RESOLUTION = {
    dims.FINGER_POSITION: 0.001,
    dims.OBJECT_POSITION: 0.001,
    dims.FINGER_ORIENTATION: 0.01,
    dims.OBJECT_ORIENTATION: 0.01,
    dims.TACTILE_FORCE: 0.001,
    dims.GLOVE_FLEXURE: 0.01,
}

#: trial attributes every trial carries
REQUIRED_ATTRS = ("task", "subject", "trial_id", "format_version")


def sensor_of(variable: str) -> Sensor | None:
    """The sensor that records ``variable`` (None for ``position`` and flags)."""
    for s in SENSORS.values():
        if any(v.name == variable for v in s.variables):
            return s
    return None


def sensors_in(ds: xr.Dataset) -> list[str]:
    """Names of the sensors present in a trial, in :data:`SENSORS` order."""
    return [name for name, s in SENSORS.items() if all(v.name in ds.data_vars for v in s.variables)]


def is_position_only(ds: xr.Dataset) -> bool:
    """True for a trial that holds only a ``position`` trajectory (no hand sensors)."""
    return dims.FINGER_POSITION not in ds.data_vars


def hand_position(ds: xr.Dataset) -> xr.DataArray:
    """The hand trajectory of a trial, dims ``(time, axis)``.

    For a multi-sensor trial this is the centroid of the thumb, index and middle
    fingertips (the grasp centre); for a position-only trial it is ``position``.
    """
    if dims.POSITION in ds.data_vars:
        return ds[dims.POSITION]
    if dims.FINGER_POSITION not in ds.data_vars:
        raise InputError(
            "trial has neither 'position' nor 'finger_position'",
            path=ds.attrs.get("source"),
            field=dims.POSITION,
        )
    fp = ds[dims.FINGER_POSITION].sel({dims.FINGER: ["thumb", "index", "middle"]})
    out = fp.mean(dims.FINGER)
    out.attrs = {
        "units": ds[dims.FINGER_POSITION].attrs.get("units", ""),
        "long_name": "hand position (grasp centre)",
    }
    return out.rename("hand_position")


#: trial attribute of a path recorded along one axis: the axes recorded (``"x"``); the
#: trial holds it in the plane, with ``y`` = 0
RECORDED_AXES = "recorded_axes"


def recorded_axes(ds: xr.Dataset) -> int:
    """How many axes of a trial's hand path were recorded: 1 for a path along one axis
    (held in the plane with ``y`` = 0, :func:`position_trial`), else its axes."""
    if ds.attrs.get(RECORDED_AXES) == dims.AXES_2D[0]:
        return 1
    return int(hand_position(ds).sizes[dims.AXIS])


def position_trial(
    time: np.ndarray,
    position: np.ndarray,
    *,
    task: str = "unknown",
    subject: str = "unknown",
    trial_id: str = "0",
    units: str = "",
    source: str | None = None,
) -> xr.Dataset:
    """Build a position-only trial from times (n,) and positions (n, 1, 2 or 3).

    A path recorded along one axis (positions (n,) or (n, 1): a coordinate
    tracked in video, a slider, a joint angle) is a planar path on the ``x``
    axis: it is held with ``y`` = 0 and the attribute ``recorded_axes`` =
    ``"x"``, so that every step of the pipeline reads it as a planar path that
    never leaves its line, and it is written back with its one axis.
    """
    time = np.asarray(time, dtype=float)
    position = np.asarray(position, dtype=float)
    line = position.ndim == 1 or (position.ndim == 2 and position.shape[1] == 1)
    if line:
        position = np.column_stack([position.reshape(-1), np.zeros(position.size)])
    if position.ndim != 2 or position.shape[1] not in (2, 3):
        raise InputError(
            f"position must have shape (n,), (n, 1), (n, 2) or (n, 3), got {position.shape}",
            path=source,
            field=dims.POSITION,
        )
    if time.shape != (position.shape[0],):
        raise InputError(
            f"time has {time.shape[0]} samples but position has {position.shape[0]}",
            path=source,
            field=dims.TIME,
        )
    axes = dims.AXES_3D[: position.shape[1]]
    ds = xr.Dataset(
        {dims.POSITION: ((dims.TIME, dims.AXIS), position, {"units": units})},
        coords={
            dims.TIME: (dims.TIME, time, {"units": "s"}),
            dims.AXIS: list(axes),
        },
        attrs={
            "task": task,
            "subject": subject,
            "trial_id": str(trial_id),
            "format_version": FORMAT_VERSION,
        },
    )
    if source is not None:
        ds.attrs["source"] = str(source)
    if line:
        ds.attrs[RECORDED_AXES] = dims.AXES_2D[0]
    return ds


def _check_time(ds: xr.Dataset, path: str | Path | None) -> None:
    """A trial's time: present, non-empty, finite, strictly increasing and bounded."""
    if dims.TIME not in ds.coords:
        raise InputError("missing time coordinate", path=path, field=dims.TIME)
    t = np.asarray(ds[dims.TIME].values, dtype=float)
    if t.size == 0:
        raise InputError("trial has no samples", path=path, field=dims.TIME)
    if not np.all(np.isfinite(t)):
        raise InputError("time contains NaN or infinity", path=path, field=dims.TIME)
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise InputError("time is not strictly increasing", path=path, field=dims.TIME)
    if np.abs(t).max() > MAX_ABS_VALUE:
        raise InputError(f"time beyond ±{MAX_ABS_VALUE:g} s", path=path, field=dims.TIME)


def _check_sensor_variables(ds: xr.Dataset, path: str | Path | None) -> None:
    """The dims and labelled coordinates of each sensor variable the trial holds."""
    for s in SENSORS.values():
        for v in s.variables:
            if v.name not in ds.data_vars:
                continue
            da = ds[v.name]
            if da.dims != (dims.TIME, *v.dims):
                raise InputError(
                    f"has dims {da.dims}, expected {(dims.TIME, *v.dims)}", path=path, field=v.name
                )
            for d, expected in zip(v.dims, v.coords, strict=True):
                got = tuple(str(c) for c in ds[d].values)
                if got != tuple(expected):
                    raise InputError(
                        f"coordinate '{d}' is {got}, expected {tuple(expected)}",
                        path=path,
                        field=v.name,
                    )


def validate_trial(ds: xr.Dataset, path: str | Path | None = None) -> xr.Dataset:
    """Check that ``ds`` is a trial of this format; return it unchanged.

    Raises
    ------
    InputError
        Naming the file, the variable or attribute and the problem.
    """
    path = path if path is not None else ds.attrs.get("source")
    for a in REQUIRED_ATTRS:
        if a not in ds.attrs:
            raise InputError("missing trial attribute", path=path, field=a)
    _check_time(ds, path)
    for name, var in ds.data_vars.items():
        if var.dtype.kind != "f" or var.size == 0:
            continue
        values = np.asarray(var.values)
        if np.any(np.abs(values) > MAX_ABS_VALUE):
            raise InputError(
                f"infinite value or a magnitude beyond {MAX_ABS_VALUE:g}",
                path=path,
                field=str(name),
            )
    has_pos = dims.POSITION in ds.data_vars
    if not has_pos and dims.FINGER_POSITION not in ds.data_vars:
        raise InputError(
            "trial has neither 'position' nor 'finger_position'", path=path, field=dims.POSITION
        )
    _check_sensor_variables(ds, path)
    if has_pos:
        da = ds[dims.POSITION]
        if da.dims != (dims.TIME, dims.AXIS) or da.sizes[dims.AXIS] not in (2, 3):
            raise InputError(
                f"must have dims (time, axis) with 2 or 3 axes, got {dict(da.sizes)}",
                path=path,
                field=dims.POSITION,
            )
    if RECORDED_AXES in ds.attrs:
        _check_line(ds, path)
    return ds


def _check_line(ds: xr.Dataset, path: str | Path | None) -> None:
    """A trial recorded along one axis: ``recorded_axes`` "x", a planar path with ``y`` = 0."""
    if ds.attrs[RECORDED_AXES] != dims.AXES_2D[0] or dims.POSITION not in ds.data_vars:
        raise InputError(
            f"is {ds.attrs[RECORDED_AXES]!r}; only a position path along 'x' is read so",
            path=path,
            field=RECORDED_AXES,
        )
    pos = ds[dims.POSITION]
    axes = [str(a) for a in pos[dims.AXIS].values]
    if axes != list(dims.AXES_2D) or np.any(pos.sel({dims.AXIS: "y"}).fillna(0.0).values != 0):
        raise InputError(
            "a path recorded along 'x' is held in the plane with y = 0; this one has "
            f"axes {axes} or a y that is not 0",
            path=path,
            field=RECORDED_AXES,
        )
