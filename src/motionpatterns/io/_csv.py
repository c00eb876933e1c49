"""Strict reading and writing of numeric CSV files (one header line, one row per sample)."""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io.atomic import atomic_file
from motionpatterns.io.format import MAX_ABS_VALUE
from motionpatterns.io.text import read_text

TIME_COLUMN = dims.TIME


def line_of(row: int) -> int:
    """1-based file line of the 0-based data row ``row`` (the header is line 1)."""
    return int(row) + 2


def _first_line(text: str) -> str:
    return re.split(r"\r\n|\r|\n", text, maxsplit=1)[0]


def read_header(path: Path, text: str | None = None) -> list[str]:
    """The column names of a CSV file (``text``: its content, read when not given).

    Raises
    ------
    InputError
        A missing, empty or non-UTF-8 file, an empty or duplicated column name.
    """
    if text is None:
        text = read_text(path)
    first = _first_line(text)
    if not first.strip():
        raise InputError("empty file (no header line)", path=path, line=1)
    names = [c.strip() for c in next(csv.reader([first]))]
    seen: set[str] = set()
    for c in names:
        if c == "":
            raise InputError("empty column name in header", path=path, line=1)
        if c in seen:
            raise InputError("duplicated column", path=path, line=1, field=c)
        seen.add(c)
    return names


def check_columns(path: Path, header: Sequence[str], expected: Sequence[str]) -> None:
    """InputError naming the first unknown or missing column of ``header``."""
    want = set(expected)
    for c in header:
        if c not in want:
            raise InputError(
                f"unknown column (expected {', '.join(expected)})", path=path, line=1, field=c
            )
    have = set(header)
    for c in expected:
        if c not in have:
            raise InputError("missing column", path=path, line=1, field=c)


def read_numeric_csv(
    path: str | Path, expected: Sequence[str], *, text: str | None = None
) -> pd.DataFrame:
    """Read a CSV whose columns are exactly ``expected`` (any order) as float64.

    ``text`` is the file's content when it has been read already
    (:func:`motionpatterns.io.text.read_text`).

    Empty cells and the usual NaN spellings are missing values (NaN). Trailing
    blank lines are ignored.

    Returns
    -------
    pandas.DataFrame
        Columns in ``expected`` order, a RangeIndex whose position ``i`` is file
        line ``i + 2``.

    Raises
    ------
    InputError
        Missing, empty or non-UTF-8 file, unknown/missing/duplicated column, a row with too
        many fields, a non-numeric or infinite cell or one beyond ±:data:`MAX_ABS_VALUE`
        (line and column), a missing,
        non-increasing or duplicated timestamp (line), or no samples.
    """
    path = Path(path)
    if text is None:
        text = read_text(path)
    header = read_header(path, text)
    check_columns(path, header, expected)
    try:
        df = pd.read_csv(io.StringIO(text), skip_blank_lines=False, dtype=str)
    except pd.errors.ParserError as e:
        m = re.search(r"line (\d+)", str(e))
        line = int(m.group(1)) if m else None
        raise InputError("row has more fields than the header", path=path, line=line) from None
    except ValueError as e:
        raise InputError(f"cannot read as CSV ({e})", path=path) from None
    df.columns = [str(c).strip() for c in df.columns]
    # trailing blank lines
    blank = df.isna().all(axis=1).to_numpy()
    n = len(df)
    while n > 0 and blank[n - 1]:
        n -= 1
    df = df.iloc[:n]
    if n == 0:
        raise InputError("no samples (header only)", path=path, line=2)
    out: dict[str, np.ndarray] = {}
    for c in expected:
        out[c] = _to_float(df[c], path, c)
    frame = pd.DataFrame(out, columns=list(expected))
    frame.index = pd.RangeIndex(len(frame))
    if TIME_COLUMN in frame.columns:
        check_time(frame[TIME_COLUMN].to_numpy(), path)
    return frame


_NA = {"", "nan", "na", "n/a", "null", "none", "-nan"}


def _to_float(col: pd.Series, path: Path, name: str) -> np.ndarray:
    values = col.to_numpy(dtype=object)
    text = np.array(["nan" if v is None or v != v else str(v).strip() for v in values], dtype=str)
    na = np.isin(np.char.lower(text), list(_NA))
    text[na] = "nan"
    try:
        fast = text.astype(float)
    except ValueError:
        pass
    else:
        with np.errstate(invalid="ignore"):
            if not np.any(np.abs(fast) > MAX_ABS_VALUE):
                return fast
    out = np.empty(values.size, dtype=float)
    for i, v in enumerate(values):
        if v is None or (isinstance(v, float) and np.isnan(v)):
            out[i] = np.nan
            continue
        s = str(v).strip()
        if s.lower() in _NA:
            out[i] = np.nan
            continue
        try:
            x = float(s)
        except ValueError:
            raise InputError(
                f"non-numeric value {s[:30]!r}", path=path, line=line_of(i), field=name
            ) from None
        if np.isinf(x):
            raise InputError(f"infinite value {s!r}", path=path, line=line_of(i), field=name)
        if abs(x) > MAX_ABS_VALUE:
            raise InputError(
                f"value {s[:30]!r} is beyond ±{MAX_ABS_VALUE:g} (a corrupt or misread file)",
                path=path,
                line=line_of(i),
                field=name,
            )
        out[i] = x
    return out


def check_time(t: np.ndarray, path: str | Path | None, *, field: str = TIME_COLUMN) -> None:
    """InputError for a missing, non-finite, duplicated or decreasing timestamp."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        raise InputError("no samples (header only)", path=path, line=2)
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise InputError("missing timestamp", path=path, line=line_of(bad[0]), field=field)
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        cur, prev = float(t[i]), float(t[i - 1])
        if cur == prev:
            problem = f"duplicated timestamp {cur!r} s (same as the previous line)"
        else:
            problem = f"timestamp goes backwards: {cur!r} s after {prev!r} s on the previous line"
        raise InputError(
            problem,
            path=path,
            line=line_of(i),
            field=field,
        )


def write_numeric_csv(df: pd.DataFrame, path: str | Path) -> None:
    """Write ``df`` (no index) atomically; NaN as empty cells, floats exactly."""
    with atomic_file(path) as tmp:
        df.to_csv(tmp, index=False, na_rep="", lineterminator="\n")
