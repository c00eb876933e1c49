"""Reading text files that must be UTF-8."""

from __future__ import annotations

import codecs
from pathlib import Path

from motionpatterns.errors import InputError


def read_text(path: Path) -> str:
    """The text of a UTF-8 file (a UTF-8 byte order mark is dropped).

    Raises
    ------
    InputError
        A missing path, a folder, or a file that is not UTF-8 text (UTF-16,
        Latin-1, binary data, NUL characters), naming the line of the first
        offending byte.
    """
    if not path.exists():
        raise InputError("no such file", path=path)
    if not path.is_file():
        raise InputError("not a file", path=path)
    data = path.read_bytes()
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise InputError("not UTF-8 text (UTF-16 byte order mark); save it as UTF-8", path=path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise InputError(
            f"not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start})", path=path, line=line
        ) from None
    nul = text.find("\x00")
    if nul >= 0:
        line = text.count("\n", 0, nul) + 1
        raise InputError("not a text file (NUL character)", path=path, line=line)
    return text
