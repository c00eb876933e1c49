"""The main job writes its report and figures, also from an empty folder."""

from __future__ import annotations

import filecmp
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from motionpatterns.demo import demo_data
from motionpatterns.errors import InputError

PNG = b"\x89PNG\r\n\x1a\n"
SRC = Path(__file__).resolve().parents[1] / "src"


def test_demo_from_an_empty_folder_simulates_its_data(tmp_path):
    # as after `pip install`: no data/embedded in the working folder
    env = {**os.environ, "PYTHONPATH": str(SRC), "TMPDIR": str(tmp_path)}
    work = tmp_path / "work"
    work.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "motionpatterns", "demo", "--out", "report"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    # one notice line, no warnings or tracebacks
    notice = proc.stderr.splitlines()
    assert len(notice) == 1, proc.stderr
    assert notice[0].startswith("motionpatterns demo: no data/embedded here: simulating")
    temporary = re.search(r"folder, (\S+) \(removed afterwards\)", notice[0])
    assert temporary is not None
    assert not Path(temporary[1]).exists()
    assert "63 trials" in proc.stdout
    assert "phase segmentation" in proc.stdout
    out = work / "report"
    report = (out / "report.md").read_text()
    assert (out / "report.html").is_file()
    figures = sorted((out / "figures").glob("*.png"))
    assert len(figures) >= 7
    for fig in figures:
        assert fig.read_bytes()[:8] == PNG
        assert f"figures/{fig.name}" in report
    assert sorted(p.name for p in work.iterdir()) == ["report"]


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
