"""TaskClassifier as a scikit-learn estimator: parameters, arrays and trials, model selection."""

from __future__ import annotations

import inspect
import pickle

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.model_selection import cross_val_score
from sklearn.pipeline import make_pipeline
from sklearn.utils.estimator_checks import check_estimator

from motionpatterns.io.tslearn import from_tslearn, to_tslearn
from motionpatterns.model import DEFAULT_SAMPLER_CONFIG
from motionpatterns.recognize import TaskClassifier
from motionpatterns.recognize.library import MotionLibrary

RATE_HZ = 50.0


def _curves(seed: int, per_class: int = 6) -> tuple[list[np.ndarray], np.ndarray]:
    """Two classes of noisy 2-D paths (an arc, a wave) of 50 to 70 samples each."""
    rng = np.random.default_rng(seed)
    series, labels = [], []
    for label in ("arc", "wave"):
        for _ in range(per_class):
            s = np.linspace(0.0, 1.0, int(rng.integers(50, 71)))
            if label == "arc":
                x = np.c_[np.cos(np.pi * s), np.sin(np.pi * s)]
            else:
                x = np.c_[2 * s - 1, 0.5 * np.sin(3 * np.pi * s)]
            series.append(x + rng.normal(0.0, 0.02, x.shape))
            labels.append(label)
    return series, np.array(labels)


def _padded(series: list[np.ndarray]) -> np.ndarray:
    """A tslearn array (n_ts, sz, d), the shorter series NaN-padded at the end."""
    out = np.full((len(series), max(len(x) for x in series), series[0].shape[1]), np.nan)
    for i, x in enumerate(series):
        out[i, : len(x)] = x
    return out


@pytest.fixture(scope="module")
def data() -> tuple[np.ndarray, np.ndarray]:
    series, y = _curves(0)
    return _padded(series), y


@pytest.fixture(scope="module")
def held_out() -> tuple[np.ndarray, np.ndarray]:
    series, y = _curves(1, per_class=3)
    return _padded(series), y


@pytest.fixture(scope="module")
def fitted(data) -> TaskClassifier:
    X, y = data
    return TaskClassifier(rate_hz=RATE_HZ, random_state=0, method="fast").fit(X, y)


def test_defaults_are_those_of_motion_library():
    lib = inspect.signature(MotionLibrary.__init__).parameters
    est = TaskClassifier().get_params()
    shared = [n for n in lib if n != "self"]
    assert shared and all(est[n] == lib[n].default for n in shared)
    assert est["trajectory"] is True and est["method"] == "nuts"


def test_hyperparameters_are_stored_as_given_and_cloned():
    cfg = {"segment": {"n_phases": 4}}
    est = TaskClassifier(config=cfg, method="nuts", rate_hz=RATE_HZ, random_state=3)
    assert est.config is cfg  # no copying and no validation in __init__
    assert TaskClassifier(method="no such method").method == "no such method"
    twin = clone(est)
    assert twin is not est and twin.get_params() == est.get_params()
    assert twin.config == cfg and twin.config is not cfg


def test_get_set_params_round_trip():
    est = TaskClassifier(method="fast")
    params = est.get_params()
    other = TaskClassifier(trajectory=False, max_draws=50, likelihood="features", method="fast")
    assert other.set_params(**params).get_params() == params
    est.set_params(method="nuts", rate_hz=10.0)
    assert est.get_params()["method"] == "nuts" and est.rate_hz == 10.0
    with pytest.raises(ValueError, match="Invalid parameter"):
        est.set_params(no_such_parameter=1)


def test_padded_arrays_in_proba_rows_sum_to_one_columns_follow_classes(fitted, held_out):
    X, y = held_out
    assert np.isnan(X).any()  # series of different lengths
    assert fitted.classes_.tolist() == ["arc", "wave"]
    assert fitted.library_.tasks == ["arc", "wave"]
    assert fitted.n_features_in_ == 2
    proba = fitted.predict_proba(X)
    assert proba.shape == (len(X), 2)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    np.testing.assert_array_equal(fitted.predict(X), fitted.classes_[proba.argmax(axis=1)])
    assert proba[y == "arc", 0].min() > 0.9 and proba[y == "wave", 1].min() > 0.9
    assert fitted.score(X, y) == 1.0


