"""The ways a model is fitted: NUTS on the hierarchical model, or its fast approximation.

NUTS samples the hierarchical model of :mod:`motionpatterns.model.builder`; it is
the default everywhere (``learn``, :class:`~motionpatterns.recognize.MotionLibrary`,
:class:`~motionpatterns.recognize.TaskClassifier`, the demo). ``fast`` is the
approximation of :mod:`motionpatterns.model.fast`: milliseconds per task instead
of seconds, with the shared hyperparameters plugged in at empirical-Bayes modes
where NUTS integrates over them, so its relevance and early beliefs can differ
from the model's (measured in ``benchmarks/bench_fast_vs_nuts.py``); whatever
shows its results says "approximate".
"""

from __future__ import annotations

from motionpatterns.errors import InputError

NUTS = "nuts"
FAST = "fast"
FIT_METHODS: tuple[str, ...] = (NUTS, FAST)
DEFAULT_METHOD = NUTS

_LABELS = {
    NUTS: "NUTS on the hierarchical model",
    FAST: "fast empirical-Bayes approximation (approximate: may differ from NUTS)",
}


def check_method(method: object) -> str:
    """``method`` if it is one of :data:`FIT_METHODS`, else an :class:`InputError`."""
    if method not in FIT_METHODS:
        raise InputError(
            f"unknown method {method!r}; use one of {', '.join(map(repr, FIT_METHODS))}",
            field="method",
        )
    return str(method)


def method_label(method: str) -> str:
    """How a fit by ``method`` is named where its results are shown."""
    return _LABELS.get(method, method)
