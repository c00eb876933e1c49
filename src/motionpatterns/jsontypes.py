"""What JSON output of the package holds beyond plain Python values (imports nothing
heavy at start: the command line imports it before parsing its arguments)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def json_default(o: Any) -> Any:
    """``json.dumps(..., default=json_default)``: NumPy scalars and arrays, and paths."""
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
