"""Classification 1:N: beliefs over learned tasks, updated phase by phase (eq. 6).

For every learned task ``g`` the new trial is described in ``g``'s own phases
(segmented with ``g``'s grammar, features as in training). The evidence of phase
``i`` under ``g`` is the posterior predictive probability of the trial's counts
in that phase,

    p(x_i | g) = mean over posterior draws s of DirMult(x_i | n_i, C[s, g, i] * mean(theta[g, i])),

for the direction counts and, where learned, the orientation counts: the
uncertainty of ``theta`` is integrated out by moment matching and that of the
concentration over its draws (:func:`motionpatterns.recognize.core.marginal_alpha`;
averaging ``DirMult(x | conc_s theta_s)`` over raw draws is dominated by the few
draws that favour the trial's rare classes, and beliefs would change with the
draws used). Integrating over the posterior (rather than plugging in a point
estimate) is what keeps the beliefs honest with few demonstrations. Starting
from a uniform prior, the beliefs after step ``k`` multiply the evidence of each
task's phases ``0..k`` and renormalise. Tasks whose grammars have different numbers of phases are
compared step by step on their ``k``-th phase; a task with fewer phases adds
no evidence after its last one.

Each belief comes with an interval that shows how much it rests on the
uncertain parameters: the predictive belief is recomputed under a Bayesian
bootstrap of the posterior draws (Dirichlet(1) weights over the draws,
``n_boot`` replicates), and the interval holds ``credible_mass`` of those
replicates. It is narrow when every plausible parameter value tells the same
story and wide when the belief hinges on a few draws. (The beliefs that each
single draw would give, :func:`motionpatterns.recognize.core.draw_beliefs`, are
nearly always 0 or 1 and say little.)
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, TypeVar, cast

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.frame import SCALED_INVARIANCES
from motionpatterns.pipeline import describe_path, describe_trial, describes_as_path
from motionpatterns.recognize import core
from motionpatterns.recognize.core import DEFAULT_MAX_DRAWS

T = TypeVar("T")

if TYPE_CHECKING:
    from motionpatterns.recognize.library import MotionLibrary

#: dimension of the update steps: the k-th phase of every task, named after those phases
STEP = dims.PHASE
KINDS: tuple[tuple[str, Literal["direction", "orientation"]], ...] = (
    ("dir", "direction"),
    ("ori", "orientation"),
)


@dataclass
class Evidence:
    """Per-draw log-likelihood of each task's phases for one trial."""

    draw_loglik: np.ndarray  #: (draw, step, task)
    counts: dict[str, dict[str, np.ndarray]]  #: task -> kind -> (phase, class) counts
    step_names: list[str]
    tasks: list[str]
    #: evidence kind ("features", "shape") -> (task,) score of the trial (recognize.unknown)
    scores: dict[str, np.ndarray] = field(default_factory=dict)
    partial: bool = False
    #: task -> (mode,) log weight plus log predictive of the trial's shape under each mode
    mode_loglik: dict[str, np.ndarray] = field(default_factory=dict)
    #: task -> ((component, draw, phase) shape log-likelihoods, (component,) mixture weights)
    #: when the shape is part of the evidence (components: modes, times speeds in progress)
    shape_parts: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    #: False when the hand never left its rest position: the evidence is empty
    moved: bool = True


def _kept(library: Any, name: str, key: Any, make: Callable[[], T], *, same: bool = False) -> T:
    """``make()``, kept on the library as ``name`` with ``key`` and made again when the key
    changes: equal keys (``same``: the same object) find it. What a query needs is made
    once per library this way; the objects kept are shared and must not be changed."""
    cache = getattr(library, name, None)
    if cache is not None and (cache[0] is key if same else cache[0] == key):
        return cast(T, cache[1])
    out = make()
    setattr(library, name, (key, out))
    return out


def count_terms_of(
    library: MotionLibrary, max_draws: int | None = DEFAULT_MAX_DRAWS, random_seed: int = 0
) -> dict[str, dict[str, np.ndarray]]:
    """Dirichlet-multinomial parameters of a new trial per task and kind (cached).

    ``task -> kind ("dir", "ori") -> (draw, phase, class)`` in the task's own
    phases: ``theta`` integrated out (:func:`motionpatterns.recognize.core.marginal_alpha`,
    its moments from all posterior draws), one row per draw of the concentration.
    """
    key = (id(library.model_.posterior), max_draws, random_seed)
    return _kept(
        library, "_count_cache", key, lambda: _count_terms(library, max_draws, random_seed)
    )


def _count_terms(
    library: MotionLibrary, max_draws: int | None, random_seed: int
) -> dict[str, dict[str, np.ndarray]]:
    post = library.model_.posterior
    idx = core.draw_indices(post.sizes["chain"] * post.sizes["draw"], max_draws, random_seed)
    kinds = [short for short, _ in KINDS if f"theta_{short}" in post]
    task_at = {str(t): i for i, t in enumerate(post[dims.TASK].values)}
    phase_at = {str(p): i for i, p in enumerate(post[dims.PHASE].values)}
    out: dict[str, dict[str, np.ndarray]] = {t: {} for t in library.tasks}
    for short in kinds:
        # every draw as a row (the order of stacking chain and draw), by position
        order = ("chain", "draw", dims.TASK, dims.PHASE, ...)
        theta = post[f"theta_{short}"].transpose(*order).values
        conc = post[f"conc_{short}"].transpose(*order).values
        theta = theta.reshape(-1, *theta.shape[2:])
        conc = conc.reshape(-1, *conc.shape[2:])[idx]
        for task in library.tasks:
            g, ph = task_at[task], [phase_at[p] for p in library.task_phases_[task]]
            out[task][short] = core.marginal_alpha(theta[:, g][:, ph], conc[:, g][:, ph])
    return out


@dataclass
class CountTables:
    """A library's count predictives, each task's phases stacked one after another.

    ``kinds[short]`` holds the parameters of every task's phases in one
    :class:`~motionpatterns.recognize.core.DirMultTerms`, so that a trial's counts
    are scored under every task in one call; task ``g``'s phases are the rows
    ``start[g]:start[g + 1]`` (a task without a kind has zero counts there,
    which add exactly 0).
    """

    kinds: dict[str, core.DirMultTerms]
    start: NDArray[np.intp]  #: (task + 1,)
    has: dict[str, list[bool]]  #: kind -> (task,) whether the task has that kind


def count_tables_of(
    library: MotionLibrary, max_draws: int | None = DEFAULT_MAX_DRAWS, random_seed: int = 0
) -> CountTables:
    """:func:`count_terms_of` stacked over tasks with their count-free terms evaluated (cached)."""
    alphas = count_terms_of(library, max_draws, random_seed)
    make = functools.partial(_count_tables, library, alphas)
    return _kept(library, "_count_tables", alphas, make, same=True)


def _count_tables(library: MotionLibrary, alphas: dict[str, dict[str, np.ndarray]]) -> CountTables:
    tasks = library.tasks
    sizes = [len(library.task_phases_[t]) for t in tasks]
    start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.intp)
    kinds, has = {}, {}
    for short in dict.fromkeys(k for t in tasks for k in alphas[t]):
        like = next(alphas[t][short] for t in tasks if short in alphas[t])
        parts = [
            alphas[t][short] if short in alphas[t] else np.ones((like.shape[0], n, like.shape[-1]))
            for t, n in zip(tasks, sizes, strict=True)
        ]
        kinds[short] = core.DirMultTerms.of(np.concatenate(parts, axis=1))
        has[short] = [short in alphas[t] for t in tasks]
    return CountTables(kinds, start, has)


def shape_terms_of(
    library: MotionLibrary, max_draws: int | None = DEFAULT_MAX_DRAWS, random_seed: int = 0
):
    """Each task's shape predictive per mode and mode weights (cached on the library)."""
    if not library.model_.packed.has_trajectory or "traj_task_coef" not in library.model_.posterior:
        raise InputError(
            "the library has no trajectory part: learn it with trajectory=True "
            "to use the shape likelihood",
            field="likelihood",
        )
    key = (id(library.model_.posterior), max_draws, random_seed)
    return _kept(
        library,
        "_shape_cache",
        key,
        lambda: {t: library.shape_terms(t, max_draws, random_seed) for t in library.tasks},
    )


def _task_configs(library: MotionLibrary) -> dict[str, tuple[dict[str, Any], str]]:
    """Each task's description settings (:meth:`MotionLibrary.task_config`) and their key.

    Cached on the library (they change only with its fit or its settings); the
    dictionaries are shared by every query and must not be changed.
    """
    import json

    def make() -> dict[str, tuple[dict[str, Any], str]]:
        out = {}
        for task in library.tasks:
            cfg = library.task_config(task)
            out[task] = (cfg, json.dumps(cfg, sort_keys=True, default=str))
        return out

    key = (id(library.model_.posterior), json.dumps(library.config, sort_keys=True, default=str))
    return _kept(library, "_config_cache", key, make)


@dataclass
class QueryView:
    """A trial described in one task's phases, in that task's frame."""

    counts: dict[str, np.ndarray]  #: kind ("dir", "ori") -> (phase, class)
    positions: tuple[np.ndarray, np.ndarray]  #: (time,), (time, axis) of the hand
    phase_start: np.ndarray | None  #: (phase,) seconds; None for a trial in progress
    phase_end: np.ndarray | None
    #: False when the hand never left its rest position (no evidence at all)
    moved: bool = True
    #: a trial in progress: log of the task frame's scale over the common scale of the
    #: tasks' frames (:func:`_common_scale`); 0 for a complete trial, framed by itself
    log_scale: float = 0.0
    #: a trial in progress whose frame was fitted onto the task's mean path: the
    #: invariance of the fit (:meth:`motionpatterns.recognize.shape.ShapeTerms.predictive`)
    fitted: str | None = None
    #: the noise sd (axis,) of :attr:`positions` when known (a trial in progress: its
    #: sensor's, once, in each task's frame); None: measured from them
    sensor_sd: np.ndarray | None = None
    #: a trial in progress under a task with a turn prior (:func:`turn_sd`): what
    #: integrating the turn out adds to its shape evidence (its frame is turned by
    #: the most probable turn, :func:`_turned_partial_frames`)
    turn_added: float = 0.0