def test_labels_of_any_order_and_type(data):
    X, y = data
    order = np.argsort(y)[::-1]  # the waves first
    codes = np.where(y[order] == "arc", 7, 2)
    clf = TaskClassifier(rate_hz=RATE_HZ, random_state=0, method="fast").fit(X[order], codes)
    assert clf.classes_.tolist() == [2, 7]  # sorted, the labels' own type
    proba = clf.predict_proba(X)
    assert proba[y == "arc", 1].min() > 0.9 and proba[y == "wave", 0].min() > 0.9
    assert clf.predict(X).tolist() == np.where(y == "arc", 7, 2).tolist()


def test_lists_of_series_and_trials_give_the_arrays_result(fitted, held_out):
    X, _ = held_out
    series = [x[~np.isnan(x).all(axis=1)] for x in X]
    trials = from_tslearn(X, rate_hz=RATE_HZ)
    expected = fitted.predict_proba(X)
    np.testing.assert_allclose(fitted.predict_proba(series), expected, rtol=1e-12)
    np.testing.assert_allclose(fitted.predict_proba(trials), expected, rtol=1e-12)


def test_to_tslearn_output_is_taken(data, held_out):
    """Trials in and the package's own tslearn export of them in: the same classifier."""
    X, y = data
    train = from_tslearn(X, rate_hz=RATE_HZ)
    test = from_tslearn(held_out[0], rate_hz=RATE_HZ)
    on_trials = TaskClassifier(rate_hz=RATE_HZ, random_state=0, method="fast").fit(train, y)
    on_arrays = TaskClassifier(rate_hz=RATE_HZ, random_state=0, method="fast").fit(
        to_tslearn(train), y
    )
    exported = to_tslearn(test)
    assert exported.shape[0] == len(test) and np.isnan(exported).any()
    np.testing.assert_allclose(
        on_trials.predict_proba(exported), on_trials.predict_proba(test), rtol=1e-12
    )
    np.testing.assert_allclose(
        on_arrays.predict_proba(exported), on_trials.predict_proba(test), rtol=1e-12
    )


def test_trials_labelled_by_their_task_attribute(data):
    X, y = data
    trials = from_tslearn(X, rate_hz=RATE_HZ)
    for t, label in zip(trials, y, strict=True):
        t.attrs["task"] = str(label)
    clf = TaskClassifier(random_state=0, method="fast").fit(trials)
    assert clf.classes_.tolist() == ["arc", "wave"]
    assert clf.score(trials, y) == 1.0


def test_cross_val_score(data):
    X, y = data
    scores = cross_val_score(
        TaskClassifier(rate_hz=RATE_HZ, random_state=0, method="fast"), X, y, cv=3
    )
    assert scores.shape == (3,) and scores.min() >= 0.75


def test_pipeline_with_a_tslearn_preprocessing_step(data, held_out):
    from tslearn.preprocessing import TimeSeriesResampler

    X, y = data
    pipe = make_pipeline(
        TimeSeriesResampler(sz=40), TaskClassifier(rate_hz=20.0, random_state=0, method="fast")
    )
    pipe.fit(X, y)
    assert pipe.score(*held_out) == 1.0
    np.testing.assert_allclose(pipe.predict_proba(held_out[0]).sum(axis=1), 1.0)
    pipe.set_params(taskclassifier__trajectory=False)
    assert pipe.fit(X, y).named_steps["taskclassifier"].library_.trajectory is False


