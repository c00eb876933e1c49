"""Locks on library files and folders: concurrent updates wait for each other.

Adding a task to a library is a read-modify-write: the library is read, the
new task fitted beside the old ones and the result written back. Two runs doing
this at once would each write a library holding only their own task, and one of
the two would be lost. :func:`library_lock` serialises them with an operating
system file lock (:mod:`filelock`) on a hidden file beside the library file
(``.NAME.nc.lock``) or beside the library folder (``.FOLDER.lock``), held for
the whole read-modify-write. The lock file stays (empty); the lock itself is
released when the process ends, so a killed run never leaves a library locked.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path

from filelock import FileLock, Timeout

#: seconds to wait silently before saying that another run holds the lock
NOTICE_AFTER_S = 1.0


def lock_path(target: str | Path, folder: str | Path | None = None) -> Path:
    """The lock file of a library file, or of the library folder it belongs to."""
    t = Path(folder if folder is not None else target).absolute()
    return t.parent / f".{t.name}.lock"


@contextlib.contextmanager
def library_lock(
    target: str | Path,
    folder: str | Path | None = None,
    *,
    timeout: float = -1,
    quiet: bool = False,
) -> Iterator[Path]:
    """Hold the lock of a library (file or folder) for a read-modify-write.

    Parameters
    ----------
    target : str or Path
        The library file to be written.
    folder : str or Path, optional
        The library folder the file belongs to: the whole folder is locked.
    timeout : float
        Seconds to wait for the lock; negative waits as long as it takes.
    quiet : bool
        Do not say on stderr that the run waits for another one.

    Raises
    ------
    TimeoutError
        The lock was not obtained within ``timeout`` seconds.
    """
    path = lock_path(target, folder)
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(path))
    try:
        lock.acquire(timeout=NOTICE_AFTER_S if timeout < 0 else min(timeout, NOTICE_AFTER_S))
    except Timeout:
        if not quiet:
            print(f"waiting for another run that updates {folder or target}", file=sys.stderr)
        try:
            lock.acquire(timeout=timeout if timeout < 0 else max(timeout - NOTICE_AFTER_S, 0))
        except Timeout as exc:
            raise TimeoutError(f"{path}: library is locked by another run") from exc
    try:
        yield path
    finally:
        lock.release()
