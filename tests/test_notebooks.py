"""The notebooks are stored executed, with their figures, so that they read without Jupyter.

CI executes them again (``pytest --nbmake notebooks``); ``make notebooks`` stores
their outputs.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks() -> None:
    assert len(NOTEBOOKS) >= 4


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_stored_executed_with_its_figures(path: Path) -> None:
    cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    source = "\n".join("".join(c["source"]) for c in cells)
    assert 'matplotlib.use("Agg")' not in source  # figures are shown in Jupyter
    counts = [c["execution_count"] for c in cells]
    assert all(isinstance(n, int) for n in counts), f"{path.name}: not executed (make notebooks)"
    assert counts == sorted(counts), f"{path.name}: cells executed out of order"
    outputs = [o for c in cells for o in c["outputs"]]
    assert not [o for o in outputs if o["output_type"] == "error"]
    if "plot" in source:
        images = [o for o in outputs if "image/png" in o.get("data", {})]
        assert images, f"{path.name}: plots but stores no figure"