def test_refit_pickle_order_and_parameters(data, held_out):
    """The 3-D counterparts of scikit-learn's checks that feed it 2-D arrays."""
    X, y = data
    cfg = {"align": {"n_samples": 80}}
    clf = TaskClassifier(config=cfg, rate_hz=RATE_HZ, random_state=5, method="fast")
    params = clf.get_params()
    proba = clf.fit(X, y).predict_proba(held_out[0])
    assert clf.get_params() == params and cfg == {"align": {"n_samples": 80}}
    np.testing.assert_allclose(clf.fit(X, y).predict_proba(held_out[0]), proba, rtol=1e-12)
    back = pickle.loads(pickle.dumps(clf))
    np.testing.assert_allclose(back.predict_proba(held_out[0]), proba, rtol=1e-12)
    order = np.arange(len(held_out[0]))[::-1]
    np.testing.assert_allclose(clf.predict_proba(held_out[0][order]), proba[order], rtol=1e-12)
    np.testing.assert_allclose(clf.predict_proba(held_out[0][:2]), proba[:2], rtol=1e-12)


def test_random_state_int_or_generator(data):
    X, y = data
    a = TaskClassifier(rate_hz=RATE_HZ, random_state=np.random.RandomState(4), method="fast").fit(
        X, y
    )
    assert isinstance(a.random_seed_, int)
    b = TaskClassifier(rate_hz=RATE_HZ, random_state=a.random_seed_, method="fast").fit(X, y)
    np.testing.assert_allclose(a.predict_proba(X), b.predict_proba(X), rtol=1e-12)
    with pytest.raises(ValueError, match="random_state"):
        TaskClassifier(random_state="seven", method="fast").fit(X, y)


def test_univariate_series_are_paths_along_one_axis():
    """tslearn's univariate series (n_ts, sz, 1): a rise and hold against a rise and return."""
    rng = np.random.default_rng(3)

    def series(kind: str, n: int) -> list[np.ndarray]:
        out = []
        for _ in range(n):
            s = np.linspace(0.0, 1.0, int(rng.integers(50, 71)))
            x = np.minimum(2 * s, 1.0) if kind == "hold" else np.sin(np.pi * s)
            out.append((x + rng.normal(0.0, 0.01, s.size))[:, None])
        return out

    X = _padded(series("hold", 6) + series("return", 6))
    y = np.array(["hold"] * 6 + ["return"] * 6)
    clf = TaskClassifier(rate_hz=RATE_HZ, random_state=0, method="fast").fit(X, y)
    assert clf.n_features_in_ == 1
    # a path on a line cannot turn off it: no turn is integrated out
    assert {f["turn_sd"] for f in clf.library_.task_frame_.values()} == {0.0}
    test = _padded(series("hold", 3) + series("return", 3))
    assert clf.score(test, ["hold"] * 3 + ["return"] * 3) == 1.0
    with pytest.raises(ValueError, match="d = 2 axes"):
        clf.predict(np.concatenate([test, test], axis=-1))


def test_refused_inputs_say_why(data, fitted):
    X, y = data
    with pytest.raises(ValueError, match=r"univariate series.*\(n_ts, sz, d\), d = 1"):
        TaskClassifier(method="fast").fit(X[:, :, 0], y)
    with pytest.raises(ValueError, match="requires y"):
        TaskClassifier(method="fast").fit(X)
    with pytest.raises(ValueError, match="2 classes or more"):
        TaskClassifier(method="fast").fit(X, ["arc"] * len(X))
    with pytest.raises(ValueError, match="Unknown label type"):
        TaskClassifier(method="fast").fit(X, np.linspace(0.0, 1.0, len(X)))
    with pytest.raises(ValueError, match="d = 3 axes"):
        fitted.predict_proba(np.concatenate([X, X[..., :1]], axis=-1))
    inner = X.copy()
    inner[0, 3, 1] = np.nan
    with pytest.raises(ValueError, match="only trailing all-NaN rows are padding"):
        fitted.predict(inner)


_TWO_D = (
    "scikit-learn fits it on 2-D tabular X (n_samples, n_features), which is refused: "
    "a trial is a path of 2-D or 3-D positions, an array (n_ts, sz, d); read as tslearn's "
    "(n_ts, sz) it holds univariate series, which have no path"
)