def _phase_codes(t: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """The phase of each of times ``t`` (seconds) from the phases' edges (phase + 1,)."""
    return np.searchsorted(edges[1:-1], t, side="right")


def _labels_from_edges(t: np.ndarray, edges: np.ndarray, phases: list[str]) -> xr.DataArray:
    """Per-sample phase codes over times ``t`` from the phases' edges (phase + 1,), seconds."""
    return xr.DataArray(
        _phase_codes(t, edges).astype(np.int16),
        dims=(dims.TIME,),
        coords={dims.TIME: t},
        attrs={
            "flag_values": np.arange(len(phases), dtype=np.int16),
            "flag_meanings": " ".join(phases),
        },
    )


def _label_key(labels: xr.DataArray) -> tuple:
    """Hashable identity of per-sample phase codes: where each phase starts."""
    codes = np.asarray(labels.values)
    change = np.flatnonzero(np.diff(codes)) + 1
    return (str(labels.attrs.get("flag_meanings", "")), *change.tolist(), *codes[change].tolist())


def _has_trajectory(library: MotionLibrary) -> bool:
    """Whether the library learned the tasks' trajectories (the shape evidence)."""
    return bool(library.model_.packed.has_trajectory) and (
        "traj_task_coef" in library.model_.posterior
    )


#: samples of a trial in progress used to fit its frame onto a task's expected path
_FRAME_POINTS = 200


def phase_times(library: MotionLibrary, task: str) -> np.ndarray | None:
    """The timings a trial in progress is read at under a task registered phase by phase.

    Each row holds the seconds from one training trial's first sample to the
    start of each of its phases and to its end
    (:func:`motionpatterns.recognize.shape.warped_times`). None where the task
    was aligned otherwise (its curve is in the trials' clock time, and a trial in
    progress is read at its mean duration's speeds) or its file predates them.
    """
    timing = library.task_timing_[task]
    stored = timing.get("phase_times")
    if stored is None or library.task_align_.get(task) != "phases":
        return None
    out = np.asarray(stored, dtype=float)
    n = len(timing["bounds"])
    if (
        out.ndim != 2
        or out.shape[1] != n
        or not np.isfinite(out).all()
        or np.any(out[:, 0] != 0.0)
        or np.any(np.diff(out, axis=1) < 0)
        or np.any(out[:, -1] <= 0)
    ):
        raise ValueError(
            f"task '{task}': task_timing phase_times must hold rows of {n} non-decreasing "
            "seconds from 0 to a positive duration"
        )
    return out


def _timings(library: MotionLibrary) -> dict[str, np.ndarray | None]:
    """Each task's training timings a trial in progress is read at (None: its mean
    duration's speeds; :func:`partial_times`), kept on the library."""
    from motionpatterns.recognize.shape import warp_rows

    def make() -> dict[str, np.ndarray | None]:
        out: dict[str, np.ndarray | None] = {}
        for task in library.tasks:
            w = phase_times(library, task)
            out[task] = None if w is None else warp_rows(w)
        return out

    key = (
        id(library.model_.posterior),
        tuple(library.tasks),
        tuple(sorted(library.task_align_.items(), key=str)),
    )
    return _kept(library, "_timing_cache", key, make)


def partial_times(
    library: MotionLibrary, task: str, elapsed: np.ndarray, bounds: np.ndarray
) -> np.ndarray:
    """The task's normalised times (timing, point) of instants ``elapsed`` seconds into a
    trial in progress, under each timing the trial is compared at (equally likely).

    A task registered phase by phase holds its curve at its trials' mean phase
    bounds ``bounds``, wherever in time each trial passed them: the timings are
    the training trials' own (:func:`motionpatterns.recognize.shape.warped_times`).
    Otherwise its curve is in its trials' clock time, read at its mean duration
    at each of the speeds of :func:`motionpatterns.recognize.shape.time_scales`.
    """
    from motionpatterns.recognize.shape import time_scales, warped_times

    rows = _timings(library)[task]
    if rows is not None:
        return warped_times(elapsed, rows, bounds)
    timing = library.task_timing_[task]
    scales = time_scales(timing.get("log_duration_sd", 0.0))
    e = np.asarray(elapsed, dtype=float)
    return np.minimum(e[None, :] / (scales[:, None] * float(timing["duration"])), 1.0)


@dataclass(frozen=True)
class _TurnJob:
    """What turning the frame of a trial in progress needs (:func:`_turned_partial_frames`)."""

    terms: Any  #: the task's first mode (:class:`~motionpatterns.recognize.shape.ShapeTerms`)
    samples: np.ndarray  #: (point, axis) the trial's samples the frame was fitted on
    target: np.ndarray  #: (point, axis) the task's mean path at the same instants
    rows: np.ndarray  #: (point, basis) the basis there
    times: np.ndarray  #: (point,) the samples' times
    sd: float  #: the turn prior's sd, degrees


def _partial_frame(
    library: MotionLibrary, task: str, path: tuple[np.ndarray, np.ndarray], invariance: str
) -> tuple[Any, _TurnJob | None]:
    """The frame of a trial in progress for one task (:func:`motionpatterns.frame.fit_transform`),
    and what turning it needs where the task has a turn prior (else None).

    ``path`` is the sample times (time,) and hand positions (time, axis) of its moving part.

    The trial's own centroid and size are not yet those of its motion, so the
    transform within the task's invariance that best takes its samples onto the
    task's expected path at the same instants is used, at the speed (of those the
    shape evidence averages over) and, for a task of several modes, on the mode's
    path where the fit is closest in the recorded units.
    The shape evidence then carries the frame's Jacobian (:func:`_log_scale`).
    Without a learned trajectory, the frame of the part seen so far. A task with a
    turn prior (:func:`turn_sd`) has the frame turned by the most probable turn
    afterwards, every task's at once (:func:`_turned_partial_frames`).
    """
    return _fitted_frames(library, [task], path, invariance)[task]


def _fitted_frames(
    library: MotionLibrary,
    tasks: Sequence[str],
    path: tuple[np.ndarray, np.ndarray],
    invariance: str,
) -> dict[str, tuple[Any, _TurnJob | None]]:
    """:func:`_partial_frame` of every task in ``tasks`` (one moving part, one invariance),
    the transforms onto every task's, mode's and speed's path fitted in one pass."""
    from motionpatterns.frame import Frame, fit_transform_arrays, path_frame
    from motionpatterns.model import basis as _basis

    t, pos = path
    if invariance == "absolute":
        return {task: (Frame.identity(pos.shape[-1]), None) for task in tasks}
    if not _has_trajectory(library):
        return {task: (path_frame(pos, invariance, t), None) for task in tasks}
    pick = np.unique(np.linspace(0, t.size - 1, min(t.size, _FRAME_POINTS)).round().astype(int))
    samples = pos[pick]
    # the trial's speed is unknown, and its mode: the frame of the speed (of those the shape
    # evidence averages over) and mode at which the task's path fits the samples best
    parts, targets = [], []
    for task in tasks:
        modes = shape_terms_of(library)[task][0]
        u = partial_times(library, task, t[pick] - t[0], modes[0].bounds)  # (timing, point)
        n_u = u.shape[0]
        # (timing x point, basis)
        design = _basis.design(u.ravel(), modes[0].edges, modes[0].continuity)
        for terms in modes:  # (timing, point, axis) each
            targets.append((design @ terms.mean_coef().T).reshape(n_u, pick.size, -1))
        parts.append((task, modes, design.reshape(n_u, pick.size, -1)))
    y = np.concatenate(targets)  # (mode x scale of every task, point, axis)
    center, scale, rotation = fit_transform_arrays(samples, y, invariance)
    # compared in the recorded units: in the frame's own, a speed whose path covers less
    # would win by shrinking the samples
    moved = ((samples - center[:, None, :]) @ np.swapaxes(rotation, -1, -2)) / scale[:, None, None]
    err = np.mean(np.sum((moved - y) ** 2, axis=-1), axis=-1) * scale**2
    out: dict[str, tuple[Any, _TurnJob | None]] = {}
    first = 0
    for task, modes, rows in parts:
        n_scales = rows.shape[0]
        i = first + int(np.argmin(err[first : first + len(modes) * n_scales]))
        m, k = divmod(i - first, n_scales)
        first += len(modes) * n_scales
        best = Frame(invariance, center[i], float(scale[i]), np.array(rotation[i]))
        sd = turn_sd(library, task)
        job = None if sd <= 0 else _TurnJob(modes[m], samples, y[i], rows[k], t[pick], sd)
        out[task] = (best, job)
    return out


def _turned_partial_frames(
    library: MotionLibrary, jobs: dict[str, tuple[Any, _TurnJob]]
) -> dict[str, tuple[Any, float]]:
    """Trials in progress's frames (:func:`_partial_frame`) turned by the most probable turn
    under each task's prior, and what integrating the turn out adds to each task's evidence.

    Each fitted frame takes its job's samples near the task's mean path (its
    ``target``). The turn is about the target's centroid
    (:func:`~motionpatterns.recognize.shape.turn_laplace`, every task's at once,
    with the predictive's spread there and the points weighted as much in all
    as the shape evidence's points read so far). A frame fitted without the
    turn shrinks a turned trial (the least-squares scale falls with the cosine
    of the turn), so the size and place are fitted again once turned, and the
    turn is then found anew at that size.
    """
    from motionpatterns.frame import fit_transform
    from motionpatterns.recognize.shape import DEFAULT_POINTS_PER_PHASE as k_shape
    from motionpatterns.recognize.shape import surrogate_variance, turn_laplace

    tasks = list(jobs)
    spacing = _reading_spacing(library)
    centre, var, weight = {}, [], []
    for task in tasks:
        job = jobs[task][1]
        centre[task] = job.target.mean(axis=0)
        spread = job.terms.spread @ job.rows.T  # (row, axis, point)
        scale_sq = (spread**2).sum(axis=0).T + job.terms.noise_sd**2
        var.append(surrogate_variance(scale_sq, job.terms.nu))
        read = (job.times[-1] - job.times[0]) / spacing  # points so far
        weight.append(np.full(job.samples.shape[0], read / k_shape / job.samples.shape[0]))
    sizes = [jobs[t][1].samples.shape[0] for t in tasks]
    start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.intp)
    target = np.concatenate([jobs[t][1].target - centre[t] for t in tasks])
    var_, weight_ = np.concatenate(var), np.concatenate(weight)
    sd = np.radians([jobs[t][1].sd for t in tasks])

    def most_probable(frames: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        x = np.concatenate([frames[t].apply(jobs[t][1].samples) - centre[t] for t in tasks])
        return turn_laplace(x, target, var_, weight_, start, sd)

    first, _ = most_probable({t: jobs[t][0] for t in tasks})
    sized = {}
    for k, task in enumerate(tasks):
        frame, job = jobs[task]
        turned = frame.turned(float(first[k]), centre[task])
        refit = fit_transform(turned.apply(job.samples), job.target, frame.invariance)
        sized[task] = turned.then(refit).turned(-float(first[k]), centre[task])
    theta, added = most_probable(sized)
    return {
        t: (sized[t].turned(float(theta[k]), centre[t]), float(added[k]))
        for k, t in enumerate(tasks)
    }


#: points of a task's mean curve a trial is aligned to when its own phases cannot be found
_ALIGN_POINTS = 100


def phases_by_alignment(
    library: MotionLibrary, task: str, framed: xr.Dataset
) -> tuple[xr.DataArray, np.ndarray, np.ndarray]:
    """A trial's phases placed by DTW onto the task's mean curve (its sensors are missing).

    A task learned with a phase grammar cuts its trials at sensor events (touch,
    lift-off, ...). A trial that lacks a sensor the grammar needs (no tactile or
    object tracker) can only be cut kinematically, and those cuts are not the
    task's phases. Instead the hand path is aligned with DTW to the task's mean
    curve, as the training trials were aligned to their reference (z-scored per
    axis), and each of the task's phase bounds (in normalised time) is placed at
    the first sample matched to it.

    Returns
    -------
    (phase codes over time, phase start (phase,), phase end (phase,) in seconds)
    """
    from motionpatterns.align.core import normalise, warping_path
    from motionpatterns.io.format import hand_position
    from motionpatterns.model import basis as _basis

    terms = shape_terms_of(library)[task][0][0]
    grid = np.linspace(0.0, 1.0, _ALIGN_POINTS)
    ref = (terms.mean_coef() @ _basis.design(grid, terms.edges, terms.continuity).T).T
    pos = hand_position(framed).transpose(dims.TIME, ...).values
    x, y = normalise([pos, ref])
    path, _ = warping_path(x, y)  # (step, 2): (trial sample, reference index)
    t = np.asarray(framed[dims.TIME].values, dtype=float)
    bounds = np.asarray(library.task_timing_[task]["bounds"], dtype=float)
    inner = []
    for b in bounds[1:-1]:
        j = int(np.clip(round(b * (_ALIGN_POINTS - 1)), 0, _ALIGN_POINTS - 1))
        inner.append(t[int(path[path[:, 1] >= j, 0].min())])
    edges = np.maximum.accumulate(np.array([t[0], *inner, t[-1]]))
    labels = _labels_from_edges(t, edges, library.task_phases_[task])
    return labels, edges[:-1].copy(), edges[1:].copy()


def _partial_frames(
    library: MotionLibrary, trial: xr.Dataset
) -> dict[str, tuple[Any, Any, tuple[np.ndarray, np.ndarray] | None, float]]:
    """Per task, a trial in progress cut at its motion onset (None: no motion yet), its frame,
    the sample times (time,) and hand positions (time, axis) of that moving part, and what
    integrating a turn out adds to its evidence (:func:`_partial_frame`)."""
    from motionpatterns.frame import trim_rest
    from motionpatterns.io.format import hand_position
    from motionpatterns.pipeline import trim_setting

    moving: dict[bool, Any] = {}
    paths: dict[bool, tuple[np.ndarray, np.ndarray]] = {}
    out: dict[str, tuple[Any, Any, tuple[np.ndarray, np.ndarray] | None, float]] = {}
    jobs: dict[str, tuple[Any, _TurnJob]] = {}
    configs = _task_configs(library)
    alike: dict[tuple[bool, str], list[str]] = {}  # tasks framed from one moving part alike
    trims: dict[str, bool] = {}
    for task in library.tasks:
        cfg = configs[task][0]
        trim = trims[task] = trim_setting(cfg, trial)
        if trim not in moving:
            m = moving[trim] = trim_rest(trial, end=False) if trim else trial
            if m is not None:
                hand = hand_position(m).transpose(dims.TIME, ...)
                paths[trim] = (np.asarray(m[dims.TIME].values, dtype=float), hand.values)
        if moving[trim] is not None:
            alike.setdefault((trim, cfg["frame"]["invariance"]), []).append(task)
    frames: dict[str, tuple[Any, _TurnJob | None]] = {}
    for (trim, invariance), tasks in alike.items():
        frames.update(_fitted_frames(library, tasks, paths[trim], invariance))
    for task, trim in trims.items():
        frame, job = frames.get(task, (None, None))
        if job is not None:
            jobs[task] = (frame, job)
        out[task] = (moving[trim], frame, paths.get(trim), 0.0)
    if jobs:
        for task, (frame, added) in _turned_partial_frames(library, jobs).items():
            out[task] = (out[task][0], frame, out[task][2], added)
    return out


def _common_scale(frames: dict[str, tuple[Any, Any, Any, float]]):
    """One scale for the steps of a trial in progress: the geometric mean of the tasks' scales.

    None when no task's frame scales (no task is invariant to size).
    """
    from motionpatterns.frame import Frame

    scaled = [
        f for _, f, _, _ in frames.values() if f is not None and f.invariance in SCALED_INVARIANCES
    ]
    if not scaled:
        return None
    ndim = scaled[0].center.size
    scale = float(np.exp(np.mean(np.log([f.scale for f in scaled]))))
    return Frame("translation+scale", np.zeros(ndim), scale, np.eye(ndim))


def _still_view(phases: list[str], trial: xr.Dataset) -> QueryView:
    """A trial whose hand never moved: no steps in any phase, no positions."""
    from motionpatterns.features.core import ORIENTATIONS, direction_vocabulary
    from motionpatterns.io.format import hand_position, is_position_only

    ndim = hand_position(trial).sizes[dims.AXIS]
    counts = {"dir": np.zeros((len(phases), len(direction_vocabulary(ndim))))}
    if not is_position_only(trial):
        counts["ori"] = np.zeros((len(phases), len(ORIENTATIONS)))
    empty = (np.zeros(0), np.zeros((0, ndim)))
    return QueryView(counts, empty, None, None, moved=False)


def _kind_of_library(library: MotionLibrary) -> tuple[bool, int]:
    """Whether the library's tasks were learned from position-only trials, and their axes."""
    from motionpatterns.features.core import direction_vocabulary

    packed = library.model_.packed
    if dims.AXIS in packed.coords:
        ndim = len(packed.coords[dims.AXIS])
    else:
        n_classes = len(packed.coords[dims.DIRECTION])
        ndim = 2 if n_classes == len(direction_vocabulary(2)) else 3
    return "ori" not in packed.counts, ndim


def _describe_kind(position_only: bool, ndim: int) -> str:
    return f"{ndim}-D position-only" if position_only else "multi-sensor"


def check_query(library: MotionLibrary, trial: xr.Dataset) -> None:
    """InputError naming the trial's file when it is not of the kind the library learned.

    A position-only trial is classified against tasks learned from position-only
    trials with as many axes (2-D or 3-D; a path along one axis is a planar one,
    :func:`motionpatterns.io.format.position_trial`), a multi-sensor trial
    against tasks learned from multi-sensor trials.
    """
    from motionpatterns.io.format import hand_position, is_position_only, recorded_axes

    library._require_fit()
    lib_position_only, lib_ndim = _kind_of_library(library)
    position_only = is_position_only(trial)
    ndim = int(hand_position(trial).sizes[dims.AXIS])
    if position_only == lib_position_only and (ndim == lib_ndim or not position_only):
        return
    kind = _describe_kind(position_only, ndim)
    if position_only and recorded_axes(trial) == 1:
        kind = "1-D position-only (held in the plane)"
    raise InputError(
        f"a {kind} trial; the library's tasks "
        f"({', '.join(library.tasks)}) were learned from "
        f"{_describe_kind(lib_position_only, lib_ndim)} trials and classify only those",
        path=trial.attrs.get("source"),
        field=dims.AXIS if position_only == lib_position_only else None,
    )


def describe_query(
    library: MotionLibrary, trial: xr.Dataset, *, partial: bool = False
) -> dict[str, QueryView]:
    """The trial described in each task's phases and frame.

    A complete trial is cut to its motion, put in each task's frame and
    segmented with each task's phase settings, as its training trials were
    (:func:`motionpatterns.pipeline.prepare_trial`). A trial in progress
    (``partial``) cannot be segmented (its end is unknown): rest before its
    motion is cut, its frame is fitted per task (:func:`_partial_frame`), its
    phases are placed by the task's mean timing from the motion's onset, and a
    position-only trial's direction classes are taken about the task's mean end
    point instead of the trial's own last point. A trial whose hand never moved
    gets views without steps (``moved`` False).

    Raises
    ------
    InputError
        A trial of another kind than the library's (:func:`check_query`).
    """
    from motionpatterns.io.format import hand_position

    check_query(library, trial)
    out: dict[str, QueryView] = {}
    done: dict[Any, Any] = {}  # tasks described alike share one description
    frames = None  # a trial in progress: per task, its moving part and frame
    common = None  # ... and the scale its steps are counted on
    configs = _task_configs(library)
    # a complete trial of positions alone is described in NumPy (pipeline.describe_path)
    as_path = not partial and describes_as_path(trial)
    for task in library.tasks:
        phases = library.task_phases_[task]
        cfg, base = configs[task]
        start: np.ndarray | None
        end: np.ndarray | None
        key: str | tuple[str, str]
        if partial:
            if frames is None:
                frames = _partial_frames(library, trial)
                common = _common_scale(frames)
            view = _describe_partial(library, trial, task, cfg, frames[task], common, done)
            out[task] = _still_view(phases, trial) if view is None else view
            continue
        if as_path:
            out[task] = _path_view(trial, phases, cfg, base, done)
            continue
        whole = _describe_complete(library, trial, task, cfg, base, done)
        if whole is None:
            out[task] = _still_view(phases, trial)
            continue
        framed, feats, labels, start, end, key = whole
        # a complete trial's framed positions and phase codes are shared by every task of
        # its description key
        lkey = ("label key", key)
        if lkey not in done:
            done[lkey] = _label_key(labels)
        ckey = (key, done[lkey], tuple(phases))
        if ckey not in done:
            done[ckey] = _view_counts(feats, labels, phases)
        counts = done[ckey]
        pkey = ("positions", key)
        if pkey not in done:
            pos = hand_position(framed).transpose(dims.TIME, ...)
            times = np.asarray(framed[dims.TIME].values, dtype=float)
            done[pkey] = (times, np.asarray(pos.values, dtype=float))
        out[task] = QueryView(counts, done[pkey], start, end)
    return out


def _path_view(
    trial: xr.Dataset, phases: list[str], cfg: dict[str, Any], base: str, done: dict[Any, Any]
) -> QueryView:
    """A complete position-only trial in a task's phases and frame (:func:`describe_path`).

    Descriptions are shared through ``done`` by ``base`` (the settings' key), as
    :func:`_describe_complete` shares them, and with them their positions' arrays.
    """
    if base not in done:
        done[base] = describe_path(trial, cfg, shared=done.setdefault("steps", {}))
    d = done[base]
    if d is None:
        return _still_view(phases, trial)
    ckey = ("path counts", base, tuple(phases))
    if ckey not in done:
        done[ckey] = ({"dir": d.counts(phases).astype(float)}, *d.bounds(phases))
    counts, start, end = done[ckey]
    return QueryView(counts, (d.times, d.positions), start, end)


def _log_scale(frame: Any, common: Any) -> float:
    """Log of a task's frame scale over the common scale (a trial in progress), else 0.

    A trial in progress is put in a frame of its own per task, so the tasks read
    its positions in different units: the density of the positions as recorded
    is the density in the task's frame divided by ``scale ** n_axis`` per point.
    Relative to the common scale, so that it does not depend on the trial's units.
    """
    if frame is None or common is None or frame.invariance not in SCALED_INVARIANCES:
        return 0.0
    return float(np.log(frame.scale / common.scale))


def _describe_partial(
    library: MotionLibrary,
    trial: xr.Dataset,
    task: str,
    cfg: dict[str, Any],
    moving_frame: tuple[Any, Any, tuple[np.ndarray, np.ndarray] | None, float],
    common: Any,
    done: dict[Any, Any],
) -> QueryView | None:
    """A trial in progress in ``task``'s phases and frame; None when its hand never moved.

    ``moving_frame`` is its moving part, the task's frame and the part's hand path
    (:func:`_partial_frames`),
    ``common`` the scale its steps are counted on (:func:`_common_scale`). The
    steps (:func:`motionpatterns.features.trial_features`) are computed once per
    moving part, frame and feature settings and shared through ``done``; each
    task then classes them about its own origin and places them in its phases,
    in NumPy.
    """
    import json

    from motionpatterns.features import core as fcore
    from motionpatterns.io.format import is_position_only

    phases = library.task_phases_[task]
    timing = library.task_timing_[task]
    moving, frame, path, turn_added = moving_frame
    if moving is None or path is None:
        return None
    times, hand = path
    f = cfg["features"]
    origin = f["origin"]
    if is_position_only(trial) and origin in (None, "end"):
        origin = np.asarray(timing["end"], dtype=float)
    elif origin is None:  # the default of trial_features for multi-sensor trials
        origin = "tracker"
    counted = frame
    if frame.invariance in SCALED_INVARIANCES:
        # the steps are counted on one scale for every task (the number of steps
        # depends on it, and each task must score the same steps); their classes
        # are taken about where this task expects the motion to end
        counted = common
        if isinstance(origin, np.ndarray):
            origin = common.apply(frame.invert(origin))
    key = ("partial steps", id(moving), json.dumps([f, counted.to_dict()], sort_keys=True))
    if key not in done:
        done[key] = _partial_steps(moving, counted, f)
    steps = done[key]
    # phases by the task's mean timing from the motion's onset
    edges = times[0] + np.asarray(timing["time_bounds"], dtype=float) * float(timing["duration"])
    phase = _phase_codes(times, edges)[steps.nearest]
    codes = fcore.classify_steps(
        steps.points,
        fcore.resolve_origin(origin, steps.path),
        f["system"],
        dead_zone=steps.dead_zone,
    )
    cls = fcore.code_index(codes, steps.dir_values)
    counts = {"dir": fcore.count_classes(phase, cls, len(phases), steps.dir_values.size)}
    if steps.ori_index is not None:
        counts["ori"] = fcore.count_classes(phase, steps.ori_index, len(phases), steps.n_ori)
    counts = {k: v.astype(float) for k, v in counts.items()}
    positions = (times, frame.apply(hand))  # the shape is read in the task's frame
    fitted = None
    if frame.invariance != "absolute" and _has_trajectory(library):
        fitted = frame.invariance
    # the sensor's noise in the task's frame: measured once per turn, then scaled
    nkey = ("noise", id(hand), frame.rotation.tobytes())
    if nkey not in done:
        done[nkey] = fcore.noise_sd(hand @ frame.rotation.T)
    return QueryView(
        counts,
        positions,
        None,
        None,
        log_scale=_log_scale(frame, common),
        fitted=fitted,
        sensor_sd=done[nkey] / frame.scale,
        turn_added=turn_added,
    )


@dataclass(frozen=True)
class _PartialSteps:
    """The arc-length steps of a trial in progress in one frame (see :func:`_partial_steps`)."""

    path: np.ndarray  #: (time, axis) hand positions in the frame
    points: np.ndarray  #: (step + 1, axis) the steps' end points, the first start included
    dead_zone: float
    dir_values: np.ndarray  #: codes of the direction vocabulary
    nearest: np.ndarray  #: (step,) the sample nearest in time to each step's end
    ori_index: np.ndarray | None  #: (step,) orientation class of each step (multi-sensor)
    n_ori: int


def _partial_steps(moving: xr.Dataset, frame: Any, f: dict[str, Any]) -> _PartialSteps:
    """The steps of ``moving`` in ``frame`` under feature settings ``f``, for every task."""
    from motionpatterns.features import core as fcore
    from motionpatterns.features import trial_features
    from motionpatterns.features.dataset import POINT_POSITION, POINT_TIME, class_index, flag_values
    from motionpatterns.frame import frame_dataset
    from motionpatterns.io.format import hand_position

    described = frame_dataset(moving, frame)
    feats = trial_features(described, system=f["system"], step=f["step"], fraction=f["fraction"])
    path = np.asarray(hand_position(described).transpose(dims.TIME, ...).values, dtype=float)
    t = np.asarray(described[dims.TIME].values, dtype=float)
    ends = np.asarray(feats[POINT_POSITION].values, dtype=float)
    # the resampled path starts at its first sample with a position and a time
    valid = np.flatnonzero(np.all(np.isfinite(path), axis=-1) & np.isfinite(t))
    points = np.concatenate([path[valid[:1]], ends]) if ends.shape[0] else ends
    direction = feats[dims.DIRECTION]
    has_ori = dims.ORIENTATION in feats.data_vars
    return _PartialSteps(
        path=path,
        points=points,
        dead_zone=float(direction.attrs["dead_zone"]),
        dir_values=flag_values(direction),
        nearest=fcore.nearest_sample(t, feats[POINT_TIME].values),
        ori_index=class_index(feats[dims.ORIENTATION]) if has_ori else None,
        n_ori=flag_values(feats[dims.ORIENTATION]).size if has_ori else 0,
    )


def _describe_complete(
    library: MotionLibrary,
    trial: xr.Dataset,
    task: str,
    cfg: dict[str, Any],
    base: str,
    done: dict[Any, Any],
) -> (
    tuple[
        xr.Dataset,
        xr.Dataset,
        xr.DataArray,
        np.ndarray,
        np.ndarray,
        str | tuple[str, str],
    ]
    | None
):
    """A complete trial in ``task``'s phases: (framed, features, codes, start, end, key).

    None when nothing but rest is left of it. Descriptions are shared through
    ``done`` by ``base`` (the settings' key) between tasks of the same settings.
    """
    phases = library.task_phases_[task]
    if base not in done:
        try:
            done[base] = describe_trial(trial, cfg, shared=done.setdefault("steps", {}))
        except InputError:
            if _rest_only(trial, cfg):
                done[base] = None
            else:
                raise
    d = done[base]
    if d is None:
        return None
    key: str | tuple[str, str] = base
    framed, feats = d.framed, d.features
    fallback = str(d.segmentation.attrs.get("segmentation", "")).startswith("kinematic")
    if fallback and library.task_grammar_[task] is not None and _has_trajectory(library):
        # the trial lacks a sensor of the task's grammar: the task's phases by alignment
        labels, start, end = phases_by_alignment(library, task, framed)
        key = (base, task)
    else:
        labels = d.segmentation["phase_code"]
        bkey = ("phase bounds", base, tuple(phases))
        if bkey not in done:
            seg = d.segmentation[["phase_start", "phase_end"]].sel({dims.PHASE: phases})
            done[bkey] = (
                np.asarray(seg["phase_start"].values),
                np.asarray(seg["phase_end"].values),
            )
        start, end = done[bkey]
    return framed, feats, labels, start, end, key


def _view_counts(
    feats: xr.Dataset, labels: xr.DataArray, phases: list[str]
) -> dict[str, np.ndarray]:
    """The feature counts per kind (``dir``, ``ori``) and phase of ``phases``."""
    from motionpatterns.features import phase_counts

    counts = {}
    for short, kind in KINDS:
        if kind == "orientation" and "orientation" not in feats:
            continue
        c = phase_counts(feats, labels, kind=kind)
        counts[short] = np.asarray(c.sel({dims.PHASE: phases}).values, dtype=float)
    return counts


def _rest_only(trial: xr.Dataset, config: dict[str, Any]) -> bool:
    """True when rest is cut from ``trial`` under ``config`` and nothing but rest is left."""
    from motionpatterns.frame import trim_rest
    from motionpatterns.pipeline import trim_setting

    return trim_setting(config, trial) and trim_rest(trial) is None


def trial_counts(library: MotionLibrary, trial: xr.Dataset) -> dict[str, dict[str, np.ndarray]]:
    """The trial's counts per task, kind (``dir``, ``ori``) and phase of that task."""
    return {t: v.counts for t, v in describe_query(library, trial).items()}


LIKELIHOODS = ("features", "shape", "both")


def default_likelihood(library: MotionLibrary) -> str:
    """``"both"`` when the library learned trajectories, else ``"features"``."""
    return "both" if _has_trajectory(library) else "features"


def shape_temper(library: MotionLibrary) -> float:
    """The library's temper of the joint shape evidence (``weights``)."""
    from motionpatterns.recognize.shape import DEFAULT_SHAPE_TEMPER

    return float(getattr(library, "shape_temper_", DEFAULT_SHAPE_TEMPER))


def partial_temper(library: MotionLibrary, read: float) -> float:
    """The library's temper of a trial in progress's shape after ``read`` of the tasks' mean
    duration (``weights.fit_partial_temper``; :func:`.core.temper_at`)."""
    return core.temper_at(getattr(library, "partial_temper_", 1.0), read)


def _mean_duration(library: MotionLibrary) -> float:
    """The mean of the tasks' mean durations (seconds of motion)."""
    return float(np.mean([float(library.task_timing_[t]["duration"]) for t in library.tasks]))


def _read_fraction(library: MotionLibrary, view: QueryView) -> float:
    """How much of the tasks' mean duration a trial in progress's view has been read (its
    motion's seconds so far over :func:`_mean_duration`; the same for every task of one
    description)."""
    times = view.positions[0]
    if times.size < 2:
        return 0.0
    return float(times[-1] - times[0]) / _mean_duration(library)


def feature_weight(library: MotionLibrary) -> float:
    """The library's weight of the feature counts (:mod:`motionpatterns.recognize.weights`)."""
    return float(getattr(library, "feature_weight_", 1.0))


def partial_feature_weight(library: MotionLibrary, read: float) -> float:
    """The library's weight of a trial in progress's feature counts after ``read`` of the
    tasks' mean duration (``weights.fit_partial_temper``; :func:`.core.temper_at`); a library
    without one weighs them as complete trials' (:func:`feature_weight`)."""
    table = getattr(library, "partial_feature_weight_", None)
    return feature_weight(library) if table is None else core.temper_at(table, read)


def _feature_evidence(
    library: MotionLibrary,
    tables: CountTables,
    counts: dict[str, dict[str, np.ndarray]],
    ll: np.ndarray,
    weight: float,
) -> np.ndarray:
    """Add each task's feature-count log-likelihoods times ``weight`` to ``ll`` (draw, step,
    task).

    Returns the tasks' feature scores (:func:`motionpatterns.recognize.unknown.feature_score`).
    """
    from motionpatterns.recognize import unknown

    tasks = library.tasks
    start = tables.start
    step = np.zeros((ll.shape[0], int(start[-1])))  # (draw, every task's phases)
    for short, table in tables.kinds.items():
        x = np.zeros(table.alpha.shape[1:])
        for g, task in enumerate(tasks):
            if tables.has[short][g] and short in counts[task]:
                x[start[g] : start[g + 1]] = counts[task][short]
        step += table.logpmf(x)
    pred = core.predictive_loglik(step, axis=0)
    scores = np.zeros(len(tasks))
    for g, task in enumerate(tasks):
        a, b = start[g], start[g + 1]
        ll[:, : b - a, g] += weight * step[:, a:b]
        scores[g] = unknown.feature_score(pred[a:b], counts[task]["dir"].sum())
    return scores


def _shape_steps(
    v: QueryView,
    mode_terms: Sequence[Any],
    weights: Sequence[float],
    *,
    timing: tuple[Callable[[np.ndarray, np.ndarray], np.ndarray], float] | None,
    n_steps: int,
    shape_weight: float,
    sensor_sd: np.ndarray,
    turn: float = 0.0,
    temper: float = 1.0,
    points: bool = False,
    point_temper: float = 1.0,
) -> tuple[list[np.ndarray], list[float], list[float]]:
    """Shape log-likelihood steps of a trial's view under each mode and time scale.

    ``timing`` is (the task's mean duration, the reading spacing) for a trial in
    progress, None for a complete one; ``sensor_sd`` the noise of the view's
    positions, in the task's frame (:func:`motionpatterns.features.core.noise_sd`);
    ``turn`` the prior sd (radians) of a complete trial's turn (:func:`turn_sd`);
    ``temper`` the library's temper of the joint shape evidence (:func:`shape_temper`);
    ``points``: a complete trial's shape read point by point (see :func:`evidence`);
    ``point_temper`` the library's temper of a trial in progress (:func:`partial_temper`).
    Returns the steps (mode x scale), the best score of each mode and the
    mixture weight of each step.
    """
    from motionpatterns.recognize import unknown
    from motionpatterns.recognize.shape import (
        DEFAULT_POINTS_PER_PHASE as k_shape,
    )
    from motionpatterns.recognize.shape import (
        complete_point_weight,
        full_positions,
        partial_positions,
        point_loglik,
        shape_loglik,
        surrogate_turn,
    )

    times, pos = v.positions
    steps: list[np.ndarray] = []
    mode_scores: list[float] = []
    mix_w: list[float] = []
    for tm, w_mode in zip(mode_terms, weights, strict=True):
        per_scale = []
        rows: list[np.ndarray | None] = [None]
        if timing is not None:
            times_of, spacing = timing
            elapsed, pts = partial_positions(times, pos, spacing)
            rows = list(times_of(elapsed, tm.bounds))
        for u_row in rows:
            if u_row is not None:
                u = u_row
                phase = tm.phase_of(u)
                weight = point_temper / k_shape
            else:
                assert v.phase_start is not None and v.phase_end is not None
                u, phase, pts = full_positions(
                    times, pos, tm.bounds, v.phase_start, v.phase_end, k=k_shape
                )
                weight = complete_point_weight(n_steps, tm.n_phases, k_shape)
            if u.size == 0:
                break
            if timing is not None or points:  # read point by point (_partial_shape_steps)
                scale_w = weight * shape_weight
                gain, turned = 0.0, pts
                if timing is None and turn > 0:
                    gain, turned, _ = surrogate_turn(tm, u, pts, sensor_sd, scale_w, turn)
                step, lp = shape_loglik(
                    tm, u, phase, turned, scale_w, sensor_sd=sensor_sd, fitted=v.fitted
                )
                step[:, 0] += gain
            else:
                scale_w = temper * shape_weight * weight * k_shape
                read = (u, phase, tm.n_phases, pts, sensor_sd)
                turned = pts
                if turn > 0:  # as _complete_shape_steps does, one mode
                    w = weight * shape_weight
                    _, turned, theta = surrogate_turn(tm, u, pts, sensor_sd, w, turn)
                    step = tm.turned_steps(*read, scale_w, (theta, turn))
                else:
                    step = scale_w * tm.joint_steps(*read)
                lp = point_loglik(tm, u, turned, sensor_sd)
            if v.log_scale:
                # the Jacobian of the task's frame (QueryView.log_scale), per point
                per_phase = np.bincount(phase, minlength=step.shape[1])[: step.shape[1]]
                step = step - scale_w * pts.shape[1] * v.log_scale * per_phase
            steps.append(step)
            mix_w.append(w_mode / len(rows))
            per_scale.append(unknown.shape_score(core.predictive_loglik(lp, axis=0)))
        if per_scale:
            mode_scores.append(max(per_scale))
    return steps, mode_scores, mix_w


def _partial_shape_steps(
    library: MotionLibrary,
    views: dict[str, QueryView],
    terms: dict[str, Any],
    noise: dict[int, np.ndarray],
    *,
    spacing: float,
    shape_weight: float,
) -> dict[str, tuple[list[np.ndarray], list[float], list[float]]]:
    """:func:`_shape_steps` of a trial in progress under every task, in one pass.

    Every mode of every task reads the trial at the same instants (``spacing``
    apart) at each of its time scales; the predictives of all of them are
    stacked and scored at once, point by point (:func:`_shape_steps`). Returns what
    :func:`_shape_steps` returns, per task.
    """
    from motionpatterns.recognize import unknown
    from motionpatterns.recognize.shape import DEFAULT_POINTS_PER_PHASE as k_shape
    from motionpatterns.recognize.shape import (
        partial_positions,
        slot_sums,
        stack_loglik,
        stack_predictives,
    )

    read: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}
    parts, pts, sensor, slots, jac, point_w = [], [], [], [], [], []
    layout = []  # (task, mode weight, timings, points, first slot, phases)
    n_slots = 0
    for task in library.tasks:
        v = views[task]
        if not v.moved:
            continue
        times, pos = v.positions
        if id(pos) not in read:  # the instants read, and the temper of as much as was read
            temper = partial_temper(library, _read_fraction(library, v))
            read[id(pos)] = (*partial_positions(times, pos, spacing), temper)
        elapsed, at, temper = read[id(pos)]
        if elapsed.size == 0:
            continue
        weight = shape_weight * temper / k_shape
        for tm, w_mode in zip(*terms[task], strict=True):
            # (timing, point): the task's time of each instant under each timing
            u = partial_times(library, task, elapsed, tm.bounds)
            n_u = u.shape[0]
            phase = tm.phase_of(u)
            n_ph = tm.n_phases
            parts.append((tm, u, v.fitted) if v.fitted is not None else (tm, u.ravel()))
            pts.append(np.tile(at, (n_u, 1)))
            sensor.append(np.broadcast_to(noise[id(pos)], (u.size, at.shape[1])))
            slots.append((n_slots + n_ph * np.arange(n_u)[:, None] + phase).ravel())
            point_w.append(np.full(u.size, weight))
            if v.log_scale:  # the Jacobian of the task's frame (QueryView.log_scale), per point
                counts = np.stack([np.bincount(p, minlength=n_ph)[:n_ph] for p in phase])
                jac.append((n_slots, weight * at.shape[1] * v.log_scale * counts))
            layout.append((task, float(w_mode), n_u, elapsed.size, n_slots, n_ph))
            n_slots += n_ph * n_u
    out: dict[str, tuple[list[np.ndarray], list[float], list[float]]] = {
        t: ([], [], []) for t in library.tasks
    }
    if not parts:
        return out
    stack = stack_predictives(parts)
    lp = stack_loglik(stack, np.concatenate(pts), np.concatenate(sensor))
    sums = slot_sums(lp, np.concatenate(slots), np.concatenate(point_w), n_slots)
    for first, minus in jac:
        sums[:, first : first + minus.size] -= minus.ravel()
    pred = core.predictive_loglik(lp, axis=0)
    for m, (task, w_mode, n_scale, n_point, first, n_ph) in enumerate(layout):
        steps, mode_scores, mix_w = out[task]
        a = int(stack.start[m])
        per_scale = []
        for c in range(n_scale):
            steps.append(sums[:, first + c * n_ph : first + (c + 1) * n_ph])
            mix_w.append(w_mode / n_scale)
            per_scale.append(unknown.shape_score(pred[a + c * n_point : a + (c + 1) * n_point]))
        mode_scores.append(max(per_scale))
    return out


