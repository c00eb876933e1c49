"""The installed command: ``python -m motionpatterns``, progress bars and one-line warnings."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from motionpatterns import __version__, cli
from motionpatterns._progress import progress, progress_shown, showing_progress

SRC = Path(__file__).resolve().parents[1] / "src"


def test_python_dash_m_runs_the_command(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "motionpatterns", "--version"],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(SRC)},
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"motionpatterns {__version__}"


def test_every_preset_in_the_help_is_shipped_with_the_package():
    from importlib import resources

    from motionpatterns.presets import preset_names, preset_text

    shipped = {
        p.name.removesuffix(".json")
        for p in resources.files("motionpatterns.presets").iterdir()
        if p.name.endswith(".json")
    }
    assert preset_names() == sorted(shipped) and shipped
    learn = next(
        a.choices
        for a in cli.build_parser()._subparsers._group_actions[0].choices["learn"]._actions
        if a.dest == "preset"
    )
    assert set(learn) == shipped
    for name in learn:
        assert preset_text(name).strip().startswith("{")


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bars_only_on_a_terminal_and_when_asked(monkeypatch):
    items = [1, 2, 3]
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert list(progress(items, desc="api")) == items  # the API draws nothing
    with progress_shown(False):
        assert not showing_progress()
        assert list(progress(items, desc="quiet")) == items
    assert terminal.getvalue() == ""
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # not a terminal
    with progress_shown():
        assert not showing_progress()
        assert list(progress(items, desc="piped")) == items
    assert sys.stderr.getvalue() == ""
    monkeypatch.setattr(sys, "stderr", terminal)
    with progress_shown():
        assert list(progress(items, desc="counting")) == items
    assert not showing_progress()
    assert "counting" in terminal.getvalue()


@pytest.mark.parametrize("flags", [[], ["--json"], ["--quiet"]])
def test_commands_show_progress_unless_quiet_or_json(monkeypatch, tmp_path, flags):
    seen: list[bool] = []

    def fake(args):
        seen.append(showing_progress())
        return 0

    monkeypatch.setattr(cli, "cmd_info", fake)
    monkeypatch.setattr(sys, "stderr", _Terminal())
    assert cli.main(["info", str(tmp_path), *flags]) == 0
    assert seen == [not flags]


def test_warnings_are_one_line_each(monkeypatch, tmp_path, capsys):
    def fake(args):
        warnings.warn("first line\n  second line", RuntimeWarning, stacklevel=1)
        return 0

    monkeypatch.setattr(cli, "cmd_info", fake)
    assert cli.main(["info", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert err == "motionpatterns info: warning: first line second line (RuntimeWarning)\n"
