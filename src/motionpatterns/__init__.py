"""motionpatterns: learn the motion patterns of manipulation tasks, phase by phase."""

from __future__ import annotations

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    # the version is looked up on first use, so that ``import motionpatterns`` (and the
    # start of the command, before it can catch Ctrl-C) stays quick
    if name != "__version__":
        raise AttributeError(f"module 'motionpatterns' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        found = version("motionpatterns")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        found = "0.0.0"
    globals()["__version__"] = found
    return found
