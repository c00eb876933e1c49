"""Fixtures of the io tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from io_synthetic import make_session

from motionpatterns.io import write_session


@pytest.fixture
def folder(tmp_path) -> Path:
    """A valid session folder."""
    return write_session(make_session(duration=0.5), tmp_path / "sess")