@dataclass
class _CompleteStack:
    """Every task mode's predictive at the points where a complete trial is read.

    A complete trial is read at ``k`` points per phase, at the same fractions of
    each of its phases whatever the task (:func:`~motionpatterns.recognize.shape.full_positions`);
    only the task's time ``u`` of those points, and so its predictive, differs.
    The predictives of all modes of all tasks are computed once per library and
    stacked, so that a trial is scored under all of them in one pass.
    """

    stack: Any  #: :class:`~motionpatterns.recognize.shape.ShapeStack`
    task: list[str]  #: (component,) the task of each component (a mode of a task)
    terms: list[Any]  #: (component,) its :class:`~motionpatterns.recognize.shape.ShapeTerms`
    u: NDArray[np.float64]  #: (point,) the task's time of each point
    n_phases: NDArray[np.intp]  #: (component,)
    slot_start: NDArray[np.intp]  #: (component + 1,) each component's first phase slot
    phase: NDArray[np.intp]  #: (point,) the task phase of each point
    frac: NDArray[np.float64]  #: (point,) where in its phase each point lies
    slot: NDArray[np.intp]  #: (point,) the output slot of each point
    #: (component,) prior sd of an undeclared turn of the trial, radians (:func:`turn_sd`)
    turn_sd: NDArray[np.float64]
    #: (point, axis) the predictive's mean over the draws and the variance of its Gaussian
    #: surrogate (:func:`~motionpatterns.recognize.shape.turn_laplace`), without the sensor;
    #: None where no task has a turn prior
    mean: NDArray[np.float64] | None
    var: NDArray[np.float64] | None
    #: the :class:`~motionpatterns.recognize.shape.JointStack` of each set of the components'
    #: readers (a trial's sensor noise picks the readers), kept with the readers
    joint_stacks: dict[tuple, Any] = field(default_factory=dict)


