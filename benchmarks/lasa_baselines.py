"""Baseline methods on the LASA handwriting data set, for a side-by-side benchmark.

Protocol. Every shape has 7 demonstrations of 1,000 samples (x, y in mm); leave one
demonstration out, 7 folds: fold k holds out demonstration k of every shape and
trains on the other 6. Series are resampled to 100 points by linear interpolation
over the sample index, for the classifier and for the generalization metrics.

* Classification: 1-NN with DTW (tslearn ``KNeighborsTimeSeriesClassifier``) on the
  resampled series; early classification at fraction f compares the first f of the
  held-out trajectory (``round(1000 f)`` samples, resampled to ``round(100 f)``
  points) with the same prefixes of the training series.
* Generalization: a prototype (100, 2) per shape from its 6 training demonstrations
  (``mean``, ``dba``, ``promp``, ``gmr``), scored against the held-out demonstration
  by :func:`rmse` (time-indexed) and :func:`dtw_distance`.

Use it from Python (it is not a package: put ``benchmarks/`` on ``sys.path``)::

    from motionpatterns.io.lasa import lasa_arrays, lasa_shapes
    from lasa_baselines import run_baselines
    table = run_baselines(lasa_arrays(), lasa_shapes("26"))

or run ``python benchmarks/lasa_baselines.py [--subset 30 26] [--folds 0 1 ...]``,
which prints one table per subset. Needs the ``lasa`` and ``bench`` extras
(``pip install "motionpatterns[lasa,bench]"``).

Measured (all 7 folds, one thread, OPENBLAS_NUM_THREADS=1; about 3.5 minutes for both
subsets on a shared 2-core machine)::

                                LASA-30        LASA-26
    1-NN DTW accuracy           0.995          0.995
      at 20 % / 40 % (prefix)   0.933 / 0.990  0.929 / 0.995
    RMSE mean / ProMP (mm)      5.324 / 5.325  3.394 / 3.395
    RMSE DBA / GMR (mm)         5.393 / 5.411  3.451 / 3.454
    DTW mean / DBA              39.8 / 31.8    20.5 / 20.0

Early accuracy at 20 % depends on where the prefix is cut: ``prefix_of="resampled"``
(the first 20 of the 100 resampled points, which end at sample 192 rather than 200)
gives 0.924 on LASA-30 (0.918 on LASA-26); 40 % and beyond are unchanged.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import importlib.util
import time
import tracemalloc
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import cache
from pathlib import Path
from types import ModuleType

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

#: points of the resampled series
N_POINTS = 100

#: fractions of the trajectory seen by the early classifier
FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)

#: basis functions per dimension of the ProMP. Tried once on LASA-26 (held-out RMSE,
#: mm): 10: 3.421, 15: 3.396, 20: 3.3945, 30: 3.3943, 40: 3.3943; beyond 20 the gain
#: is below 0.001 mm while the fit gets slower, so 20 is fixed.
PROMP_WEIGHTS_PER_DIM = 20

#: Gaussian components of the GMR model of (t, x, y)
GMR_COMPONENTS = 10

#: initialisation of the GMM's EM: tried once on LASA-26 with 10 components,
#: "random" 3.461 and "kmeans++" 3.454 mm (5 components: 3.59 / 3.58)
GMR_INIT = "kmeans++"

#: seed of the GMM's initialisation
GMR_SEED = 0

Prototype = Callable[[np.ndarray], np.ndarray]


# -- resampling ---------------------------------------------------------------------


def resample(series: np.ndarray, n: int = N_POINTS) -> np.ndarray:
    """Resample series to ``n`` points by linear interpolation over the sample index.

    Parameters
    ----------
    series : numpy.ndarray
        One series (sz, d) or a set (n_ts, sz, d).
    n : int
        Points of the result; the first and last samples are kept.

    Returns
    -------
    numpy.ndarray
        (n, d) or (n_ts, n, d).
    """
    x = np.asarray(series, dtype=float)
    if x.ndim == 2:
        return resample(x[None], n)[0]
    if x.ndim != 3:
        raise ValueError(f"expected (sz, d) or (n_ts, sz, d), got shape {x.shape}")
    sz = x.shape[1]
    pos = np.linspace(0.0, sz - 1.0, n)
    lo = np.minimum(np.floor(pos).astype(int), sz - 2) if sz > 1 else np.zeros(n, int)
    w = (pos - lo)[None, :, None]
    hi = np.minimum(lo + 1, sz - 1)
    return (1.0 - w) * x[:, lo] + w * x[:, hi]


def prefix(series: np.ndarray, fraction: float, n: int = N_POINTS) -> np.ndarray:
    """The first ``fraction`` of series, by samples, resampled to ``round(n fraction)``.

    Parameters
    ----------
    series : numpy.ndarray
        (sz, d) or (n_ts, sz, d).
    fraction : float
        In (0, 1]; the prefix keeps ``round(sz fraction)`` samples (at least 2).
    n : int
        Points of the full series; the prefix gets ``round(n fraction)`` (at least 2).

    Returns
    -------
    numpy.ndarray
        (round(n fraction), d) or (n_ts, round(n fraction), d).
    """
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    x = np.asarray(series, dtype=float)
    sz = x.shape[-2]
    keep = max(2, round(sz * fraction))
    return resample(x[..., :keep, :], max(2, round(n * fraction)))


def resampled_prefix(series: np.ndarray, fraction: float, n: int = N_POINTS) -> np.ndarray:
    """The first ``round(n fraction)`` points of series resampled to ``n`` points.

    The variant of :func:`prefix` that reproduces the earlier early-classification
    floor exactly: the prefix is cut after resampling, so at fraction 0.2 it ends at
    sample 192 of 1,000 instead of 200.

    Parameters
    ----------
    series : numpy.ndarray
        (sz, d) or (n_ts, sz, d).
    fraction : float
        In (0, 1].
    n : int
        Points of the full resampled series.

    Returns
    -------
    numpy.ndarray
        (round(n fraction), d) or (n_ts, round(n fraction), d).
    """
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    return resample(series, n)[..., : max(2, round(n * fraction)), :]


#: how early classification cuts a prefix: of the original samples (the protocol)
#: or of the resampled series
PREFIXES = {"original": prefix, "resampled": resampled_prefix}


# -- metrics ------------------------------------------------------------------------


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Time-indexed root mean squared Euclidean error between two curves.

    Parameters
    ----------
    a, b : numpy.ndarray
        Curves (n, d) of the same length.

    Returns
    -------
    float
        ``sqrt(mean_t ||a_t - b_t||^2)``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"shapes differ: {a.shape} and {b.shape}")
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


def dtw_distance(a: np.ndarray, b: np.ndarray) -> float:
    """DTW distance between two curves (:func:`tslearn.metrics.dtw`, no constraint).

    Parameters
    ----------
    a, b : numpy.ndarray
        Curves (n, d) and (m, d).

    Returns
    -------
    float
        The square root of the smallest sum of squared Euclidean distances along a
        warping path.
    """
    from tslearn.metrics import dtw

    return float(dtw(np.asarray(a, dtype=float), np.asarray(b, dtype=float)))


@cache
def _bench_classify() -> ModuleType:
    """``benchmarks/bench_classify.py``, whose calibration scores are reused here."""
    path = Path(__file__).with_name("bench_classify.py")
    spec = importlib.util.spec_from_file_location("bench_classify", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def log_loss(p_true: np.ndarray) -> float:
    """Mean negative log probability of the true class (clipped at 1e-12).

    Parameters
    ----------
    p_true : numpy.ndarray
        (n,) probability given to the true class of each item.

    Returns
    -------
    float
        The same log loss as ``bench_classify.scores``.
    """
    p = np.clip(np.asarray(p_true, dtype=float), 1e-12, 1.0)
    return float(-np.mean(np.log(p)))


def brier(probs: np.ndarray, true_idx: np.ndarray) -> float:
    """Brier score: mean over items of the squared distance to the one-hot truth.

    Parameters
    ----------
    probs : numpy.ndarray
        (n, n_classes) probabilities, rows summing to 1.
    true_idx : numpy.ndarray
        (n,) index of the true class.

    Returns
    -------
    float
        As in ``bench_classify.scores``.
    """
    probs = np.asarray(probs, dtype=float)
    return _bench_classify().scores(probs, np.asarray(true_idx, dtype=int))["brier"]


def ece(probs: np.ndarray, true_idx: np.ndarray, n_bins: int = 10) -> float:
    """Top-label expected calibration error over equal-width bins.

    Parameters
    ----------
    probs : numpy.ndarray
        (n, n_classes) probabilities.
    true_idx : numpy.ndarray
        (n,) index of the true class.
    n_bins : int
        Bins of the top probability on [0, 1].

    Returns
    -------
    float
        ``bench_classify.expected_calibration_error``.
    """
    return _bench_classify().expected_calibration_error(
        np.asarray(probs, dtype=float), np.asarray(true_idx, dtype=int), bins=n_bins
    )


# -- classification -----------------------------------------------------------------


def _stack(series: Mapping[str, np.ndarray], labels: Sequence[str]):
    x = np.concatenate([np.asarray(series[s], dtype=float) for s in labels])
    y = np.concatenate([np.full(len(series[s]), i) for i, s in enumerate(labels)])
    return x, y


def knn_dtw_fold(
    train: Mapping[str, np.ndarray],
    test: Mapping[str, np.ndarray],
    fractions: Sequence[float] = FRACTIONS,
    prefix_of: str = "original",
) -> dict:
    """1-NN DTW classification of one fold, on the full series and on prefixes.

    Parameters
    ----------
    train : mapping of str to numpy.ndarray
        Per shape, its training series (n, sz, 2) at the original sampling.
    test : mapping of str to numpy.ndarray
        Per shape, its held-out series (m, sz, 2) (or one series (sz, 2)).
    fractions : sequence of float
        Fractions of the trajectory seen; 1.0 is the full series resampled to
        :data:`N_POINTS`.
    prefix_of : {"original", "resampled"}
        Cut the prefix from the original samples, then resample (:func:`prefix`,
        the protocol), or from the resampled series (:func:`resampled_prefix`).

    Returns
    -------
    dict
        ``labels`` (the shapes, class order), ``true`` (n_test,) class indices,
        ``pred`` {fraction: (n_test,) predicted indices}, ``proba`` {fraction:
        (n_test, n_classes)} (one-hot for a 1-NN), ``fit_s`` (fit time of the full
        classifier), ``classify_s`` (n_test,) time to classify each full held-out
        trajectory on its own, resampling included.
    """
    from tslearn.neighbors import KNeighborsTimeSeriesClassifier

    cut = PREFIXES[prefix_of]
    labels = list(train)
    test = {s: np.asarray(v, dtype=float).reshape(-1, *np.shape(v)[-2:]) for s, v in test.items()}
    x_train, y_train = _stack(train, labels)
    x_test, _ = _stack(test, list(test))
    y_test = np.concatenate([np.full(len(test[s]), labels.index(s)) for s in test])
    out: dict = {"labels": labels, "true": y_test, "pred": {}, "proba": {}}
    for f in fractions:
        clf = KNeighborsTimeSeriesClassifier(n_neighbors=1, metric="dtw")
        start = time.perf_counter()
        clf.fit(cut(x_train, f), y_train)
        fit_s = time.perf_counter() - start
        out["pred"][f] = clf.predict(cut(x_test, f))
        proba = np.zeros((len(x_test), len(labels)))
        proba[:, clf.classes_] = clf.predict_proba(cut(x_test, f))
        out["proba"][f] = proba
        if f == 1.0:
            out["fit_s"] = fit_s
            times = []
            for x in x_test:
                start = time.perf_counter()
                clf.predict(resample(x)[None])
                times.append(time.perf_counter() - start)
            out["classify_s"] = np.array(times)
    return out


# -- generalization -----------------------------------------------------------------


def mean_prototype(train: np.ndarray) -> np.ndarray:
    """Arithmetic mean of the resampled series.

    Parameters
    ----------
    train : numpy.ndarray
        (n, sz, 2) demonstrations of one shape.

    Returns
    -------
    numpy.ndarray
        (100, 2) prototype.
    """
    return resample(train).mean(axis=0)


def dba_prototype(train: np.ndarray) -> np.ndarray:
    """DTW barycenter (tslearn's DBA, default settings) of the resampled series.

    DBA starts from the pointwise mean, so it needs no seed.

    Parameters
    ----------
    train : numpy.ndarray
        (n, sz, 2) demonstrations of one shape.

    Returns
    -------
    numpy.ndarray
        (100, 2) prototype.
    """
    from tslearn.barycenters import dtw_barycenter_averaging

    return np.asarray(dtw_barycenter_averaging(resample(train)))


def promp_prototype(
    train: np.ndarray, n_weights_per_dim: int = PROMP_WEIGHTS_PER_DIM
) -> np.ndarray:
    """Mean trajectory of a ProMP (movement_primitives) imitated on normalised time.

    Parameters
    ----------
    train : numpy.ndarray
        (n, sz, 2) demonstrations of one shape; imitated on their resampled
        series, at the times 0..1 of the sample index.
    n_weights_per_dim : int
        Radial basis functions per dimension.

    Returns
    -------
    numpy.ndarray
        (100, 2) mean trajectory on 100 points of normalised time.
    """
    from movement_primitives.promp import ProMP

    ys = resample(train)
    t = np.linspace(0.0, 1.0, ys.shape[1])
    promp = ProMP(n_dims=2, n_weights_per_dim=n_weights_per_dim)
    promp.imitate(np.tile(t, (len(ys), 1)), ys)
    return promp.mean_trajectory(np.linspace(0.0, 1.0, N_POINTS))


def gmr_prototype(
    train: np.ndarray,
    n_components: int = GMR_COMPONENTS,
    random_state: int = GMR_SEED,
    init_params: str = GMR_INIT,
) -> np.ndarray:
    """Gaussian mixture regression of (x, y) on normalised time (gmr).

    Parameters
    ----------
    train : numpy.ndarray
        (n, sz, 2) demonstrations of one shape; the GMM is fitted on the points
        (t, x, y) of their resampled series, t in 0..1 over the sample index.
    n_components : int
        Gaussian components.
    random_state : int
        Seed of the GMM's initialisation.
    init_params : {"kmeans++", "random"}
        Initialisation of EM (``gmr.GMM.from_samples``).

    Returns
    -------
    numpy.ndarray
        (100, 2) conditional mean of (x, y) given t on 100 points.
    """
    from gmr import GMM

    ys = resample(train)
    t = np.linspace(0.0, 1.0, ys.shape[1])
    samples = np.column_stack([np.tile(t, len(ys)), ys.reshape(-1, 2)])
    gmm = GMM(n_components=n_components, random_state=random_state)
    gmm.from_samples(samples, init_params=init_params)
    return gmm.predict(np.array([0]), np.linspace(0.0, 1.0, N_POINTS)[:, None])


#: the generalization baselines: name -> (train (n, sz, 2) -> prototype (100, 2))
PROTOTYPES: dict[str, Prototype] = {
    "mean": mean_prototype,
    "dba": dba_prototype,
    "promp": promp_prototype,
    "gmr": gmr_prototype,
}


def generalization_fold(method: Prototype, train: np.ndarray, test: np.ndarray) -> dict[str, float]:
    """Learn one shape's prototype and score it against held-out demonstrations.

    Parameters
    ----------
    method : callable
        One of :data:`PROTOTYPES`.
    train : numpy.ndarray
        (n, sz, 2) training demonstrations.
    test : numpy.ndarray
        (m, sz, 2) or (sz, 2) held-out demonstrations.

    Returns
    -------
    dict
        ``learn_s`` (seconds), ``rmse`` and ``dtw`` (means over the held-out
        demonstrations, each resampled to 100 points).
    """
    start = time.perf_counter()
    proto = method(np.asarray(train, dtype=float))
    learn_s = time.perf_counter() - start
    held = resample(np.asarray(test, dtype=float).reshape(-1, *np.shape(test)[-2:]))
    return {
        "learn_s": learn_s,
        "rmse": float(np.mean([rmse(proto, h) for h in held])),
        "dtw": float(np.mean([dtw_distance(proto, h) for h in held])),
    }


# -- the benchmark ------------------------------------------------------------------


def _split(arrays: Mapping[str, np.ndarray], shapes: Sequence[str], k: int):
    train = {s: np.delete(arrays[s], k, axis=0) for s in shapes}
    test = {s: arrays[s][k : k + 1] for s in shapes}
    return train, test


def _one_fit(method: Prototype, arrays: Mapping[str, np.ndarray], shape: str, k: int):
    def fit() -> dict[str, float]:
        return generalization_fold(method, np.delete(arrays[shape], k, axis=0), arrays[shape][k])

    return fit


def _peak_mib(func: Callable[[], object]) -> float:
    tracemalloc.start()
    try:
        func()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def run_baselines(
    arrays: Mapping[str, np.ndarray],
    subset_names: Sequence[str],
    folds: Iterable[int] = range(7),
    *,
    fractions: Sequence[float] = FRACTIONS,
    prefix_of: str = "original",
    methods: Mapping[str, Prototype] | None = None,
    progress: bool = True,
) -> pd.DataFrame:
    """Run every baseline on the leave-one-demonstration-out folds.

    Parameters
    ----------
    arrays : mapping of str to numpy.ndarray
        Per shape, its demonstrations (7, 1000, 2)
        (:func:`motionpatterns.io.lasa.lasa_arrays`).
    subset_names : sequence of str
        The shapes to use (the classes of the classifier).
    folds : iterable of int
        Fold k holds out demonstration k of every shape.
    fractions : sequence of float
        Fractions of the trajectory for early classification.
    prefix_of : {"original", "resampled"}
        How the prefixes are cut (:func:`knn_dtw_fold`).
    methods : mapping of str to callable, optional
        Generalization baselines (default :data:`PROTOTYPES`).
    progress : bool
        Show progress bars (tqdm) when standard error is a terminal.

    Returns
    -------
    pandas.DataFrame
        One row per method (``knn_dtw`` then the prototypes), columns
        ``accuracy`` (full series) and ``acc@<f>`` per fraction, ``log_loss``,
        ``brier``, ``ece`` (of the 1-NN's one-hot probabilities, full series),
        ``rmse`` and ``dtw`` (mm, means over shapes and folds), ``learn_s``
        (seconds per task: the fit time of the full classifier divided by the
        number of shapes, or one prototype's fit), ``classify_s`` (seconds to
        classify one full trajectory) and ``peak_mib`` (tracemalloc peak of fit
        + predict: for the 1-NN one fold, all fractions; for a prototype, the
        largest over the shapes of fold 0, in a separate untimed pass). The
        attributes hold ``shapes``, ``folds`` and ``wall_s``.
    """
    started = time.perf_counter()
    shapes = list(subset_names)
    folds = list(folds)
    methods = dict(PROTOTYPES if methods is None else methods)
    rows: dict[str, dict[str, float]] = {}

    preds: dict[float, list[np.ndarray]] = {f: [] for f in fractions}
    truth, proba_full, fit_s, classify_s = [], [], [], []
    for k in tqdm(folds, desc="1-NN DTW", unit="fold", disable=None if progress else True):
        train, test = _split(arrays, shapes, k)
        res = knn_dtw_fold(train, test, fractions, prefix_of)
        truth.append(res["true"])
        for f in fractions:
            preds[f].append(res["pred"][f])
        if 1.0 in res["proba"]:
            proba_full.append(res["proba"][1.0])
        fit_s.append(res.get("fit_s", np.nan))
        classify_s.append(res.get("classify_s", np.array([np.nan])))
    y = np.concatenate(truth)
    knn: dict[str, float] = {
        f"acc@{f:g}": float(np.mean(np.concatenate(preds[f]) == y)) for f in fractions
    }
    knn["accuracy"] = knn.get("acc@1", np.nan)
    if proba_full:
        proba = np.concatenate(proba_full)
        knn["log_loss"] = log_loss(proba[np.arange(y.size), y])
        knn["brier"] = brier(proba, y)
        knn["ece"] = ece(proba, y)
    knn["learn_s"] = float(np.nanmean(fit_s)) / len(shapes)
    knn["classify_s"] = float(np.nanmean(np.concatenate(classify_s)))
    train, test = _split(arrays, shapes, folds[0])
    knn["peak_mib"] = _peak_mib(lambda: knn_dtw_fold(train, test, fractions, prefix_of))
    rows["knn_dtw"] = knn

    for name, method in methods.items():
        scores = []
        jobs = [(k, s) for k in folds for s in shapes]
        for k, s in tqdm(jobs, desc=name, unit="shape", disable=None if progress else True):
            scores.append(
                generalization_fold(method, np.delete(arrays[s], k, axis=0), arrays[s][k])
            )
        peak = max(_peak_mib(_one_fit(method, arrays, s, folds[0])) for s in shapes)
        rows[name] = {
            "rmse": float(np.mean([r["rmse"] for r in scores])),
            "dtw": float(np.mean([r["dtw"] for r in scores])),
            "learn_s": float(np.mean([r["learn_s"] for r in scores])),
            "peak_mib": peak,
        }

    columns = [
        "accuracy",
        *[f"acc@{f:g}" for f in fractions],
        "log_loss",
        "brier",
        "ece",
        "rmse",
        "dtw",
        "learn_s",
        "classify_s",
        "peak_mib",
    ]
    table = pd.DataFrame.from_dict(rows, orient="index").reindex(columns=columns)
    table.index.name = "method"
    table.attrs.update(shapes=shapes, folds=folds, wall_s=time.perf_counter() - started)
    return table


def main(argv: Sequence[str] | None = None) -> int:
    """Print the baseline table of each LASA subset."""
    from motionpatterns.io.lasa import lasa_arrays, lasa_shapes

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subset", nargs="+", choices=("30", "26"), default=["30", "26"])
    ap.add_argument("--folds", nargs="+", type=int, default=list(range(7)))
    ap.add_argument("--prefix-of", choices=tuple(PREFIXES), default="original")
    args = ap.parse_args(argv)
    arrays = lasa_arrays()
    for subset in args.subset:
        table = run_baselines(arrays, lasa_shapes(subset), args.folds, prefix_of=args.prefix_of)
        print(
            f"\nLASA-{subset}: {len(table.attrs['shapes'])} shapes, folds {args.folds}, "
            f"{table.attrs['wall_s']:.0f} s"
        )
        print(table.to_string(float_format=lambda v: f"{v:.4g}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
