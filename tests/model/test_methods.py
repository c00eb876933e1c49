"""NUTS on the hierarchical model is what every surface uses unless told otherwise."""

from __future__ import annotations

import inspect

import pytest

from motionpatterns import cli
from motionpatterns.errors import InputError
from motionpatterns.model.methods import (
    DEFAULT_METHOD,
    FIT_METHODS,
    NUTS,
    check_method,
    method_label,
)
from motionpatterns.recognize import MotionLibrary, TaskClassifier
from motionpatterns.recognize.store import learn_task


def test_the_default_is_nuts_everywhere() -> None:
    assert DEFAULT_METHOD == NUTS
    assert MotionLibrary().method == NUTS
    assert TaskClassifier().method == NUTS
    assert inspect.signature(learn_task).parameters["method"].default == NUTS
    args = cli.build_parser().parse_args(["learn", "x.nc", "--task", "t", "--out", "m/"])
    assert args.method == NUTS


@pytest.mark.parametrize("bad", ["NUTS", "advi", "", None, 1])
def test_an_unknown_method_is_refused_naming_the_field(bad) -> None:
    with pytest.raises(InputError, match="method"):
        check_method(bad)


def test_the_fast_path_is_labelled_approximate() -> None:
    assert [check_method(m) for m in FIT_METHODS] == list(FIT_METHODS)
    assert "approximate" in method_label("fast")
    assert "approximate" not in method_label(NUTS)