def _complete_stack(library: MotionLibrary, terms: dict[str, Any]) -> _CompleteStack:
    """The library's :class:`_CompleteStack` for the shape terms ``terms`` (cached)."""
    return _kept(library, "_stack_cache", terms, lambda: _make_stack(library, terms), same=True)


def _make_stack(library: MotionLibrary, terms: dict[str, Any]) -> _CompleteStack:
    from motionpatterns.recognize.shape import (
        reading_points,
        stack_predictives,
        surrogate_variance,
    )

    parts, task_of, n_ph, phase, frac = [], [], [], [], []
    for task in library.tasks:
        for tm in terms[task][0]:
            u, ph, fr = reading_points(tm.bounds)
            parts.append((tm, u))
            task_of.append(task)
            n_ph.append(tm.n_phases)
            phase.append(ph)
            frac.append(fr)
    n_phases = np.asarray(n_ph, dtype=np.intp)
    slot_start = np.concatenate([[0], np.cumsum(n_phases)]).astype(np.intp)
    slot = np.concatenate([s + p for s, p in zip(slot_start[:-1], phase, strict=True)])
    stack = stack_predictives(parts)
    turn = np.radians([turn_sd(library, t) for t in task_of])
    mean = var = None
    if np.any(turn > 0):  # the surrogate of the turn's integral (shape.turn_laplace)
        loc = np.moveaxis(stack.loc_z / stack.inv.T[:, None, :], 0, -1)  # (draw, point, axis)
        mean = loc.mean(axis=0)
        var = surrogate_variance(stack.scale**2, stack.nu[:, None], loc)
    return _CompleteStack(
        stack,
        task_of,
        [p[0] for p in parts],
        np.concatenate([p[1] for p in parts]),
        n_phases,
        slot_start,
        np.concatenate(phase),
        np.concatenate(frac),
        slot,
        turn,
        mean,
        var,
    )


