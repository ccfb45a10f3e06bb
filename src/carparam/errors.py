"""Exceptions of carparam.

Every error a user can cause names the file, the field, the value seen and what was expected,
e.g. ``front.tir [VERTICAL] FNOMIN = 0 N; expected > 0``. The CLI turns any
:class:`CarparamError` into one clear message and a non-zero exit.
"""

from __future__ import annotations


class CarparamError(Exception):
    """Base class of every error carparam raises on purpose."""


class InputFileError(CarparamError, ValueError):
    """An input file (XML, .tir, CSV, mapping, FMU) is malformed or holds a bad value.

    Parameters
    ----------
    message : str
        What is wrong: field, value seen, what was expected.
    path : str or os.PathLike, optional
        The file concerned; prefixed to the message.
    line : int, optional
        1-based line number in that file, when known.
    """

    #: each problem of an error that collects several (set by the reader that raises it, and read by
    #: ``carparam check`` to list them one by one); absent on an error of one problem
    problems: list[str]

    def __init__(self, message: str, path=None, line: int | None = None):
        self.path = None if path is None else str(path)
        self.line = line
        self.detail = message
        where = ""
        if self.path is not None:
            where = self.path if line is None else f"{self.path}:{line}"
            where += ": "
        super().__init__(where + message)


class VehicleParameterError(InputFileError):
    """The vehicle parameters XML (or its mapping) is malformed, incomplete or out of range.

    May carry several problems at once (``problems``), each already a full sentence.
    """

    def __init__(self, problems: list[str] | str, path=None):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        text = (
            self.problems[0]
            if len(self.problems) == 1
            else (f"{len(self.problems)} problems:\n  - " + "\n  - ".join(self.problems))
        )
        super().__init__(text, path)


class FmuError(CarparamError, RuntimeError):
    """An FMU is not an FMU, lacks a mapped variable, or its simulation failed / returned NaN."""


class FitDidNotConverge(CarparamError, RuntimeError):
    """A fit's solver did not converge; the message carries the solver's own message."""


class StageError(CarparamError, RuntimeError):
    """A stage cannot produce its outputs from the inputs it was given."""
