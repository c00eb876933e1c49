"""Ctrl-C that cannot be lost: a flag set by the signal, checked before every commit.

Python turns SIGINT into :class:`KeyboardInterrupt` at the next bytecode of the
main thread, which may be inside a compiled extension that cannot pass it on (the
netCDF reader swallows it and goes on). The handler installed by
:func:`sigint_caught` therefore also sets a flag; :func:`check_interrupt` raises
while the flag is set, and the atomic writers (:mod:`motionpatterns.io.atomic`)
call it before they move a finished file into place, so an interrupted run never
commits a file even where the exception itself was swallowed.

Where the signal arrives inside a finalizer (``__del__``, which cannot pass an
exception on: Python prints it as "Exception ignored in ..." and goes on), the
handler only sets the flag and raises again a moment later (``SIGALRM``), once
the finalizer has returned.

The exception raised is :class:`Interrupted`, a subclass of
:class:`KeyboardInterrupt`: code that cleans up on ``KeyboardInterrupt`` still
sees it, while CPython, which ends a process with SIGINT whenever an exact
``KeyboardInterrupt`` passed through certain C calls, leaves the exit code chosen
by the command line alone.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType


class Interrupted(KeyboardInterrupt):
    """The run was stopped by Ctrl-C (SIGINT)."""


_FLAG = threading.Event()


#: seconds after which an interrupt that arrived inside a finalizer is raised again
_RETRY_S = 0.02


def _in_finalizer(frame: FrameType | None) -> bool:
    """Whether ``frame`` runs inside a ``__del__`` (an exception raised there is printed as
    "Exception ignored in ..." with its traceback and lost: a garbage-collected file
    handle's finalizer is often what runs when Ctrl-C arrives)."""
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _handler(signum: int, frame: FrameType | None) -> None:
    _FLAG.set()
    if _in_finalizer(frame) and hasattr(signal, "setitimer"):
        signal.setitimer(signal.ITIMER_REAL, _RETRY_S)  # raised again once it has returned
        return
    raise Interrupted()


@contextlib.contextmanager
def sigint_caught() -> Iterator[None]:
    """Within this block, SIGINT sets the interrupt flag and raises :class:`Interrupted`.

    Outside the main thread (where no handler can be installed) the block does
    nothing. The previous handler is restored and the flag cleared on the way out.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _FLAG.clear()
    previous = signal.signal(signal.SIGINT, _handler)
    alarm = signal.signal(signal.SIGALRM, _handler) if hasattr(signal, "SIGALRM") else None
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if alarm is not None:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, alarm)
        _FLAG.clear()


def interrupted() -> bool:
    """Whether SIGINT arrived inside :func:`sigint_caught`."""
    return _FLAG.is_set()


def check_interrupt() -> None:
    """Raise :class:`Interrupted` if SIGINT arrived, even where the exception was swallowed."""
    if _FLAG.is_set():
        raise Interrupted()