def turn_sd(library: MotionLibrary, task: str) -> float:
    """Prior sd (degrees) of an undeclared turn of a trial of ``task``: 0 for none.

    Set by ``frame.turn_sd`` when the task was learned
    (:func:`motionpatterns.frame.resolve_turn_sd`); a turn is integrated out of a
    complete trial's shape evidence (:func:`~motionpatterns.recognize.shape.turn_laplace`)
    for tasks whose invariance is ``translation`` or ``translation+scale``.
    """
    from motionpatterns.frame import TURNABLE_INVARIANCES

    frame = library.task_frame_.get(task, {})
    if frame.get("invariance") not in TURNABLE_INVARIANCES:
        return 0.0
    return float(frame.get("turn_sd", 0.0) or 0.0)


def _complete_shape_steps(
    library: MotionLibrary,
    views: dict[str, QueryView],
    terms: dict[str, Any],
    noise: dict[int, np.ndarray],
    *,
    n_steps: int,
    shape_weight: float,
    points: bool = False,
) -> dict[str, tuple[list[np.ndarray], list[float], list[float]]]:
    """:func:`_shape_steps` of a complete trial under every task, in one pass.

    ``noise`` holds the sensor noise of each view's positions (by their id);
    ``points``: the shape read point by point (see :func:`evidence`).
    Returns, per task, the steps of each mode, each mode's score and weight.
    """
    from motionpatterns.recognize import unknown
    from motionpatterns.recognize.shape import DEFAULT_POINTS_PER_PHASE as k_shape
    from motionpatterns.recognize.shape import (
        complete_point_weight,
        reading_times,
        slot_sums,
        stack_loglik,
        turn_laplace,
        turn_points,
    )

    cs = _complete_stack(library, terms)
    n, n_axis = cs.stack.scale.shape
    pts = np.empty((n, n_axis))
    sensor = np.empty((n, n_axis))
    weight = np.empty(n)
    groups: dict[int, list[int]] = {}
    for m, task in enumerate(cs.task):
        groups.setdefault(id(views[task].positions[1]), []).append(m)
    for members in groups.values():
        v = views[cs.task[members[0]]]
        times, pos = v.positions
        at_parts, idx_parts = [], []
        for m in members:
            a, b = cs.stack.start[m], cs.stack.start[m + 1]
            w = views[cs.task[m]]
            assert w.phase_start is not None and w.phase_end is not None
            at_parts.append(reading_times(w.phase_start, w.phase_end, cs.phase[a:b], cs.frac[a:b]))
            idx_parts.append(np.arange(a, b))
            weight[a:b] = complete_point_weight(n_steps, cs.n_phases[m], k_shape) * shape_weight
        at, idx = np.concatenate(at_parts), np.concatenate(idx_parts)
        for ax in range(n_axis):
            pts[idx, ax] = np.interp(at, times, pos[:, ax])
        sensor[idx] = noise[id(pos)]
    theta, gain = np.zeros(len(cs.task)), np.zeros(len(cs.task))
    turned = pts
    if cs.mean is not None and cs.var is not None:  # a turn, integrated out per component
        extra = np.maximum(sensor**2 - cs.stack.noise_sd**2, 0.0)
        var = cs.var + extra
        theta, gain = turn_laplace(pts, cs.mean, var, weight, cs.stack.start, cs.turn_sd)
        turned = turn_points(pts, np.repeat(theta, np.diff(cs.stack.start)))
    # each point's marginal predictive: the unknown scores (unknown.shape_score), and the
    # shape read point by point
    lp = stack_loglik(cs.stack, turned, sensor)
    sums = slot_sums(lp, cs.slot, weight, int(cs.slot_start[-1])) if points else None
    pred = core.predictive_loglik(lp, axis=0, overwrite_input=True)  # lp is not used again
    temper = shape_temper(library) * shape_weight
    joint = None if sums is not None else _joint_components(cs, pts, sensor, theta, temper, n_steps)
    out: dict[str, tuple[list[np.ndarray], list[float], list[float]]] = {}
    for m, task in enumerate(cs.task):
        steps, mode_scores, mix_w = out.setdefault(task, ([], [], []))
        a, b = cs.stack.start[m], cs.stack.start[m + 1]
        if sums is not None:
            step = sums[:, cs.slot_start[m] : cs.slot_start[m + 1]]
            step[:, 0] += gain[m]  # with the first phase
        else:
            assert joint is not None
            step = joint[m]
        steps.append(step)
        mode_scores.append(unknown.shape_score(pred[a:b]))
        mix_w.append(float(terms[task][1][len(steps) - 1]))
    return out


