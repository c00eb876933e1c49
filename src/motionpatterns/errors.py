"""The project's exceptions: every bad input names the file, the field and the problem."""

from __future__ import annotations

from pathlib import Path

#: exit codes of the command line: done; the trial is unknown or not matched; bad input or a
#: failed write (:class:`MotionPatternsError`); stopped by Ctrl-C (128 + SIGINT)
EXIT_OK = 0
EXIT_NO_MATCH = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class MotionPatternsError(Exception):
    """Base class of the project's errors."""


class InputError(MotionPatternsError, ValueError):
    """Bad input data: a file, a column or a value that cannot be used.

    Parameters
    ----------
    problem : str
        What is wrong, in a few words.
    path : str or Path, optional
        The file (or folder) concerned.
    line : int, optional
        1-based line number in a text file (the header is line 1).
    field : str, optional
        The column, variable or attribute concerned.
    """

    def __init__(
        self,
        problem: str,
        *,
        path: str | Path | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        self.problem = problem
        self.path = None if path is None else Path(path)
        self.line = line
        self.field = field
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """The error as one line: ``FILE:LINE: field 'F': problem``."""
        where = ""
        if self.path is not None:
            where = str(self.path)
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        elif self.line is not None:
            where = f"line {self.line}: "
        what = f"field '{self.field}': " if self.field is not None else ""
        return f"{where}{what}{self.problem}"


class ModelFileError(MotionPatternsError, ValueError):
    """A model file that is missing, truncated, edited or of another version."""
