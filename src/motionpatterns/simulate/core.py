"""Simulated recordings: raw multi-clock sessions and merged trials.

Every random draw comes from :func:`numpy.random.default_rng` seeded by a
:class:`numpy.random.SeedSequence` built from ``(seed, task index, subject,
trial, purpose)``; the subject's style from ``(seed, subject)`` alone. A trial
therefore does not depend on which other trials are generated, and switching a
defect off (``spikes=False``, ...) leaves every other draw unchanged: the
difference between two such sessions is exactly that defect.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.format import FORMAT_VERSION, SENSORS
from motionpatterns.io.session import Session
from motionpatterns.io.truth import phase_truth_variables
from motionpatterns.simulate.geometry import GEOMETRY, Geometry, wrap_deg
from motionpatterns.simulate.motion import SubjectStyle, TrialPlan, build_plan, draw_subject_style
from motionpatterns.simulate.tasks import TASKS

#: computer that records each sensor (sensors on one computer share its clock)
COMPUTERS = {"fingers": "A", "object": "A", "tactile": "B", "glove": "B"}

_STYLE_KEY = 1 << 20
_SENSOR_ORDER = tuple(SENSORS)
_P_PLAN, _P_GRID, _P_CLOCK = 0, 1, 2
_P_TIMING, _P_NOISE, _P_SPIKES, _P_DROPS, _P_NANS = range(5)


@dataclass(frozen=True)
class SimulationOptions:
    """Switches and magnitudes of the simulated defects.

    Attributes
    ----------
    noise : bool
        White sensor noise.
    spikes : bool
        Magnetic-distortion spikes on the tracker streams.
    dropouts : bool
        Missing rows (isolated ones and at most one short burst per stream).
    nans : bool
        Isolated NaN cells.
    jitter : bool
        Timestamp jitter.
    rate_error : bool
        Per-sensor deviation of the sampling rate from its nominal value.
    clock_offsets : bool
        Constant offsets of the sensor clocks from true time (and the NTP error
        of their measured values); without them timestamps are true times.
    warp : bool
        Smooth non-linear time warp of each trial.
    noise_scale : float
        Factor applied to every noise level below.
    position_noise_in, angle_noise_deg, force_noise_n, glove_noise_deg : float
        Standard deviation of the white noise of each kind of channel.
    tactile_threshold_n : float
        Readings of a tactile region up to this force are reported as zero; the
        tactile noise is clipped to plus or minus this value, so an unloaded
        hand reads exactly zero.
    spike_rate : float
        Expected number of spikes per tracker stream and trial (Poisson).
    spike_size_in : (float, float)
        Range of the position offset of a spike.
    drop_prob : float
        Probability that a row is missing (isolated drops).
    burst_prob : float
        Probability that a stream has one burst of 3 to 8 missing rows (always
        spanning less than ``max_gap_s``).
    max_gap_s : float
        Upper bound of the time between two rows around a burst.
    nan_prob : float
        Probability that a row has one NaN cell.
    jitter_s : float
        Standard deviation of the timestamp jitter (clipped at three times it).
    rate_error_max : float
        Relative rate error is drawn uniformly in ``[-rate_error_max, rate_error_max]``.
    ntp_error_s : float
        Standard deviation of the error of each measured clock offset.
    """

    noise: bool = True
    spikes: bool = True
    dropouts: bool = True
    nans: bool = True
    jitter: bool = True
    rate_error: bool = True
    clock_offsets: bool = True
    warp: bool = True
    noise_scale: float = 1.0
    position_noise_in: float = 0.015
    angle_noise_deg: float = 0.3
    force_noise_n: float = 0.02
    glove_noise_deg: float = 0.5
    tactile_threshold_n: float = 0.05
    spike_rate: float = 2.0
    spike_size_in: tuple[float, float] = (0.5, 2.0)
    drop_prob: float = 0.005
    burst_prob: float = 0.3
    max_gap_s: float = 0.06
    nan_prob: float = 0.002
    jitter_s: float = 0.0003
    rate_error_max: float = 0.0005
    ntp_error_s: float = 0.0005

    @classmethod
    def from_kwargs(cls, **options: Any) -> SimulationOptions:
        """Options from keyword arguments; ``options=SimulationOptions(...)`` is a base.

        Raises
        ------
        InputError
            For an unknown option name.
        """
        base = options.pop("options", None) or cls()
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise InputError(
                f"unknown simulation option(s) {unknown}; known: {sorted(names)}", field=unknown[0]
            )
        return replace(base, **options)

    @property
    def clean(self) -> bool:
        """True when no defect at all is simulated."""
        return not (self.noise or self.spikes or self.dropouts or self.nans or self.jitter)


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=tuple(key)))


def _task_index(task: str) -> int:
    if task not in TASKS:
        raise InputError(f"unknown task {task!r}; known: {list(TASKS)}", field="task")
    return list(TASKS).index(task)


def _check_ids(subject: int, trial: int) -> None:
    for name, v in (("subject", subject), ("trial", trial)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
            raise InputError(f"{name} must be an integer >= 1, got {v!r}", field=name)


def subject_style(subject: int, seed: int = 0) -> SubjectStyle:
    """The style of ``subject`` (1-based) for dataset seed ``seed``.

    Subjects 1, 2 and 3 prefer the top, side and top grasp; others draw theirs.
    """
    _check_ids(subject, 1)
    return draw_subject_style(int(subject), _rng(seed, _STYLE_KEY, int(subject)))


def trial_plan(
    task: str,
    subject: int,
    trial: int,
    seed: int,
    *,
    warp: bool = True,
    geometry: Geometry = GEOMETRY,
) -> TrialPlan:
    """The continuous model of one trial (what both simulators sample).

    Parameters
    ----------
    task : str
        A key of :data:`TASKS`.
    subject, trial : int
        1-based subject and trial numbers.
    seed : int
        Dataset seed.
    warp : bool
        Apply the non-linear time warp.
    geometry : Geometry
        Workspace.
    """
    ti = _task_index(task)
    _check_ids(subject, trial)
    style = subject_style(subject, seed)
    rng = _rng(seed, ti, int(subject), int(trial), _P_PLAN)
    return build_plan(TASKS[task], style, rng, geometry=geometry, warp=warp)


def trial_id(task: str, subject: int, trial: int) -> str:
    """Identifier of a trial, e.g. ``"pick_and_place-s1-t03"``."""
    return f"{task}-s{subject}-t{trial:02d}"


# -- noise and defects ----------------------------------------------------------------
def _noise_sd(sensor: str, opts: SimulationOptions) -> np.ndarray:
    """Noise standard deviation of each data column of ``sensor`` (column order)."""
    k = opts.noise_scale
    if sensor == "fingers":
        per = [opts.position_noise_in] * 3 + [opts.angle_noise_deg] * 3
        return k * np.array(per * len(dims.FINGERS))
    if sensor == "object":
        return k * np.array([opts.position_noise_in] * 3 + [opts.angle_noise_deg] * 3)
    if sensor == "tactile":
        return k * np.full(len(dims.REGIONS), opts.force_noise_n)
    return k * np.full(len(dims.JOINTS), opts.glove_noise_deg)


def _columns(sensor: str, sig: dict[str, np.ndarray]) -> np.ndarray:
    """Data of ``sensor`` as an ``(n, n_columns)`` array in ``Sensor.columns()`` order."""
    if sensor == "fingers":
        both = np.concatenate([sig[dims.FINGER_POSITION], sig[dims.FINGER_ORIENTATION]], axis=2)
        return both.reshape(both.shape[0], -1)
    if sensor == "object":
        return np.concatenate([sig[dims.OBJECT_POSITION], sig[dims.OBJECT_ORIENTATION]], axis=1)
    if sensor == "tactile":
        return np.array(sig[dims.TACTILE_FORCE])
    return np.array(sig[dims.GLOVE_FLEXURE])


def _angle_columns(sensor: str) -> np.ndarray:
    cols = SENSORS[sensor].columns()
    return np.array([c.endswith(("_azimuth", "_roll")) for c in cols])


def _add_spikes(
    data: np.ndarray, sensor: str, rng: np.random.Generator, opts: SimulationOptions
) -> int:
    """Add magnetic-distortion spikes in place; return how many."""
    n = data.shape[0]
    n_events = int(rng.poisson(opts.spike_rate))
    n_sensors = len(dims.FINGERS) if sensor == "fingers" else 1
    done = 0
    for _ in range(n_events):
        if n < 10:
            break
        which = int(rng.integers(n_sensors))
        length = int(rng.integers(1, 4))
        i0 = int(rng.integers(2, n - length - 2))
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        offset = direction * rng.uniform(*opts.spike_size_in)
        angles = rng.normal(0.0, 5.0, 3)
        c = 6 * which
        data[i0 : i0 + length, c : c + 3] += offset
        data[i0 : i0 + length, c + 3 : c + 6] += angles
        done += 1
    return done


def _drop_mask(
    n: int, rate_hz: float, rng: np.random.Generator, opts: SimulationOptions
) -> np.ndarray:
    """Boolean mask of the rows to keep (the first and last rows are always kept)."""
    drop = rng.random(n) < opts.drop_prob
    drop[[0, -1]] = False
    # isolated: no two neighbouring drops
    for i in np.flatnonzero(drop):
        if i > 0 and drop[i - 1]:
            drop[i] = False
    want_burst = rng.random() < opts.burst_prob
    longest = min(8, int(np.ceil(opts.max_gap_s * rate_hz - 1.0)) - 1)
    length = int(rng.integers(3, max(longest, 3) + 1))
    if want_burst and longest >= 3 and n > length + 8:
        i0 = int(rng.integers(3, n - length - 3))
        drop[i0 - 1 : i0 + length + 1] = False
        drop[i0 : i0 + length] = True
    return ~drop


def _nan_cells(data: np.ndarray, rng: np.random.Generator, opts: SimulationOptions) -> None:
    n, m = data.shape
    rows = rng.random((n,)) < opts.nan_prob
    rows[[0, -1]] = False
    for i in np.flatnonzero(rows):
        if i > 0 and rows[i - 1]:
            rows[i] = False
    cols = rng.integers(0, m, (n,))
    idx = np.flatnonzero(rows)
    data[idx, cols[idx]] = np.nan


def _finish(sensor: str, data: np.ndarray, opts: SimulationOptions) -> np.ndarray:
    """Sensor-side processing of noisy data: angle wrapping, tactile threshold."""
    if sensor in ("fingers", "object"):
        ang = _angle_columns(sensor)
        data[:, ang] = wrap_deg(data[:, ang])
    if sensor == "tactile":
        data[data <= opts.tactile_threshold_n] = 0.0
    return data


# -- sessions ---------------------------------------------------------------------------
def simulate_session(task: str, subject: int, trial: int, seed: int, **options: Any) -> Session:
    """Raw streams of one simulated trial, each sensor on its own clock.

    Parameters
    ----------
    task : str
        ``"pick_and_place"``, ``"pick_and_lift"`` or ``"push_and_slide"`` (see :data:`TASKS`).
    subject, trial : int
        1-based subject and trial numbers.
    seed : int
        Dataset seed.
    **options
        Fields of :class:`SimulationOptions` (e.g. ``noise=False``, ``spikes=False``,
        ``dropouts=False``, ``nans=False``).

    Returns
    -------
    Session
        ``streams``: one frame per sensor of :data:`SENSORS` with ``time`` (seconds
        on the sensor's clock) and the sensor's columns. ``meta``: ``task``,
        ``subject`` (``"s1"``), ``trial_id``, ``phases_true``, ``clock_offsets_s``
        (offsets as measured by NTP), ``grasp``, ``seed`` and ``duration_s``.

    Notes
    -----
    Trial time 0 is the start message of the server. Each sensor starts
    sampling at a true time drawn in ``[0, 1 / rate)`` and samples until the end
    of the trial; its timestamps are ``true time + clock offset + jitter``.
    """
    opts = SimulationOptions.from_kwargs(**options)
    ti = _task_index(task)
    _check_ids(subject, trial)
    plan = trial_plan(task, subject, trial, seed, warp=opts.warp)
    key = (ti, int(subject), int(trial))
    T = plan.duration_s

    crng = _rng(seed, *key, _P_CLOCK)
    computer_offset = {"A": float(crng.uniform(1.5, 6.0)), "B": float(crng.uniform(-3.0, 3.0))}
    ntp_err = crng.normal(0.0, opts.ntp_error_s, len(_SENSOR_ORDER))

    streams: dict[str, pd.DataFrame] = {}
    measured: dict[str, float] = {}
    for si, name in enumerate(_SENSOR_ORDER):
        sensor = SENSORS[name]
        base = 10 * (si + 1)
        trng = _rng(seed, *key, base + _P_TIMING)
        rate = sensor.default_rate_hz
        start = trng.uniform(0.0, 1.0 / rate)
        err = trng.uniform(-opts.rate_error_max, opts.rate_error_max)
        jit = trng.normal(0.0, opts.jitter_s, int(T * rate * 1.01) + 8)
        actual = rate * (1.0 + err) if opts.rate_error else rate
        n = int(np.floor((T - start) * actual)) + 1
        t_true = start + np.arange(n) / actual
        offset = computer_offset[COMPUTERS[name]] if opts.clock_offsets else 0.0
        stamp = t_true + offset
        if opts.jitter:
            stamp = stamp + np.clip(jit[:n], -3 * opts.jitter_s, 3 * opts.jitter_s)
        measured[name] = float(offset + ntp_err[si]) if opts.clock_offsets else 0.0

        data = _columns(name, plan.evaluate(t_true))
        if opts.noise:
            nrng = _rng(seed, *key, base + _P_NOISE)
            noise = nrng.normal(size=data.shape) * _noise_sd(name, opts)
            if name == "tactile":
                noise = np.clip(noise, -opts.tactile_threshold_n, opts.tactile_threshold_n)
            data = data + noise
        if opts.spikes and name in ("fingers", "object"):
            _add_spikes(data, name, _rng(seed, *key, base + _P_SPIKES), opts)
        data = _finish(name, data, opts)
        if opts.nans:
            _nan_cells(data, _rng(seed, *key, base + _P_NANS), opts)
        keep = np.ones(n, dtype=bool)
        if opts.dropouts:
            keep = _drop_mask(n, rate, _rng(seed, *key, base + _P_DROPS), opts)
        frame = pd.DataFrame(data[keep], columns=sensor.columns())
        frame.insert(0, "time", stamp[keep])
        streams[name] = frame

    meta: dict[str, Any] = {
        "task": task,
        "subject": f"s{subject}",
        "trial_id": trial_id(task, subject, trial),
        "phases_true": plan.phases_true(),
        "clock_offsets_s": measured,
        "grasp": plan.grasp,
        "seed": int(seed),
        "duration_s": float(T),
    }
    return Session(streams=streams, meta=meta)


# -- merged trials -------------------------------------------------------------------------
def _grid_signals(
    plan: TrialPlan, time: np.ndarray, rng: np.random.Generator, opts: SimulationOptions
) -> dict[str, np.ndarray]:
    """Signals of ``plan`` on a regular grid, with white noise when ``opts.noise``."""
    sig = plan.evaluate(time)
    if opts.noise:
        k = opts.noise_scale
        sd = {
            dims.FINGER_POSITION: opts.position_noise_in,
            dims.FINGER_ORIENTATION: opts.angle_noise_deg,
            dims.OBJECT_POSITION: opts.position_noise_in,
            dims.OBJECT_ORIENTATION: opts.angle_noise_deg,
            dims.TACTILE_FORCE: opts.force_noise_n,
            dims.GLOVE_FLEXURE: opts.glove_noise_deg,
        }
        for name in sd:  # fixed order: deterministic draws
            noise = k * sd[name] * rng.normal(size=sig[name].shape)
            if name == dims.TACTILE_FORCE:
                noise = np.clip(noise, -opts.tactile_threshold_n, opts.tactile_threshold_n)
            sig[name] = sig[name] + noise
    for name in (dims.FINGER_ORIENTATION, dims.OBJECT_ORIENTATION):
        a = sig[name]
        a[..., 0] = wrap_deg(a[..., 0])
        a[..., 2] = wrap_deg(a[..., 2])
    f = sig[dims.TACTILE_FORCE]
    f[f <= opts.tactile_threshold_n] = 0.0
    return sig


def simulate_trial(
    task: str, subject: int, trial: int, seed: int, rate_hz: float = 120.0, **options: Any
) -> xr.Dataset:
    """One simulated trial on a regular grid, in the format of :mod:`motionpatterns.io.format`.

    The continuous model of :func:`simulate_session` (same task, subject, trial
    and seed: same motion and the same ``phases_true``) is evaluated directly at
    ``0, 1/rate_hz, ...`` up to the end of the trial, without sensor clocks.

    Parameters
    ----------
    task : str
        A key of :data:`TASKS`.
    subject, trial : int
        1-based subject and trial numbers.
    seed : int
        Dataset seed.
    rate_hz : float
        Rate of the grid.
    **options
        Fields of :class:`SimulationOptions`; only ``noise`` (and the noise
        levels), ``warp`` and ``tactile_threshold_n`` act here: spikes, dropouts,
        NaN cells and clock defects belong to the raw streams.

    Returns
    -------
    xarray.Dataset
        The six sensor variables, ``phase_true``, ``phase_start_true`` and
        ``phase_end_true``; attributes ``task``, ``subject``, ``trial_id``,
        ``format_version``, ``grasp``, ``seed`` and ``duration_s``.
    """
    opts = SimulationOptions.from_kwargs(**options)
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"rate_hz must be positive, got {rate_hz!r}", field="rate_hz")
    ti = _task_index(task)
    _check_ids(subject, trial)
    plan = trial_plan(task, subject, trial, seed, warp=opts.warp)
    T = plan.duration_s
    n = int(np.floor(T * rate_hz + 1e-9)) + 1
    time = np.arange(n) / float(rate_hz)
    sig = _grid_signals(plan, time, _rng(seed, ti, int(subject), int(trial), _P_GRID), opts)

    data_vars: dict[str, Any] = {}
    for sname, sensor in SENSORS.items():
        for v in sensor.variables:
            data_vars[v.name] = (
                (dims.TIME, *v.dims),
                sig[v.name],
                {
                    "units": v.units,
                    "sensor": sname,
                    "native_rate_hz": float(sensor.default_rate_hz),
                    "clock_offset_s": 0.0,
                },
            )
    ds = xr.Dataset(
        data_vars,
        coords={
            dims.TIME: (dims.TIME, time, {"units": "s"}),
            dims.FINGER: list(dims.FINGERS),
            dims.AXIS: list(dims.AXES_3D),
            dims.ANGLE: list(dims.ANGLES),
            dims.REGION: list(dims.REGIONS),
            dims.JOINT: list(dims.JOINTS),
        },
        attrs={
            "task": task,
            "subject": f"s{subject}",
            "trial_id": trial_id(task, subject, trial),
            "format_version": FORMAT_VERSION,
            "grasp": plan.grasp,
            "seed": int(seed),
            "duration_s": float(T),
        },
    )
    for name, da in phase_truth_variables(time, plan.phases_true()).items():
        ds[name] = da
    return ds


# -- data sets ---------------------------------------------------------------------------
def _ids(value: int | Iterable[int], what: str) -> list[int]:
    if isinstance(value, int | np.integer) and not isinstance(value, bool):
        if value < 0:
            raise InputError(f"{what} must be >= 0, got {value}", field=what)
        return list(range(1, int(value) + 1))
    if isinstance(value, bool | float | str) or not isinstance(value, Iterable):
        raise InputError(f"{what} must be a count or a list of numbers, got {value!r}", field=what)
    try:
        out = [int(v) for v in value]
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be whole numbers, got {value!r}", field=what) from exc
    for v in out:
        if v < 1:
            raise InputError(f"{what} must be numbered from 1, got {v}", field=what)
    return out


def _keys(
    tasks: str | Sequence[str] | None, subjects: int | Iterable[int], trials: int | Iterable[int]
) -> list[tuple[str, int, int]]:
    if tasks is None:
        task_list = list(TASKS)
    elif isinstance(tasks, str):
        task_list = [tasks]
    else:
        task_list = list(tasks)
    for t in task_list:
        _task_index(t)
    subj = _ids(subjects, "subjects")
    tri = _ids(trials, "trials")
    return [(t, s, k) for t in task_list for s in subj for k in tri]


def iter_sessions(
    tasks: str | Sequence[str] | None = None,
    subjects: int | Iterable[int] = 3,
    trials: int | Iterable[int] = 7,
    seed: int = 0,
    **options: Any,
) -> Iterator[Session]:
    """Sessions of every (task, subject, trial), task-major then subject then trial.

    Parameters
    ----------
    tasks : str or sequence of str, optional
        Tasks to simulate; all of :data:`TASKS` by default.
    subjects, trials : int or iterable of int
        A count ``n`` (numbers ``1..n``) or explicit 1-based numbers.
    seed : int
        Dataset seed.
    **options
        Passed to :func:`simulate_session`.
    """
    SimulationOptions.from_kwargs(**options)
    for t, s, k in _keys(tasks, subjects, trials):
        yield simulate_session(t, s, k, seed, **options)


def iter_trials(
    tasks: str | Sequence[str] | None = None,
    subjects: int | Iterable[int] = 3,
    trials: int | Iterable[int] = 7,
    seed: int = 0,
    rate_hz: float = 120.0,
    **options: Any,
) -> Iterator[xr.Dataset]:
    """Trials of every (task, subject, trial) from :func:`simulate_trial`, in
    the order of :func:`iter_sessions`."""
    SimulationOptions.from_kwargs(**options)
    for t, s, k in _keys(tasks, subjects, trials):
        yield simulate_trial(t, s, k, seed, rate_hz=rate_hz, **options)


def simulate_dataset(
    tasks: str | Sequence[str] | None = None,
    subjects: int | Iterable[int] = 3,
    trials: int | Iterable[int] = 7,
    seed: int = 0,
    rate_hz: float = 120.0,
    **options: Any,
) -> list[xr.Dataset]:
    """All trials of :func:`iter_trials` as a list (default 3 tasks x 3 subjects x 7 trials)."""
    return list(iter_trials(tasks, subjects, trials, seed, rate_hz=rate_hz, **options))


def simulate_sessions(
    tasks: str | Sequence[str] | None = None,
    subjects: int | Iterable[int] = 3,
    trials: int | Iterable[int] = 7,
    seed: int = 0,
    **options: Any,
) -> list[Session]:
    """All sessions of :func:`iter_sessions` as a list."""
    return list(iter_sessions(tasks, subjects, trials, seed, **options))