def _joint_components(
    cs: _CompleteStack,
    pts: np.ndarray,
    sensor: np.ndarray,
    theta: np.ndarray,
    temper: float,
    n_steps: int,
) -> list[np.ndarray]:
    """The weighted joint shape steps (draw, phase) of every component of a complete trial.

    Components read at as many points, with as many phases, draws and basis
    coefficients are read in one pass (:class:`~motionpatterns.recognize.shape.JointStack`,
    kept per set of readers), those with a turn prior turned at once
    (:func:`~motionpatterns.recognize.shape.turned_stack_steps`); equal to
    :meth:`~motionpatterns.recognize.shape.ShapeTerms.joint_steps` and
    :meth:`~motionpatterns.recognize.shape.ShapeTerms.turned_steps` component by component
    (their stacks of one).
    """
    from motionpatterns.recognize.shape import JointStack, complete_trial_weight, turned_stack_steps

    start = cs.stack.start
    readers = [
        tm.reader(cs.u[a:b], cs.phase[a:b], tm.n_phases, sensor[a])
        for tm, a, b in zip(cs.terms, start[:-1], start[1:], strict=True)
    ]
    groups: dict[tuple, list[int]] = {}
    for m, r in enumerate(readers):
        turned = bool(cs.turn_sd[m] > 0)
        groups.setdefault((turned, r.x.shape, r.q.shape, r.coef.shape), []).append(m)
    out: list[np.ndarray] = [np.zeros(0)] * len(readers)
    for (turned, *_), members in groups.items():
        key = tuple(id(readers[m]) for m in members)
        kept = cs.joint_stacks.get(key)
        if kept is None or any(a is not readers[m] for a, m in zip(kept[0], members, strict=True)):
            kept = (
                tuple(readers[m] for m in members),
                JointStack.of([readers[m] for m in members]),
            )
            if len(cs.joint_stacks) >= 8:
                cs.joint_stacks.pop(next(iter(cs.joint_stacks)))  # the oldest
            cs.joint_stacks[key] = kept
        stack = kept[1]
        idx = np.asarray(members)
        y = np.stack([pts[start[m] : start[m + 1]] for m in members])
        w = np.array(
            [temper * complete_trial_weight(n_steps, cs.terms[m].n_phases) for m in members]
        )
        if turned:
            steps = turned_stack_steps(stack, y, w, theta[idx], cs.turn_sd[idx])
        else:
            steps = w[:, None, None] * stack.steps(y)
        for j, m in enumerate(members):
            out[m] = steps[j]
    return out


