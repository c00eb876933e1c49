"""Atomic writes: a file or a folder appears complete or not at all."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import stat
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from motionpatterns._interrupt import check_interrupt

try:
    import resource
except ImportError:  # pragma: no cover - not on Windows
    resource = None  # type: ignore[assignment]

#: seconds after its last change that a temporary file of :func:`atomic_file` counts as
#: left behind by a writer that was killed (a live writer changes it while it writes)
STALE_AFTER_S = 300.0


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _temporary_name(path: Path) -> re.Pattern[str]:
    """The names :func:`tempfile.mkstemp` gives the temporary files of ``path``."""
    return re.compile(re.escape(f".{path.name}.") + r"[a-z0-9_]{8}" + re.escape(".tmp"))


def remove_stale_temporaries(
    path: str | Path, *, older_than_s: float = STALE_AFTER_S
) -> list[Path]:
    """Remove the temporary files of ``path`` that a killed :func:`atomic_file` left.

    Only plain files next to ``path`` named exactly as :func:`atomic_file` names
    the temporary files of ``path`` (``.NAME.XXXXXXXX.tmp``) and unchanged for
    ``older_than_s`` seconds are removed; other files, folders and links are
    left alone.

    Parameters
    ----------
    path : str or Path
        The file whose temporary files are removed.
    older_than_s : float
        Age (since the last change) from which a temporary file is removed.

    Returns
    -------
    list of Path
        The files removed.
    """
    path = Path(path)
    pattern = _temporary_name(path)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        if not pattern.fullmatch(entry.name):
            continue
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if stat.S_ISREG(info.st_mode) and now - info.st_mtime >= older_than_s:
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


@contextlib.contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; move it onto ``path`` on success.

    On an exception the temporary file is removed and ``path`` is left as it was.
    Temporary files of ``path`` left by a writer that was killed are removed first
    (:func:`remove_stale_temporaries`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        check_interrupt()  # a swallowed Ctrl-C still keeps the file from being committed
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp creates owner-only files
        os.replace(tmp_path, path)
    except BaseException as exc:
        full = None if isinstance(exc, OSError) else _disk_full(tmp_path, path)
        tmp_path.unlink(missing_ok=True)
        if full is not None:  # a writer library's own error hides a full disk: say so
            raise full from exc
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror, str(path)) from exc  # name the file
        raise


#: free bytes below which a failed write is put down to a full disk
_LOW_SPACE = 1 << 20


def _disk_full(tmp: Path, path: Path) -> OSError | None:
    """The disk error behind a failed write, where the disk or the file-size limit is full.

    Writers such as the netCDF library report a full disk as their own error
    (``NetCDF: HDF error``); this names the file and the real cause instead.
    """
    try:
        size = tmp.stat().st_size
        soft = -1 if resource is None else resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        if soft not in (-1, getattr(resource, "RLIM_INFINITY", -1)) and size + 65536 >= soft:
            return OSError(errno.EFBIG, "file size limit reached while writing", str(path))
        if shutil.disk_usage(tmp.parent).free < _LOW_SPACE:
            return OSError(errno.ENOSPC, "no space left on the disk while writing", str(path))
    except OSError:
        return None
    return None


@contextlib.contextmanager
def atomic_folder(path: str | Path, *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder next to ``path``; rename it to ``path`` on success.

    Parameters
    ----------
    path : str or Path
        The folder to create.
    overwrite : bool
        Replace an existing non-empty folder. An existing empty folder is always
        replaced.

    Raises
    ------
    FileExistsError
        ``path`` exists, is not an empty folder and ``overwrite`` is False.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FileExistsError(f"{path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise FileExistsError(f"{path}: folder exists and is not empty (use overwrite=True)")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        check_interrupt()
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp creates owner-only folders
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
            old.rmdir()
            os.rename(path, old)
            try:
                os.rename(tmp, path)
            except BaseException:
                os.rename(old, path)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
