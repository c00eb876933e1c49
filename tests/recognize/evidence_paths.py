"""The evidence of a trial by the stacked path and task by task, for equality tests."""

from __future__ import annotations

import importlib

import numpy as np


def stacked_and_task_by_task(monkeypatch, lib, trial, **kw):
    """The evidence, and the same with every task's shape scored on its own.

    Complete trials and trials in progress (``partial``) alike.
    """
    mod = importlib.import_module("motionpatterns.recognize.classify")
    stacked = mod.evidence(lib, trial, **kw)
    with monkeypatch.context() as m:
        m.setattr(mod, "_complete_shape_steps", lambda *a, **k: None)
        m.setattr(mod, "_partial_shape_steps", lambda *a, **k: None)
        single = mod.evidence(lib, trial, **kw)
    return stacked, single


def assert_same_evidence(a, b):
    """Equal per-draw evidence, scores, mode log-likelihoods and shape parts."""
    np.testing.assert_allclose(a.draw_loglik, b.draw_loglik, rtol=1e-12, atol=1e-9)
    for kind in b.scores:
        np.testing.assert_allclose(a.scores[kind], b.scores[kind], rtol=1e-12)
    assert a.mode_loglik.keys() == b.mode_loglik.keys()
    for task in b.mode_loglik:
        np.testing.assert_allclose(a.mode_loglik[task], b.mode_loglik[task], rtol=1e-12)
    assert a.shape_parts.keys() == b.shape_parts.keys()
    for task, (steps, mix) in b.shape_parts.items():
        np.testing.assert_allclose(a.shape_parts[task][0], steps, rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(a.shape_parts[task][1], mix)
