"""The demo's data: the embedded folder, the trials given, or the same data set simulated.

The demo itself runs from a wheel in an empty folder in ``.ci/wheel-check`` (part of
``make test``), which checks its report, figures and output.
"""

from __future__ import annotations

import filecmp
from pathlib import Path

import pytest

from motionpatterns.demo import demo_data
from motionpatterns.errors import InputError


def test_the_simulated_data_set_of_seed_0_is_the_embedded_one(embedded_dir, tmp_path):
    lines: list[str] = []
    with demo_data(simulate_into=tmp_path / "sim", seed=0, notice=lines.append) as folder:
        assert folder == tmp_path / "sim"
        written = sorted(p.name for p in folder.glob("*.nc"))
        assert written == sorted(p.name for p in embedded_dir.glob("*.nc"))
        _, mismatch, errors = filecmp.cmpfiles(folder, embedded_dir, written, shallow=False)
        assert mismatch == errors == []
    assert len(lines) == 1 and "seed 0" in lines[0] and str(tmp_path / "sim") in lines[0]
    assert (tmp_path / "sim").is_dir()  # a named folder is kept


def test_demo_data_prefers_the_embedded_folder_and_the_trials_given(tmp_path, monkeypatch):
    (tmp_path / "data" / "embedded").mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    with demo_data() as folder:
        assert folder == Path("data") / "embedded"
    with demo_data(tmp_path / "mine") as folder:
        assert folder == tmp_path / "mine"
    with pytest.raises(InputError), demo_data(tmp_path / "mine", simulate_into=tmp_path / "x"):
        pass
