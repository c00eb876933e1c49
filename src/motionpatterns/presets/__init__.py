"""Named settings that ship with the package (``learn --preset NAME``).

Each preset is a JSON file of this folder with the sections of ``learn
--config``: ``segment``, ``features``, ``frame``, ``align`` (the pipeline,
:data:`motionpatterns.pipeline.DEFAULT_CONFIG`) and ``model``.

``handwriting``
    the setting of the LASA benchmark: 5 equal arc-length phases,
    time-normalised trajectories, 3 quadratic pieces per phase. Position-only
    data get these settings by default; the preset states them explicitly (and
    applies them to multi-sensor recordings too).
"""

from __future__ import annotations

from importlib import resources

from motionpatterns.errors import InputError


def preset_names() -> list[str]:
    """Names of the shipped presets."""
    return sorted(
        p.name.removesuffix(".json")
        for p in resources.files(__name__).iterdir()
        if p.name.endswith(".json")
    )


def preset_text(name: str) -> str:
    """The JSON text of a shipped preset."""
    names = preset_names()
    if name not in names:
        raise InputError(f"unknown preset {name!r}; shipped: {', '.join(names)}", field="preset")
    return resources.files(__name__).joinpath(f"{name}.json").read_text(encoding="utf-8")
