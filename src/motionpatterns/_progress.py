"""Progress bars of long work, shown on a terminal by the command line only.

The API stays silent: a bar is drawn only inside :func:`progress_shown`, which
the ``motionpatterns`` command enters unless ``--quiet`` or ``--json`` is given,
and only while standard error is a terminal.
"""

from __future__ import annotations

import contextlib
import contextvars
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm import tqdm

from motionpatterns._interrupt import check_interrupt

T = TypeVar("T")

_SHOWN: contextvars.ContextVar[bool] = contextvars.ContextVar(
    "motionpatterns_progress", default=False
)


@contextlib.contextmanager
def progress_shown(show: bool = True) -> Iterator[bool]:
    """Draw the bars of :func:`progress` inside this block.

    Parameters
    ----------
    show : bool
        Whether bars are wanted; they are drawn only if standard error is also
        a terminal.

    Yields
    ------
    bool
        Whether bars are drawn.
    """
    token = _SHOWN.set(bool(show) and _is_terminal())
    try:
        yield _SHOWN.get()
    finally:
        _SHOWN.reset(token)


def showing_progress() -> bool:
    """Whether :func:`progress` draws its bars here."""
    return _SHOWN.get()


def progress(
    items: Iterable[T], *, desc: str, unit: str = "trial", total: int | None = None
) -> Iterable[T]:
    """``items``, with a bar on standard error while :func:`progress_shown` is in effect.

    Parameters
    ----------
    items : iterable
        The work items.
    desc : str
        What the bar counts, shown before it.
    unit : str
        Name of one item.
    total : int, optional
        Number of items, where ``len(items)`` is not defined.

    Returns
    -------
    iterable
        The same items, in order.
    """
    if _SHOWN.get():
        items = tqdm(items, desc=desc, unit=unit, total=total, leave=False, file=sys.stderr)
    return _checked(items)


def _checked(items: Iterable[T]) -> Iterator[T]:
    """``items``, stopping at the next item once Ctrl-C arrived (even if it was swallowed)."""
    for item in items:
        check_interrupt()
        yield item


def _is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stream
        return False
