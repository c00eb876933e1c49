"""Atomic writes: a file or a folder appears complete or not at all."""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

try:
    import resource
except ImportError:  # pragma: no cover - not on Windows
    resource = None  # type: ignore[assignment]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; move it onto ``path`` on success.

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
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
