"""The main job runs on the embedded data and writes its report and figures."""

from __future__ import annotations

from motionpatterns.demo import run_demo

PNG = b"\x89PNG\r\n\x1a\n"


def test_demo_writes_the_report(embedded_dir, tmp_path, capsys):
    out = tmp_path / "report"
    assert run_demo(embedded_dir, out) == 0
    printed = capsys.readouterr().out
    assert "63 trials" in printed
    assert "phase segmentation" in printed
    report = (out / "report.md").read_text()
    figures = sorted((out / "figures").glob("*.png"))
    assert len(figures) >= 7
    for fig in figures:
        assert fig.read_bytes()[:8] == PNG
        assert f"figures/{fig.name}" in report