def _reading_spacing(library: MotionLibrary) -> float:
    """Seconds between the instants a trial in progress is read at: the tasks' mean
    duration over :data:`~motionpatterns.recognize.shape.DEFAULT_POINTS_PER_PHASE` points
    per phase of the library's most phases."""
    from motionpatterns.recognize.shape import DEFAULT_POINTS_PER_PHASE as k_shape

    n_steps = max(len(library.task_phases_[t]) for t in library.tasks)
    return _mean_duration(library) / (n_steps * k_shape)


def _shape_evidence(
    library: MotionLibrary,
    views: dict[str, QueryView],
    ll: np.ndarray | None,
    mode_ll: dict[str, np.ndarray],
    shape_parts: dict[str, tuple[np.ndarray, np.ndarray]],
    *,
    partial: bool,
    shape_weight: float,
    max_draws: int | None,
    random_seed: int,
    points: bool = False,
) -> np.ndarray:
    """Add the shape steps to ``ll`` (draw, step, task) unless None; the tasks' shape scores.

    Fills ``mode_ll`` and ``shape_parts`` (see :class:`Evidence`) per task.
    """
    from motionpatterns.features.core import noise_sd
    from motionpatterns.recognize.modes import mixture_steps

    tasks = library.tasks
    n_steps = max(len(library.task_phases_[t]) for t in tasks)

    terms = shape_terms_of(library, max_draws, random_seed)
    noise: dict[int, np.ndarray] = {}
    shape_scores = np.zeros(len(tasks))
    if partial:
        spacing = _reading_spacing(library)
    for v in views.values():
        pos = v.positions[1]
        if v.moved and id(pos) not in noise:  # views of a description share positions
            noise[id(pos)] = noise_sd(pos) if v.sensor_sd is None else v.sensor_sd
    totals: list[tuple[str, np.ndarray, int, np.ndarray]] = []
    whole = None
    if partial:
        whole = _partial_shape_steps(
            library, views, terms, noise, spacing=spacing, shape_weight=shape_weight
        )
    elif all(v.moved for v in views.values()):
        whole = _complete_shape_steps(
            library, views, terms, noise, n_steps=n_steps, shape_weight=shape_weight, points=points
        )
    for g, task in enumerate(tasks):
        v = views[task]
        if not v.moved:
            shape_scores[g] = np.nan
            continue
        mode_terms, weights = terms[task]
        if whole is not None:
            steps, mode_scores, mix_w = whole[task]
        else:
            steps, mode_scores, mix_w = _shape_steps(
                v,
                mode_terms,
                weights,
                timing=(functools.partial(partial_times, library, task), spacing)
                if partial
                else None,
                n_steps=n_steps,
                shape_weight=shape_weight,
                sensor_sd=noise[id(v.positions[1])],
                turn=0.0 if partial else float(np.radians(turn_sd(library, task))),
                temper=shape_temper(library),
                points=points,
                point_temper=(
                    partial_temper(library, _read_fraction(library, v)) if partial else 1.0
                ),
            )
        if not steps:
            shape_scores[g] = np.nan
            continue
        stacked = np.stack(steps)  # (mode x scale, S, P)
        mix = np.asarray(mix_w)
        shape_parts[task] = (stacked, mix)
        step = steps[0] if len(steps) == 1 else mixture_steps(stacked, mix)
        n_timings = stacked.shape[0] // len(weights)
        totals.append((task, np.asarray(weights, dtype=float), n_timings, stacked.sum(-1)))
        if ll is not None:
            ll[:, : step.shape[1], g] += step
            ll[:, 0, g] += v.turn_added
        shape_scores[g] = max(mode_scores)
    if totals:  # each mode's evidence for the whole trial, every task's in one pass
        pred = core.predictive_loglik(np.concatenate([t[-1] for t in totals]), axis=1)
        start = 0
        for task, weights, n_scales, total in totals:
            per_mode = pred[start : start + total.shape[0]].reshape(weights.size, -1)
            start += total.shape[0]
            if n_scales == 1 and np.all(np.isfinite(per_mode)):  # the sum over one scale
                mode_ll[task] = np.log(weights) + per_mode[:, 0]
            else:
                mode_ll[task] = np.log(weights) + core.logsumexp(per_mode, axis=1)
                mode_ll[task] -= np.log(n_scales)
    return shape_scores


def evidence(
    library: MotionLibrary,
    trial: xr.Dataset,
    *,
    likelihood: str | None = None,
    partial: bool = False,
    shape_weight: float = 1.0,
    max_draws: int | None = DEFAULT_MAX_DRAWS,
    random_seed: int = 0,
    counts: dict[str, dict[str, np.ndarray]] | None = None,
    shape_points: bool = False,
    views: dict[str, QueryView] | None = None,
) -> Evidence:
    """Per-draw log-likelihoods of the trial's phases under every learned task.

    Parameters
    ----------
    library : MotionLibrary
        The learned tasks.
    trial : xarray.Dataset
        The new trial, complete or (``partial``) still in progress.
    likelihood : {"features", "shape", "both"}, optional
        The feature counts (direction, orientation), the tempered trajectory
        shape (:mod:`motionpatterns.recognize.shape`), or both multiplied;
        default :func:`default_likelihood` (both where trajectories were learned).
    partial : bool
        The trial is still in progress: place its phases by each task's timing.
    shape_weight : float
        Multiplier of the (already tempered) shape log-likelihood.
    max_draws, random_seed
        Posterior draws used and the seed of their subsample.
    counts : dict, optional
        Precomputed counts per task (complete trials, features only).
    shape_points : bool
        Read a complete trial's shape point by point, each point's marginal
        predictive weighted as a trial in progress's are, instead of its joint
        predictive (the feature weight is chosen so: :mod:`~motionpatterns.recognize.weights`).
    views : dict, optional
        The trial as :func:`describe_query` describes it (with the same ``partial``),
        for a trial read more than once.
    """

    likelihood = default_likelihood(library) if likelihood is None else likelihood
    if likelihood not in LIKELIHOODS:
        raise InputError(
            f"unknown likelihood {likelihood!r}; use one of {', '.join(LIKELIHOODS)}",
            field="likelihood",
        )
    check_query(library, trial)
    tasks = library.tasks
    use_features = likelihood in ("features", "both")
    use_shape = likelihood in ("shape", "both")
    packed = library.model_.packed
    # the shape score decides unknown trials whenever a trajectory was learned
    score_shape = use_shape or (
        packed.has_trajectory and "traj_task_coef" in library.model_.posterior and counts is None
    )
    if counts is not None and not use_shape and not partial:
        views = None
    else:
        if views is None:
            views = describe_query(library, trial, partial=partial)
        counts = {t: v.counts for t, v in views.items()}
    assert counts is not None
    alphas = count_terms_of(library, max_draws, random_seed)
    n_steps = max(len(library.task_phases_[t]) for t in tasks)
    n_draw = next(iter(alphas[tasks[0]].values())).shape[0]
    ll = np.zeros((n_draw, n_steps, len(tasks)))
    scores: dict[str, np.ndarray] = {}
    mode_ll: dict[str, np.ndarray] = {}
    shape_parts: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if use_features:
        tables = count_tables_of(library, max_draws, random_seed)
        weight = feature_weight(library)
        if partial and views is not None:
            going = [v for v in views.values() if v.moved]
            read = _read_fraction(library, going[0]) if going else 0.0
            weight = partial_feature_weight(library, read)
        scores["features"] = _feature_evidence(library, tables, counts, ll, weight)
    if score_shape:
        assert views is not None
        scores["shape"] = _shape_evidence(
            library,
            views,
            ll if use_shape else None,
            mode_ll,
            shape_parts,
            partial=partial,
            shape_weight=shape_weight,
            max_draws=max_draws,
            random_seed=random_seed,
            points=shape_points,
        )
    names = []
    for k in range(n_steps):
        at_k = [library.task_phases_[t][k] for t in tasks if k < len(library.task_phases_[t])]
        names.append("/".join(dict.fromkeys(at_k)))
    moved = views is None or any(v.moved for v in views.values())
    return Evidence(
        ll,
        counts,
        names,
        list(tasks),
        scores,
        partial,
        mode_ll,
        shape_parts if use_shape else {},
        moved,
    )


