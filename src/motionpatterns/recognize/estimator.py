"""A scikit-learn classifier of trials: :class:`TaskClassifier`.

``fit`` learns a :class:`~motionpatterns.recognize.library.MotionLibrary` with
one task per class; ``predict_proba`` gives each trial's final belief over the
tasks (:func:`~motionpatterns.recognize.classify.classify`). It follows the
scikit-learn estimator conventions (``get_params``/``set_params``, ``clone``,
``cross_val_score``, :class:`~sklearn.pipeline.Pipeline`), and takes either
trials (a list of :class:`xarray.Dataset`, any trial format) or tslearn's
time-series arrays ``(n_ts, sz, d)`` of hand positions (``d`` of 1, 2 or 3, shorter
series NaN-padded at the end; ``d`` = 1 a path along one axis), converted to
position-only trials once, where ``X`` enters ``fit`` or ``predict_proba``
(:func:`motionpatterns.io.tslearn.from_tslearn`, at ``rate_hz``).

A 2-D array is refused: under tslearn's convention it holds ``n_ts`` univariate
series, read as tabular data each row would be a single point, and the two
cannot be told apart; univariate series are given as ``(n_ts, sz, 1)``.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import xarray as xr
from scipy.sparse import issparse
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils import Tags
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.model.methods import DEFAULT_METHOD
from motionpatterns.recognize.core import DEFAULT_MAX_DRAWS

#: largest seed drawn from a random generator given as ``random_state``
_MAX_SEED = np.iinfo(np.int32).max


def _is_trials(X: Any) -> bool:
    """Whether ``X`` is a sequence of trials (datasets) rather than an array."""
    if isinstance(X, xr.Dataset):
        raise InputError(
            "is a single trial: give a list of trials (xarray.Dataset) or an array (n_ts, sz, d)",
            field="X",
        )
    if isinstance(X, np.ndarray) or not isinstance(X, Sequence) or isinstance(X, str):
        return False
    kinds = {isinstance(x, xr.Dataset) for x in X}
    if kinds == {True, False}:
        raise InputError("mixes trials (xarray.Dataset) with other items", field="X")
    return kinds == {True}


def _padded(X: Any) -> np.ndarray:
    """A float array (n_ts, sz, d) from an array or a list of (sz_i, d) series, NaN-padded."""
    if issparse(X):
        raise InputError(
            "sparse input is not supported: give an array (n_ts, sz, d) of positions",
            field="X",
        )
    if isinstance(X, np.ndarray) or hasattr(X, "__array__"):
        arr = np.asarray(X)
    else:
        items = [np.asarray(x) for x in X]
        if items and all(x.ndim == 2 for x in items) and len({x.shape[1] for x in items}) == 1:
            sz = max(x.shape[0] for x in items)
            dtype = np.result_type(float, *items)
            arr = np.full((len(items), sz, items[0].shape[1]), np.nan, dtype=dtype)
            for i, x in enumerate(items):
                arr[i, : x.shape[0]] = x
        else:
            try:
                arr = np.asarray(X)
            except ValueError as e:
                raise InputError(f"not an array (n_ts, sz, d) ({e})", field="X") from None
    if np.iscomplexobj(arr):
        raise InputError("Complex data not supported: positions are real numbers", field="X")
    try:
        arr = np.asarray(arr, dtype=float)
    except (TypeError, ValueError) as e:
        raise InputError(f"not a numeric array ({e})", field="X") from None
    if arr.ndim == 2:
        raise InputError(
            f"a 2-D array {arr.shape} is n_ts univariate series (tslearn's convention) or "
            "tabular data, and a trial is a path: give an array (n_ts, sz, d), d = 1 for "
            "paths along one axis (tslearn's to_time_series_dataset makes one)",
            field="X",
        )
    if arr.ndim != 3:
        raise InputError(f"must have shape (n_ts, sz, d), got ndim {arr.ndim}", field="X")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise InputError(f"holds no series or no samples, shape {arr.shape}", field="X")
    if np.isinf(arr).any():
        raise InputError("holds an infinite value", field="X")
    return arr


def as_trials(X: Any, rate_hz: float | None = None) -> list[xr.Dataset]:
    """Trials from a list of trials or a tslearn array (n_ts, sz, d) of hand positions.

    Parameters
    ----------
    X : list of xarray.Dataset or array_like
        Trials, returned as a list unchanged; or an array (n_ts, sz, d) with d
        in {1, 2, 3}, or a list of (sz_i, d) arrays, each series NaN-padded at its
        end to the longest (:func:`motionpatterns.io.tslearn.from_tslearn`).
    rate_hz : float, optional
        Sampling rate of the array's series; None: time is the sample index.

    Returns
    -------
    list of xarray.Dataset

    Raises
    ------
    InputError
        ``X`` is neither (a 2-D array among them), is empty, or holds a missing
        value other than trailing padding, or an infinite or complex value.
    """
    if _is_trials(X):
        return list(X)
    from motionpatterns.io.tslearn import from_tslearn

    return from_tslearn(_padded(X), rate_hz=rate_hz)


def _n_axes(trials: Sequence[xr.Dataset]) -> int:
    from motionpatterns.io.format import recorded_axes

    return recorded_axes(trials[0])


class TaskClassifier(ClassifierMixin, BaseEstimator):
    """Classify trials into learned tasks: a scikit-learn estimator.

    ``fit`` learns a :class:`~motionpatterns.recognize.library.MotionLibrary`
    with one task per class of ``y``; ``predict_proba`` is each trial's belief
    over the tasks after its last phase
    (:func:`~motionpatterns.recognize.classify.classify`). ``X`` is a list of
    trials (:class:`xarray.Dataset`, any trial format) or a tslearn array
    (n_ts, sz, d) of hand positions, d in {1, 2, 3}, shorter series NaN-padded at
    the end (see :func:`as_trials`).

    Parameters
    ----------
    config : dict, optional
        Pipeline settings (:data:`motionpatterns.pipeline.DEFAULT_CONFIG`).
    model_config, sampler_config : dict, optional
        Settings of :class:`motionpatterns.model.TaskLibrary`; ``sampler_config``
        (``draws``, ``tune``, ``chains``, ...) is used by ``method="nuts"``.
    trajectory : bool
        Include the piecewise-quadratic trajectory in the model, and with it the
        shape evidence.
    method : {"nuts", "fast"}
        ``"nuts"`` (default): the hierarchical model sampled with NUTS; ``"fast"``:
        its empirical-Bayes approximation.
    max_modes : int
        Most modes (distinct ways of doing a task) split from a task's trials.
    likelihood : {"features", "shape", "both"}, optional
        Evidence used; default both where trajectories were learned, else features.
    shape_weight : float
        Weight of the tempered shape log-likelihood.
    max_draws : int, optional
        Posterior draws used per classification; None: all.
    rate_hz : float, optional
        Sampling rate of array input (seconds = sample index / ``rate_hz``);
        None: time is the sample index. Not used for trials, which carry their time.
    random_state : int, numpy.random.RandomState or numpy.random.Generator, optional
        Seed of the fit and of the posterior draws used in classification; a
        generator gives one seed, drawn when fitting. None: a fit that is not
        reproducible and draws subsampled with seed 0.

    Attributes
    ----------
    classes_ : numpy.ndarray
        The class labels (sorted), the columns of :meth:`predict_proba`.
    library_ : MotionLibrary
        The learned tasks, named ``str(label)``.
    n_features_in_ : int
        Axes of the hand position (d) of the training trials.
    random_seed_ : int or None
        Seed given to the fit; the draw subsample of classification uses it (0 for None).

    Examples
    --------
    >>> import numpy as np
    >>> s = np.linspace(0.0, 1.0, 60)
    >>> rng = np.random.default_rng(0)
    >>> arc = np.c_[np.cos(np.pi * s), np.sin(np.pi * s)]
    >>> wave = np.c_[2 * s - 1, 0.5 * np.sin(3 * np.pi * s)]
    >>> X = np.stack([c + rng.normal(0, 0.02, c.shape) for c in [arc] * 4 + [wave] * 4])
    >>> y = ["arc"] * 4 + ["wave"] * 4
    >>> clf = TaskClassifier(rate_hz=50.0, random_state=0).fit(X, y)
    >>> clf.predict(X[[0, -1]]).tolist()
    ['arc', 'wave']
    """

    def __init__(
        self,
        config: Mapping[str, Mapping[str, Any]] | None = None,
        model_config: Mapping[str, Any] | None = None,
        sampler_config: Mapping[str, Any] | None = None,
        trajectory: bool = True,
        method: str = DEFAULT_METHOD,
        max_modes: int = 3,
        likelihood: str | None = None,
        shape_weight: float = 1.0,
        max_draws: int | None = DEFAULT_MAX_DRAWS,
        rate_hz: float | None = None,
        random_state: int | np.random.RandomState | np.random.Generator | None = None,
    ) -> None:
        self.config = config
        self.model_config = model_config
        self.sampler_config = sampler_config
        self.trajectory = trajectory
        self.method = method
        self.max_modes = max_modes
        self.likelihood = likelihood
        self.shape_weight = shape_weight
        self.max_draws = max_draws
        self.rate_hz = rate_hz
        self.random_state = random_state

    def __sklearn_tags__(self) -> Tags:
        tags = super().__sklearn_tags__()
        # two_d_array keeps its default: scikit-learn runs none of its checks on an
        # estimator that declares no 2-D input; those that feed 2-D tabular X fail
        # and are listed with their reasons in the tests
        tags.input_tags.three_d_array = True
        return tags

    def _seed(self) -> int | None:
        rs = self.random_state
        if rs is None:
            return None
        if isinstance(rs, numbers.Integral) and not isinstance(rs, bool):
            return int(rs)
        if isinstance(rs, np.random.RandomState):
            return int(rs.randint(_MAX_SEED))
        if isinstance(rs, np.random.Generator):
            return int(rs.integers(_MAX_SEED))
        raise InputError(
            f"must be an int, a numpy RandomState or Generator, or None, got {rs!r}",
            field="random_state",
        )

    def fit(self, X: Any, y: Any = None) -> TaskClassifier:
        """Learn one task per class.

        Parameters
        ----------
        X : list of xarray.Dataset or array_like (n_ts, sz, d)
            Training trials (see :func:`as_trials`).
        y : array_like, optional
            (n_ts,) class labels; default the trials' ``task`` attributes (trials only).

        Returns
        -------
        TaskClassifier
            ``self``.
        """
        from motionpatterns.recognize.library import MotionLibrary

        is_trials = _is_trials(X)
        if y is None:
            if not is_trials:
                raise InputError(
                    "requires y to be passed, but the target y is None: an array holds "
                    "no task names",
                    field="y",
                )
            y = [str(t.attrs.get("task", "")) for t in X]
        else:
            check_classification_targets(y)
        labels = np.asarray(y)
        if labels.ndim != 1:
            raise InputError(f"must be 1-D (n_ts,), got shape {labels.shape}", field="y")
        classes = np.unique(labels)
        if classes.size < 2:
            raise InputError(
                f"holds one class ({classes.tolist()}): classification needs 2 classes or more",
                field="y",
            )
        trials = as_trials(X, self.rate_hz)
        if labels.shape[0] != len(trials):
            raise InputError(f"has {labels.shape[0]} labels for {len(trials)} trials", field="y")
        names = [str(c) for c in classes]
        if len(set(names)) != len(names):
            raise InputError(f"labels {classes.tolist()} share names as text", field="y")
        by: dict[str, list[xr.Dataset]] = {n: [] for n in names}
        for trial, label in zip(trials, labels, strict=True):
            by[str(label)].append(trial)
        seed = self._seed()
        self.library_ = MotionLibrary(
            self.config,
            self.model_config,
            self.sampler_config,
            trajectory=self.trajectory,
            method=self.method,
            max_modes=self.max_modes,
        ).fit(by, random_seed=seed)
        self.classes_ = classes
        self.n_features_in_ = _n_axes(trials)
        self.random_seed_ = seed
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        """Final beliefs over the classes.

        Parameters
        ----------
        X : list of xarray.Dataset or array_like (n_ts, sz, d)
            Trials to classify (see :func:`as_trials`).

        Returns
        -------
        numpy.ndarray
            (n_ts, n_classes), columns in the order of :attr:`classes_`; rows sum to 1.
        """
        from motionpatterns.recognize.classify import classify

        check_is_fitted(self)
        trials = as_trials(X, self.rate_hz)
        if not _is_trials(X) and _n_axes(trials) != self.n_features_in_:
            raise InputError(
                f"has d = {_n_axes(trials)} axes; the classifier learned {self.n_features_in_}",
                field="X",
            )
        names = [str(c) for c in self.classes_]
        seed = 0 if self.random_seed_ is None else self.random_seed_
        rows = [
            classify(
                self.library_,
                trial,
                likelihood=self.likelihood,
                shape_weight=self.shape_weight,
                max_draws=self.max_draws,
                random_seed=seed,
            )
            .final.sel({dims.TASK: names})
            .values
            for trial in trials
        ]
        proba = np.asarray(rows, dtype=float).reshape(len(trials), len(names))
        return proba / proba.sum(axis=1, keepdims=True)

    def predict(self, X: Any) -> np.ndarray:
        """The most probable class of each trial.

        Parameters
        ----------
        X : list of xarray.Dataset or array_like (n_ts, sz, d)
            Trials to classify (see :func:`as_trials`).

        Returns
        -------
        numpy.ndarray
            (n_ts,) labels from :attr:`classes_`.
        """
        proba = self.predict_proba(X)
        return self.classes_[np.argmax(proba, axis=1)]