#: the checks of scikit-learn that fail, and why (all of them on 2-D X)
EXPECTED_FAILED_CHECKS: dict[str, str] = {
    name: _TWO_D
    for name in (
        "check_classifier_data_not_an_array",
        "check_classifiers_classes",
        "check_classifiers_train",
        "check_dict_unchanged",
        "check_dont_overwrite_parameters",
        "check_dtype_object",
        "check_estimators_dtypes",
        "check_estimators_fit_returns_self",
        "check_estimators_overwrite_params",
        "check_estimators_pickle",
        "check_f_contiguous_array_estimator",
        "check_fit2d_predict1d",
        "check_fit_check_is_fitted",
        "check_fit_idempotent",
        "check_fit_score_takes_y",
        "check_methods_sample_order_invariance",
        "check_methods_subset_invariance",
        "check_pipeline_consistency",
        "check_readonly_memmap_input",
        "check_supervised_y_2d",
    )
} | {
    "check_n_features_in": _TWO_D + "; n_features_in_ is d, the axes of the positions",
    "check_n_features_in_after_fitting": _TWO_D
    + "; n_features_in_ is d, the axes of the positions",
    "check_fit2d_1feature": _TWO_D + " (one feature: 1-sample univariate series)",
    "check_estimators_empty_data_messages": _TWO_D + " (the empty 3-D arrays are refused as empty)",
    "check_estimators_nan_inf": _TWO_D
    + " (in 3-D arrays NaN is end padding, elsewhere refused, inf refused)",
    "check_positive_only_tag_during_fit": _TWO_D,
}


def _messages(exc: BaseException | None) -> str:
    """The messages of an exception and of those it was raised from or during."""
    out = []
    while exc is not None:
        out.append(str(exc))
        exc = exc.__cause__ or exc.__context__
    return " | ".join(out)


# scikit-learn casts its own NaN test data to integers in one check
@pytest.mark.filterwarnings("ignore:invalid value encountered in cast:RuntimeWarning")
def test_check_estimator_fails_only_the_checks_listed():
    results = check_estimator(
        TaskClassifier(method="fast"),
        expected_failed_checks=EXPECTED_FAILED_CHECKS,
        on_fail=None,
        on_skip=None,
    )
    status = {}
    for r in results:
        status.setdefault(r["check_name"], set()).add(r["status"])
    failed = sorted(n for n, s in status.items() if "failed" in s)
    assert failed == []
    xfail = {n for n, s in status.items() if "xfail" in s}
    assert xfail == set(EXPECTED_FAILED_CHECKS)  # none passes unexpectedly
    for r in results:  # each fails on 2-D X, for no other reason
        if r["status"] == "xfail":
            assert "2-D array" in _messages(r["exception"]), r["check_name"]
    passed = {n for n, s in status.items() if s == {"passed"}}
    assert {
        "check_estimator_cloneable",
        "check_no_attributes_set_in_init",
        "check_get_params_invariance",
        "check_set_params",
        "check_estimators_unfitted",
        "check_parameters_default_constructible",
        "check_classifiers_one_label",
        "check_classifiers_regression_target",
        "check_requires_y_none",
        "check_complex_data",
        "check_estimator_sparse_array",
        "check_fit1d",
    } <= passed


@pytest.mark.slow
def test_method_nuts_samples_the_full_model(data):
    X, y = data
    keep = np.r_[0:3, 6:9]
    clf = TaskClassifier(
        trajectory=False,
        method="nuts",
        sampler_config={"draws": 60, "tune": 60, "chains": 1, "check_convergence": False},
        rate_hz=RATE_HZ,
        random_state=0,
    ).fit(X[keep], y[keep])
    post = clf.library_.model_.posterior
    assert (post.sizes["chain"], post.sizes["draw"]) == (1, 60 // DEFAULT_SAMPLER_CONFIG["thin"])
    assert clf.library_.sampler_diagnostics() is not None
    np.testing.assert_allclose(clf.predict_proba(X).sum(axis=1), 1.0)
    assert clf.score(X, y) >= 0.9
    fast = TaskClassifier(trajectory=False, rate_hz=RATE_HZ, random_state=0, method="fast").fit(
        X[keep], y[keep]
    )
    assert fast.library_.sampler_diagnostics() is None
