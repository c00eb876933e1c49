"""Writing figures to PNG files atomically."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.figure import Figure


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` as a PNG file that appears complete or not at all, then close it.

    The image goes to a temporary file in the folder of ``path`` (created when
    missing), which then replaces ``path`` with :func:`os.replace`. On an error
    the temporary file is removed and ``path`` is left as it was; the figure is
    closed in every case. It is drawn in
    :func:`~motionpatterns.plotting.style.figure_style`, like every figure of
    the package.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        Destination file.
    dpi : int
        Resolution in dots per inch.

    Returns
    -------
    Path
        ``path``.
    """
    from motionpatterns.io.atomic import atomic_file
    from motionpatterns.plotting.style import figure_style

    path = Path(path)
    try:
        with figure_style(), atomic_file(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return path


__all__ = ["save_figure"]
