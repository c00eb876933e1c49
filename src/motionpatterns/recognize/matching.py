"""1:1 matching of a new trial against a learned task prototype (paper, section III-F).

A :class:`Prototype` holds the relevant feature points of one task: the steps whose
direction class is relevant in their phase (:mod:`motionpatterns.features.relevance`),
each with its position, normalised time, phase, direction class and, for
multi-sensor trials, hand-orientation class.

Invariance
----------
Every trial, training or new, is described (:func:`motionpatterns.pipeline.describe_trial`)
with the matching feature settings :data:`MATCHING_FEATURES`: direction classes relative
to the path's own centroid (``origin="centroid"``) and an arc-length step that is a fixed
fraction of the path length, so that the classes do not change when the trajectory is
translated or uniformly scaled. The positions of a trial's relevant points are then
expressed relative to their centre of gravity (eq. 2) and divided by their mean distance
``D_avg`` to it (eqs. 3-4): ``(p - centroid) / D_avg``. For a new trial the points used
are its steps whose (phase, direction class) is relevant in the prototype, normalised by
their own centroid and ``D_avg``.

Prototype points
----------------
By default (``n_bins=20``) the prototype's points are means over the training trials:
the normalised relevant points are grouped by phase, direction class and normalised-time
bin (``floor(ntime * n_bins)``); a group seen in at least ``min_support`` of the trials
gives one point at the mean position and mean normalised time of its members; its
orientation is the set of orientation classes of its members (space-separated, most
frequent first), since the grasp may differ between demonstrators. ``n_bins=None`` keeps
every relevant point of every training trial (pooled), each with its own class.

Matching (eq. 5)
----------------
Candidate pairs ``(i, j)`` join a prototype point ``i`` and a query point ``j`` of the
same phase and the same direction class. For a candidate

``P_ij = exp(-alpha * D_curv) * exp(-beta * D_hor)``

with ``D_curv`` the Euclidean distance between the two normalised positions and
``D_hor`` 0 when the query point's orientation class is one of the prototype point's
classes, 1 otherwise (0 for position-only data, or where either class is missing);
``P_ij = 0`` for other pairs.
The proportionality constant of eq. 5 is 1, so ``P_ij`` lies in ``(0, 1]``. A pair is
an active match (``E_ij = 1``) when ``P_ij > 0`` and ``P_ij > max_j P_ij - e``. The
probability of the match is the mean over prototype points of their best
``max_j P_ij`` (0 for a point without candidate); the score of a phase is the same
mean over the prototype points of that phase. The trial matches when the probability
is at least ``threshold``.

Defaults (:data:`DEFAULT_ALPHA`, :data:`DEFAULT_BETA`, :data:`DEFAULT_E`,
:data:`DEFAULT_THRESHOLD`) were chosen on the embedded data set: prototypes learned
from six trials of a task (two per subject, three different splits) accept all held-out
trials of the same task (lowest probability 0.71) and reject all trials of the other
tasks (highest probability 0.62).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr
from numpy.typing import NDArray

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.features import dataset as fds
from motionpatterns.features.relevance import (
    DEFAULT_MIN_FREQUENCY,
    relevance_table,
)
from motionpatterns.features.relevance import (
    DEFAULT_THRESHOLD as DEFAULT_RELEVANCE_THRESHOLD,
)
from motionpatterns.pipeline import TrialDescription, describe_trial, merge_config

#: feature settings of matching; ``fraction`` is kept when the user gives one
MATCHING_FEATURES: dict[str, Any] = {"origin": "centroid", "step": None, "fraction": 1.0 / 200.0}
#: weight of the spatial distance in eq. 5 (per unit of ``D_avg``)
DEFAULT_ALPHA = 0.5
#: weight of an orientation disagreement in eq. 5
DEFAULT_BETA = 1.0
#: tolerance of an active match below the best ``P_ij`` of a prototype point
DEFAULT_E = 0.05
#: least match probability for a trial to match
DEFAULT_THRESHOLD = 0.65
#: normalised-time bins of the mean prototype points
DEFAULT_N_BINS = 20
#: least fraction of training trials supporting a mean prototype point
DEFAULT_MIN_SUPPORT = 0.5
#: version of the plain-data form of a prototype (:meth:`Prototype.to_dict`)
PROTOTYPE_FORMAT = 1
_PROTOTYPE_KEYS = (
    "task",
    "config",
    "phases",
    "axes",
    "position",
    "ntime",
    "phase",
    "direction",
    "orientation",
    "support",
    "relevance",
    "n_trials",
)
_RELEVANCE_COLUMNS = ("phase", "feature", "kind", "fraction_of_trials", "relevant")
#: columns of :attr:`MatchResult.pairs`
PAIR_COLUMNS = (
    "prototype",
    "query",
    "phase",
    "direction",
    "orientation_prototype",
    "orientation_query",
    "d_curv",
    "d_hor",
    "p",
)


def matching_config(
    config: Mapping[str, Mapping[str, Any]] | None = None, task: str | None = None
) -> dict[str, dict[str, Any]]:
    """The pipeline settings of matching: the user's config with invariant features.

    Parameters
    ----------
    config : dict, optional
        Sections merged into :data:`motionpatterns.pipeline.DEFAULT_CONFIG`.
    task : str, optional
        Task of the prototype. When the ``segment.grammar`` setting is None it is set
        to this task's built-in grammar (``"default"`` for a task without one), so
        that a new trial is cut into the prototype's phases whatever its own
        ``task`` attribute says.

    Returns
    -------
    dict
        The merged config with ``features.origin = "centroid"``, ``features.step =
        None`` and ``features.fraction`` the user's, else 1/200.
    """
    from motionpatterns.phases.grammar import GRAMMARS

    cfg = merge_config(config)
    user_fraction = cfg["features"].get("fraction")
    cfg["features"].update(MATCHING_FEATURES)
    if user_fraction is not None:
        cfg["features"]["fraction"] = float(user_fraction)
    if cfg["segment"]["grammar"] is None and task is not None:
        cfg["segment"]["grammar"] = task if task in GRAMMARS else "default"
    return cfg


@dataclass(frozen=True, eq=False)
class Prototype:
    """Relevant feature points of one task in normalised (invariant) coordinates.

    Attributes
    ----------
    task : str
        Task name.
    config : dict
        Pipeline settings used for the training trials and for every matched trial
        (:func:`matching_config`).
    phases : tuple of str
        Phase names of the task.
    axes : tuple of str
        Axis names of the positions.
    position : numpy.ndarray, shape (n, ndim)
        Normalised positions ``(p - centroid) / D_avg``.
    ntime : numpy.ndarray, shape (n,)
        Normalised time of each point (fraction of the trial duration).
    phase : numpy.ndarray of str, shape (n,)
        Phase of each point.
    direction : numpy.ndarray of str, shape (n,)
        Direction class of each point.
    orientation : numpy.ndarray of str, shape (n,), or None
        Hand-orientation classes of each point, space-separated, most frequent
        first ("" where missing); None for position-only data.
    support : numpy.ndarray, shape (n,)
        Fraction of the training trials that contribute to each point.
    relevance : pandas.DataFrame
        :func:`motionpatterns.features.relevance.relevance_table` of the direction
        classes.
    n_trials : int
        Number of training trials.
    """

    task: str
    config: dict[str, dict[str, Any]]
    phases: tuple[str, ...]
    axes: tuple[str, ...]
    position: NDArray[np.float64]
    ntime: NDArray[np.float64]
    phase: NDArray[np.str_]
    direction: NDArray[np.str_]
    orientation: NDArray[np.str_] | None
    support: NDArray[np.float64]
    relevance: pd.DataFrame = field(repr=False)
    n_trials: int = 0

    def __post_init__(self) -> None:
        if self.position.ndim != 2 or self.position.shape[0] == 0:
            raise InputError("prototype has no feature point", field="position")
        n = self.position.shape[0]
        if self.position.shape[1] != len(self.axes):
            raise InputError(f"needs {len(self.axes)} columns (axes)", field="position")
        for name in ("ntime", "phase", "direction", "support"):
            if np.shape(getattr(self, name)) != (n,):
                raise InputError(f"needs {n} values", field=name)
        if self.orientation is not None and np.shape(self.orientation) != (n,):
            raise InputError(f"needs {n} values", field="orientation")

    @property
    def n_points(self) -> int:
        """Number of prototype points."""
        return int(self.position.shape[0])

    @property
    def relevant_classes(self) -> frozenset[tuple[str, str]]:
        """The relevant ``(phase, direction class)`` pairs."""
        rel = self.relevance[self.relevance["relevant"].astype(bool)]
        return frozenset(zip(rel["phase"].astype(str), rel["feature"].astype(str), strict=True))

    def points(self) -> pd.DataFrame:
        """The prototype points as a table.

        Returns
        -------
        pandas.DataFrame
            Columns ``phase``, ``direction``, ``orientation`` (when present), one per
            axis, ``ntime`` and ``support``; index = prototype point index.
        """
        df = pd.DataFrame({"phase": self.phase, "direction": self.direction})
        if self.orientation is not None:
            df["orientation"] = self.orientation
        for k, a in enumerate(self.axes):
            df[a] = self.position[:, k]
        df["ntime"] = self.ntime
        df["support"] = self.support
        return df

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data (lists, strings, numbers) that :meth:`from_dict` reads back.

        Used to store a task's prototype in a library file without pickle.
        """
        return {
            "format": PROTOTYPE_FORMAT,
            "task": self.task,
            "config": self.config,
            "phases": list(self.phases),
            "axes": list(self.axes),
            "position": self.position.tolist(),
            "ntime": self.ntime.tolist(),
            "phase": [str(v) for v in self.phase],
            "direction": [str(v) for v in self.direction],
            "orientation": (
                None if self.orientation is None else [str(v) for v in self.orientation]
            ),
            "support": self.support.tolist(),
            "relevance": {
                str(c): [v.item() if isinstance(v, np.generic) else v for v in self.relevance[c]]
                for c in self.relevance.columns
            },
            "n_trials": int(self.n_trials),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Prototype:
        """Rebuild a prototype from :meth:`to_dict`, checking every field.

        Raises
        ------
        InputError
            A missing or ill-typed field, non-finite numbers, or arrays whose
            lengths disagree.
        """
        if not isinstance(data, Mapping):
            raise InputError(f"expected a mapping, got {type(data).__name__}", field="prototype")
        if data.get("format") != PROTOTYPE_FORMAT:
            raise InputError(
                f"unknown format {data.get('format')!r}, expected {PROTOTYPE_FORMAT}",
                field="prototype.format",
            )
        missing = [k for k in _PROTOTYPE_KEYS if k not in data]
        if missing:
            raise InputError(f"missing {missing}", field="prototype")

        def floats(name: str, ndim: int) -> NDArray[np.float64]:
            try:
                arr = np.asarray(data[name], dtype=float)
            except (TypeError, ValueError) as exc:
                raise InputError("not numbers", field=f"prototype.{name}") from exc
            if arr.ndim != ndim or not np.all(np.isfinite(arr)):
                raise InputError(
                    f"needs a finite {ndim}-d array, got shape {arr.shape}",
                    field=f"prototype.{name}",
                )
            return arr

        def strings(name: str) -> list[str]:
            v = data[name]
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                raise InputError("needs a list of strings", field=f"prototype.{name}")
            return v

        rel = data["relevance"]
        if not isinstance(rel, Mapping) or not {"phase", "feature", "relevant"} <= set(rel):
            raise InputError(
                "needs columns phase, feature and relevant", field="prototype.relevance"
            )
        try:
            # JSON written with sorted keys: the table's own column order first
            names = [str(k) for k in rel]
            first = [c for c in _RELEVANCE_COLUMNS if c in names]
            order = first + [c for c in names if c not in first]
            relevance = pd.DataFrame({c: list(rel[c]) for c in order})
        except (TypeError, ValueError) as exc:
            raise InputError(f"not a table ({exc})", field="prototype.relevance") from exc
        if not all(isinstance(v, bool) for v in relevance["relevant"]):
            raise InputError("'relevant' needs booleans", field="prototype.relevance")
        config = data["config"]
        if not isinstance(config, Mapping) or not all(
            isinstance(v, Mapping) for v in config.values()
        ):
            raise InputError("needs a mapping of sections", field="prototype.config")
        orientation = None if data["orientation"] is None else strings("orientation")
        n_trials = data["n_trials"]
        if not isinstance(n_trials, int) or n_trials < 0:
            raise InputError(f"needs an integer >= 0, got {n_trials!r}", field="prototype.n_trials")
        if not isinstance(data["task"], str):
            raise InputError("needs a string", field="prototype.task")
        return cls(
            task=data["task"],
            config=merge_config(config),
            phases=tuple(strings("phases")),
            axes=tuple(strings("axes")),
            position=floats("position", 2),
            ntime=floats("ntime", 1),
            phase=np.asarray(strings("phase"), dtype=str),
            direction=np.asarray(strings("direction"), dtype=str),
            orientation=None if orientation is None else np.asarray(orientation, dtype=str),
            support=floats("support", 1),
            relevance=relevance,
            n_trials=n_trials,
        )


@dataclass(frozen=True, eq=False)
class MatchResult:
    """Outcome of :func:`match`.

    Attributes
    ----------
    task : str
        Task of the prototype.
    matched : bool
        ``probability >= threshold``.
    probability : float
        Mean over prototype points of their best ``P_ij`` (in [0, 1]).
    pairs : pandas.DataFrame
        Active matches, columns :data:`PAIR_COLUMNS`: ``prototype`` and ``query``
        point indices, ``phase``, ``direction``, both orientation classes,
        ``d_curv``, ``d_hor`` and ``p`` (``P_ij``).
    phase_scores : dict of str to float
        Mean best ``P_ij`` of the prototype points of each phase (NaN for a phase
        without prototype point).
    n_prototype, n_query : int
        Number of prototype points and of query points used.
    parameters : dict
        ``alpha``, ``beta``, ``e`` and ``threshold``.
    """

    task: str
    matched: bool
    probability: float
    pairs: pd.DataFrame = field(repr=False)
    phase_scores: dict[str, float]
    n_prototype: int
    n_query: int
    parameters: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (NaN scores become None)."""

        def num(v: float) -> float | None:
            return None if not np.isfinite(v) else float(v)

        pairs = []
        for rec in self.pairs.to_dict("records"):
            pairs.append(
                {
                    k: (int(v) if k in ("prototype", "query") else num(v))
                    if k in ("prototype", "query", "d_curv", "d_hor", "p")
                    else str(v)
                    for k, v in rec.items()
                }
            )
        return {
            "task": self.task,
            "matched": bool(self.matched),
            "probability": float(self.probability),
            "phase_scores": {k: num(v) for k, v in self.phase_scores.items()},
            "n_prototype": int(self.n_prototype),
            "n_query": int(self.n_query),
            "parameters": {k: float(v) for k, v in self.parameters.items()},
            "pairs": pairs,
        }


# -- feature points of one trial -----------------------------------------------------------


def _steps(features: xr.Dataset) -> pd.DataFrame:
    """Phase, classes, position and normalised time of every step of a trial."""
    n = features.sizes.get(dims.STEP, 0)
    df = pd.DataFrame(
        {
            "phase": (
                fds.decode(features[dims.PHASE]).values.astype(str)
                if dims.PHASE in features.data_vars
                else np.full(n, fds.WHOLE_TRIAL_PHASE)
            ),
            "direction": fds.decode(features[dims.DIRECTION]).values.astype(str),
        }
    )
    if dims.ORIENTATION in features.data_vars:
        df["orientation"] = fds.decode(features[dims.ORIENTATION]).values.astype(str)
    pos = features[fds.POINT_POSITION].transpose(dims.STEP, dims.AXIS).values
    for k, a in enumerate(features[dims.AXIS].values):
        df[str(a)] = pos[:, k]
    df["ntime"] = features[fds.POINT_NTIME].values
    return df


def normalise_points(positions: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """Points relative to their centre of gravity, divided by their mean distance to it.

    Parameters
    ----------
    positions : numpy.ndarray, shape (n, ndim)
        Feature points.

    Returns
    -------
    normalised : numpy.ndarray, shape (n, ndim)
        ``(p - centroid) / D_avg`` (eqs. 2-4); zeros when ``D_avg`` is 0.
    d_avg : float
        Mean Euclidean distance of the points to their centroid.
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[0] == 0:
        raise InputError(f"needs a non-empty (n, ndim) array, got shape {p.shape}")
    centred = p - p.mean(axis=0)
    d_avg = float(np.linalg.norm(centred, axis=1).mean())
    if not np.isfinite(d_avg):
        raise InputError("feature points contain NaN or infinity", field="position")
    return (centred / d_avg if d_avg > 0 else np.zeros_like(centred)), d_avg


def _relevant_steps(
    steps: pd.DataFrame, classes: frozenset[tuple[str, str]], axes: Sequence[str]
) -> pd.DataFrame:
    """The steps of relevant (phase, direction) with normalised positions (may be empty)."""
    keep = np.fromiter(
        ((p, d) in classes for p, d in zip(steps["phase"], steps["direction"], strict=True)),
        dtype=bool,
        count=len(steps),
    )
    out = steps.loc[keep].reset_index(drop=True)
    if len(out):
        norm, _ = normalise_points(out[list(axes)].to_numpy(dtype=float))
        out[list(axes)] = norm
    return out


def _described(ds: xr.Dataset, cfg: Mapping[str, Mapping[str, Any]]) -> TrialDescription:
    """The trial's description (:func:`describe_trial`); an InputError without feature point."""
    d = describe_trial(ds, cfg)
    if d.features.sizes.get(dims.STEP, 0) == 0:
        raise InputError(
            "trial has no feature point (path too short or constant)",
            path=ds.attrs.get("source"),
            field=dims.STEP,
        )
    return d


def _describe(ds: xr.Dataset, cfg: Mapping[str, Mapping[str, Any]]) -> tuple[pd.DataFrame, list]:
    d = _described(ds, cfg)
    return _steps(d.features), d.phase_names


# -- learning -------------------------------------------------------------------------------


def _classes_seen(values: pd.Series) -> str:
    """Classes of a group, most frequent first (ties by name), space-separated."""
    counts = values[values != ""].value_counts()
    order = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
    return " ".join(str(k) for k, _ in order)


def _described_trials(
    trials: Sequence[xr.Dataset], cfg: dict[str, dict[str, Any]]
) -> tuple[dict[str, xr.Dataset], list[str]]:
    """The feature points of each trial (keyed ``k:trial_id``) and their common phases.

    Raises
    ------
    InputError
        A trial without feature point, or trials with different phases.
    """
    feats: dict[str, xr.Dataset] = {}
    phase_names: list[str] | None = None
    for k, ds in enumerate(trials):
        d = _described(ds, cfg)
        if phase_names is None:
            phase_names = d.phase_names
        elif d.phase_names != phase_names:
            raise InputError(
                f"phases {d.phase_names} differ from {phase_names}",
                path=ds.attrs.get("source"),
                field=dims.PHASE,
            )
        feats[f"{k}:{ds.attrs.get('trial_id', k)}"] = d.features
    assert phase_names is not None
    return feats, phase_names


def prototype_from_trials(
    trials: Sequence[xr.Dataset],
    config: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    threshold: float = DEFAULT_RELEVANCE_THRESHOLD,
    min_frequency: float = DEFAULT_MIN_FREQUENCY,
    n_bins: int | None = DEFAULT_N_BINS,
    min_support: float = DEFAULT_MIN_SUPPORT,
    task: str | None = None,
) -> Prototype:
    """Learn the prototype of a task from its trials.

    Parameters
    ----------
    trials : sequence of xarray.Dataset
        Trials of one task (at least one); position-only trials need the
        ``segment.n_phases`` (or ``names``) setting as for any description.
    config : dict, optional
        Pipeline settings; the matching feature settings are applied on top
        (:func:`matching_config`).
    threshold, min_frequency : float
        Relevance selection of the direction classes
        (:func:`motionpatterns.features.relevance.relevance`).
    n_bins : int or None
        Normalised-time bins of the mean prototype points; None keeps the pooled
        relevant points of all trials.
    min_support : float
        Least fraction of trials in a (phase, class, bin) group for it to give a mean
        point (ignored when ``n_bins`` is None).
    task : str, optional
        Task name; default the trials' common ``task`` attribute.

    Returns
    -------
    Prototype

    Raises
    ------
    InputError
        No trials, trials of several tasks or with different phases, a trial
        without feature point, or no relevant point at all.
    """
    if len(trials) == 0:
        raise InputError("no trials given", field="trials")
    if n_bins is not None and int(n_bins) < 1:
        raise InputError(f"must be >= 1 or None, got {n_bins}", field="n_bins")
    if not 0.0 <= min_support <= 1.0:
        raise InputError(f"must lie in [0, 1], got {min_support}", field="min_support")
    if task is None:
        names = {str(ds.attrs.get("task", "")) for ds in trials}
        if len(names) != 1:
            raise InputError(f"trials of several tasks: {sorted(names)}", field="task")
        task = names.pop()
    cfg = matching_config(config, task)
    feats, phase_names = _described_trials(trials, cfg)
    first = next(iter(feats.values()))
    axes = tuple(str(a) for a in first[dims.AXIS].values)
    has_ori = all(dims.ORIENTATION in f.data_vars for f in feats.values())
    table = relevance_table(
        feats, min_frequency=min_frequency, threshold=threshold, kinds=[dims.DIRECTION]
    )
    classes = frozenset(
        zip(
            table.loc[table["relevant"], "phase"].astype(str),
            table.loc[table["relevant"], "feature"].astype(str),
            strict=True,
        )
    )
    frames = []
    for k, f in enumerate(feats.values()):
        rel = _relevant_steps(_steps(f), classes, axes)
        if len(rel):
            rel["trial"] = k
            frames.append(rel)
    if not frames:
        raise InputError(
            "no relevant feature point: lower threshold or min_frequency", field="trials"
        )
    pts = pd.concat(frames, ignore_index=True)
    if not has_ori:
        pts = pts.drop(columns="orientation", errors="ignore")
    n_trials = len(trials)
    if n_bins is None:
        pts["support"] = 1.0 / n_trials
        grouped = pts
    else:
        pts["bin"] = np.minimum((pts["ntime"].to_numpy() * n_bins).astype(int), n_bins - 1)
        keys = ["phase", "direction", "bin"]
        agg: dict[str, Any] = {a: "mean" for a in axes}
        agg["ntime"] = "mean"
        agg["trial"] = "nunique"
        if has_ori:
            agg["orientation"] = _classes_seen
        grouped = pts.groupby(keys, sort=False).agg(agg).reset_index()
        grouped["support"] = grouped["trial"] / n_trials
        grouped = grouped[grouped["support"] >= min_support - 1e-12]
        if grouped.empty:
            raise InputError(
                "no prototype point reaches min_support: lower it or use n_bins=None",
                field="min_support",
            )
    order = np.lexsort((grouped["ntime"].to_numpy(), _phase_rank(grouped["phase"], phase_names)))
    grouped = grouped.iloc[order].reset_index(drop=True)
    return Prototype(
        task=str(task),
        config=cfg,
        phases=tuple(phase_names),
        axes=axes,
        position=grouped[list(axes)].to_numpy(dtype=float),
        ntime=grouped["ntime"].to_numpy(dtype=float),
        phase=grouped["phase"].to_numpy(dtype=str),
        direction=grouped["direction"].to_numpy(dtype=str),
        orientation=grouped["orientation"].to_numpy(dtype=str) if has_ori else None,
        support=grouped["support"].to_numpy(dtype=float),
        relevance=table,
        n_trials=n_trials,
    )


def _phase_rank(phase: pd.Series, names: Sequence[str]) -> NDArray[np.int64]:
    rank = {p: i for i, p in enumerate(names)}
    return np.array([rank.get(str(p), len(names)) for p in phase], dtype=np.int64)


# -- matching -------------------------------------------------------------------------------


def _check_parameters(alpha: float, beta: float, e: float, threshold: float) -> None:
    for name, v in (("alpha", alpha), ("beta", beta), ("e", e)):
        if not (np.isfinite(v) and v >= 0):
            raise InputError(f"must be a finite number >= 0, got {v!r}", field=name)
    if not 0.0 <= threshold <= 1.0:
        raise InputError(f"must lie in [0, 1], got {threshold!r}", field="threshold")


def match(
    prototype: Prototype,
    trial: xr.Dataset,
    *,
    alpha: float = DEFAULT_ALPHA,
    beta: float = DEFAULT_BETA,
    e: float = DEFAULT_E,
    threshold: float = DEFAULT_THRESHOLD,
) -> MatchResult:
    """Match a new trial against a task prototype (eq. 5).

    Parameters
    ----------
    prototype : Prototype
        From :func:`prototype_from_trials`.
    trial : xarray.Dataset
        The new trial, described with ``prototype.config``.
    alpha : float
        Weight of the normalised spatial distance ``D_curv``.
    beta : float
        Weight of the orientation disagreement ``D_hor``.
    e : float
        Tolerance of an active match below a prototype point's best ``P_ij``.
    threshold : float
        Least probability for ``matched``.

    Returns
    -------
    MatchResult

    Raises
    ------
    InputError
        An empty or invalid prototype, a trial without feature point, or bad
        parameters.
    """
    if not isinstance(prototype, Prototype):
        raise InputError(f"expected a Prototype, got {type(prototype).__name__}", field="prototype")
    _check_parameters(alpha, beta, e, threshold)
    steps, _ = _describe(trial, prototype.config)
    axes = list(prototype.axes)
    missing = [a for a in axes if a not in steps.columns]
    if missing:
        raise InputError(
            f"trial lacks the prototype's axes {missing}",
            path=trial.attrs.get("source"),
            field=dims.AXIS,
        )
    query = _relevant_steps(steps, prototype.relevant_classes, axes)
    use_ori = prototype.orientation is not None and "orientation" in query.columns
    best = np.zeros(prototype.n_points)
    rows: list[dict[str, Any]] = []
    q_pos = query[axes].to_numpy(dtype=float) if len(query) else np.empty((0, len(axes)))
    q_phase = query["phase"].to_numpy(dtype=str) if len(query) else np.empty(0, dtype=str)
    q_dir = query["direction"].to_numpy(dtype=str) if len(query) else np.empty(0, dtype=str)
    q_ori = query["orientation"].to_numpy(dtype=str) if use_ori else None
    for i in range(prototype.n_points):
        cand = np.flatnonzero((q_phase == prototype.phase[i]) & (q_dir == prototype.direction[i]))
        if cand.size == 0:
            continue
        d_curv = np.linalg.norm(q_pos[cand] - prototype.position[i], axis=1)
        if use_ori and prototype.orientation is not None and q_ori is not None:
            seen = prototype.orientation[i].split()
            qo = q_ori[cand]
            d_hor = np.array([bool(seen) and o != "" and o not in seen for o in qo], dtype=float)
        else:
            d_hor = np.zeros(cand.size)
        p = np.exp(-alpha * d_curv) * np.exp(-beta * d_hor)
        best[i] = float(p.max())
        active = np.flatnonzero((p > 0) & (p > best[i] - e))
        for k in active:
            j = int(cand[k])
            rows.append(
                {
                    "prototype": i,
                    "query": j,
                    "phase": str(prototype.phase[i]),
                    "direction": str(prototype.direction[i]),
                    "orientation_prototype": (
                        str(prototype.orientation[i]) if prototype.orientation is not None else ""
                    ),
                    "orientation_query": str(q_ori[j]) if q_ori is not None else "",
                    "d_curv": float(d_curv[k]),
                    "d_hor": float(d_hor[k]),
                    "p": float(p[k]),
                }
            )
    pairs = pd.DataFrame(rows, columns=list(PAIR_COLUMNS))
    probability = float(np.clip(best.mean(), 0.0, 1.0))
    scores = {}
    for ph in prototype.phases:
        sel = prototype.phase == ph
        scores[ph] = float(best[sel].mean()) if sel.any() else float("nan")
    return MatchResult(
        task=prototype.task,
        matched=bool(probability >= threshold),
        probability=probability,
        pairs=pairs,
        phase_scores=scores,
        n_prototype=prototype.n_points,
        n_query=len(query),
        parameters={"alpha": alpha, "beta": beta, "e": e, "threshold": threshold},
    )
