"""The segmentation figures of the embedded data against the simulator's truth."""

from __future__ import annotations

from motionpatterns.io import load_any
from motionpatterns.phases import segment
from motionpatterns.phases.evaluate import evaluate_trial, summarise


def test_embedded_data_meets_the_segmentation_floors(embedded_dir):
    trials = load_any(embedded_dir)
    assert len(trials) == 63
    results = [evaluate_trial(ds, segment(ds)) for ds in trials]
    rows = summarise(results)
    name, correct, median_ms, _, n = rows[-1]
    assert name == "**all**" and n > 250
    assert correct >= 0.95
    assert median_ms <= 50.0
    for name, correct, *_ in rows[:-1]:
        assert correct >= 0.85, name  # no phase is badly off