@dataclass
class Classification:
    """Beliefs over the learned tasks after each phase of one trial."""

    beliefs: xr.DataArray  #: (update, task), rows sum to 1
    low: xr.DataArray  #: lower credible bound, (update, task)
    high: xr.DataArray  #: upper credible bound, (update, task)
    log_evidence: xr.DataArray  #: (task,) log predictive probability of the whole trial
    credible_mass: float
    #: evidence kind -> (task,) score of the trial (:mod:`motionpatterns.recognize.unknown`)
    scores: dict[str, xr.DataArray] = field(default_factory=dict)
    #: task -> kind -> threshold below which the trial is unknown
    thresholds: dict[str, dict[str, float]] = field(default_factory=dict)
    partial: bool = False
    #: task -> (mode,) posterior probability of each mode of the task given the trial
    modes: dict[str, np.ndarray] = field(default_factory=dict)
    #: False when the hand never left its rest position (the beliefs are the prior)
    moved: bool = True

    @property
    def predicted(self) -> str:
        """The task with the highest final belief."""
        return str(self.beliefs.isel({STEP: -1}).idxmax(dims.TASK).item())

    @property
    def unknown(self) -> bool:
        """No learned task explains the trial: below the predicted task's threshold.

        Always False for a trial in progress (scores of part of a trial are not
        comparable with the calibration on whole trials) and for tasks without a
        calibration; always True for a complete trial in which the hand never
        moved (it shows no task at all).
        """
        if self.partial:
            return False
        if not self.moved:
            return True
        kind = self.unknown_kind
        if kind is None:
            return False
        limit = self.thresholds[self.predicted][kind]
        return float(self.scores[kind].sel({dims.TASK: self.predicted})) < limit

    @property
    def unknown_kind(self) -> str | None:
        """The score that decides unknown trials: ``shape`` where learned, else ``features``.

        The shape score is preferred because it measures where the hand went;
        per-step feature probabilities also drop for a new performer of a known
        task (a different speed or style changes the direction sequence), which
        makes them a poor test of novelty (see the classification benchmark).
        """
        limits = self.thresholds.get(self.predicted, {})
        for kind in ("shape", "features"):
            if kind in limits and kind in self.scores:
                return kind
        return None

    @property
    def decision(self) -> str:
        """The predicted task, or ``"unknown"``."""
        return "unknown" if self.unknown else self.predicted

    @property
    def final(self) -> xr.DataArray:
        """Beliefs after the last phase."""
        return self.beliefs.isel({STEP: -1})

    def table(self, intervals: bool = False):
        """Beliefs per phase as a pandas DataFrame in percent, like Table I.

        Parameters
        ----------
        intervals : bool
            Cells as text ``"mean [low, high]"`` with the credible interval
            (``credible_mass``) instead of numbers.
        """
        import pandas as pd

        df = (100 * self.beliefs).to_pandas()
        df.index.name = "phase"
        if not intervals:
            return df.round(2)
        low, high = (100 * self.low).to_pandas(), (100 * self.high).to_pandas()
        cells = {
            task: [
                f"{m:5.1f} [{lo:5.1f}, {hi:5.1f}]"
                for m, lo, hi in zip(df[task], low[task], high[task], strict=True)
            ]
            for task in df.columns
        }
        out = pd.DataFrame(cells, index=df.index)
        out.index.name = "phase"
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``--json`` output.

        ``{"tasks", "phases": [{"name", "beliefs": {task: p}, "interval":
        {task: [lo, hi]}}], "decision"}`` plus ``predicted``, ``unknown``,
        ``credible_mass``, ``log_evidence``, ``scores`` and ``thresholds``.
        """
        tasks = [str(t) for t in self.beliefs[dims.TASK].values]
        mean, low, high = (a.values.tolist() for a in (self.beliefs, self.low, self.high))
        rows = []
        for k, name in enumerate(self.beliefs[STEP].values):
            rows.append(
                {
                    "name": str(name),
                    "beliefs": dict(zip(tasks, mean[k], strict=True)),
                    "interval": {t: [low[k][g], high[k][g]] for g, t in enumerate(tasks)},
                }
            )
        return {
            "tasks": tasks,
            "phases": rows,
            "decision": self.decision,
            "predicted": self.predicted,
            "unknown": self.unknown,
            "credible_mass": self.credible_mass,
            "log_evidence": dict(zip(tasks, map(float, self.log_evidence.values), strict=True)),
            "scores": {
                kind: dict(zip(tasks, map(_finite_or_none, v.values), strict=True))
                for kind, v in self.scores.items()
            },
            "moved": self.moved,
            "thresholds": {t: dict(v) for t, v in self.thresholds.items() if t in tasks},
        }


def _finite_or_none(x: Any) -> float | None:
    """A float for JSON: None where there is no finite value (a score of no evidence)."""
    v = float(x)
    return v if np.isfinite(v) else None


@functools.lru_cache(maxsize=16)
def _bootstrap_weights(n_draw: int, n_boot: int, random_seed: int) -> np.ndarray:
    """Dirichlet(1) weights over the draws, one row per bootstrap replicate (read-only)."""
    w = np.random.default_rng(random_seed).dirichlet(np.ones(n_draw), size=n_boot)
    w.setflags(write=False)
    return w


@functools.lru_cache(maxsize=64)
def _belief_templates(steps: tuple[str, ...], tasks: tuple[str, ...]):
    """Empty (step, task) and (task,) DataArrays of a classification's names, made once.

    Building an index from a list of names is most of the cost of a small
    DataArray; a library's queries share the same names, and a copy of a
    template with new values shares its indexes.
    """
    coords = xr.Coordinates({STEP: np.asarray(steps), dims.TASK: np.asarray(tasks)})
    task_coords = xr.Coordinates({dims.TASK: np.asarray(tasks)})
    shape = (len(steps), len(tasks))
    grid = xr.DataArray(np.zeros(shape), dims=(STEP, dims.TASK), coords=coords)
    return grid, xr.DataArray(np.zeros(len(tasks)), dims=(dims.TASK,), coords=task_coords)


def beliefs_from_evidence(
    ev: Evidence,
    credible_mass: float = 0.94,
    n_boot: int = 200,
    random_seed: int = 0,
    thresholds: dict[str, dict[str, float]] | None = None,
) -> Classification:
    """Sequential beliefs and their intervals from per-draw evidence (see the module).

    Raises
    ------
    ModelFileError
        The evidence under some task is not a number: that task's posterior holds
        values that are not finite (an edited or broken model file).
    """
    nan = np.isnan(ev.draw_loglik).any(axis=(0, 1))
    bad = [t for g, t in enumerate(ev.tasks) if nan[g]]
    if bad:
        from motionpatterns.errors import ModelFileError

        raise ModelFileError(
            f"the posterior of task(s) {', '.join(bad)} gives evidence that is not a number: "
            "its arrays hold values that are not finite"
        )

    step_ll = core.predictive_loglik(ev.draw_loglik, axis=0)  # (K, G)
    mean = core.sequential_beliefs(step_ll)
    n_draw = ev.draw_loglik.shape[0]
    w = _bootstrap_weights(n_draw, n_boot, random_seed)  # (B, S)
    top = ev.draw_loglik.max(axis=0)  # (K, G)
    scaled = np.exp(ev.draw_loglik - top).reshape(n_draw, -1)
    with np.errstate(divide="ignore"):
        boot_ll = np.log(w @ scaled).reshape(n_boot, *top.shape) + top  # (B, K, G)
    boot = core.sequential_beliefs(np.moveaxis(boot_ll, 0, -2))  # per replicate, (K, B, G)
    q = [(1 - credible_mass) / 2, (1 + credible_mass) / 2]
    lo, hi = core.quantiles(boot, q, axis=1)  # over the replicates
    grid, per_task = _belief_templates(tuple(ev.step_names), tuple(ev.tasks))
    as_da = lambda a, n: grid.copy(deep=False, data=a).rename(n)  # noqa: E731
    total = core.predictive_loglik(ev.draw_loglik.sum(axis=1), axis=0)
    task_da = lambda a: per_task.copy(deep=False, data=a)  # noqa: E731
    return Classification(
        beliefs=as_da(mean, "belief"),
        low=as_da(np.minimum(lo, mean), "belief_low"),
        high=as_da(np.maximum(hi, mean), "belief_high"),
        log_evidence=task_da(total),
        credible_mass=credible_mass,
        scores={k: task_da(v) for k, v in ev.scores.items()},
        thresholds=thresholds or {},
        partial=ev.partial,
        modes={t: _mode_posterior(v) for t, v in ev.mode_loglik.items()},
        moved=ev.moved,
    )


def _mode_posterior(mode_loglik: np.ndarray) -> np.ndarray:
    """Posterior probability of each mode of a task (one finite mode: certainly that one)."""
    if mode_loglik.size == 1 and np.isfinite(mode_loglik[0]):
        return np.ones(1)
    return core.normalise_log(mode_loglik)


def classify(
    library: MotionLibrary,
    trial: xr.Dataset,
    *,
    likelihood: str | None = None,
    partial: bool = False,
    shape_weight: float = 1.0,
    unknown_alpha: float | None = None,
    credible_mass: float = 0.94,
    max_draws: int | None = DEFAULT_MAX_DRAWS,
    random_seed: int = 0,
) -> Classification:
    """Beliefs over the library's tasks after each phase of ``trial``.

    Parameters
    ----------
    library : MotionLibrary
        The learned tasks.
    trial : xarray.Dataset
        The new trial (any trial format; position-only included).
    likelihood : {"features", "shape", "both"}, optional
        Evidence used (see :func:`evidence`); default both where trajectories
        were learned, else features.
    partial : bool
        The trial is still in progress (early classification).
    shape_weight : float
        Weight of the tempered shape log-likelihood.
    unknown_alpha : float, optional
        Probability that a genuine trial is reported unknown under the held-out
        calibration (:mod:`motionpatterns.recognize.unknown`); default
        :data:`~motionpatterns.recognize.unknown.DEFAULT_ALPHA`.
    credible_mass : float
        Mass of the belief intervals.
    max_draws, random_seed
        Posterior draws used and the seed of their subsample.
    """
    from motionpatterns.recognize import unknown

    ev = evidence(
        library,
        trial,
        likelihood=likelihood,
        partial=partial,
        shape_weight=shape_weight,
        max_draws=max_draws,
        random_seed=random_seed,
    )
    alpha = unknown.DEFAULT_ALPHA if unknown_alpha is None else float(unknown_alpha)
    return beliefs_from_evidence(ev, credible_mass, thresholds=unknown_thresholds(library, alpha))


def unknown_thresholds(library: MotionLibrary, alpha: float) -> dict[str, dict[str, float]]:
    """The library's unknown thresholds at ``alpha`` (:func:`unknown.thresholds`, cached)."""
    import json

    from motionpatterns.recognize import unknown

    calibration = getattr(library, "calibration_", {})
    # the subjects of tasks held out by subject (None: by trial), see unknown.thresholds
    groups = getattr(library, "train_groups_", {})
    key = (json.dumps([calibration, groups], sort_keys=True, default=str), float(alpha))
    kept = _kept(
        library,
        "_threshold_cache",
        key,
        lambda: unknown.thresholds(calibration, alpha=float(alpha), groups=groups),
    )
    return {t: dict(v) for t, v in kept.items()}
