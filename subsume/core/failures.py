"""How a behaviour's failure is described: the one-line error, where in the user's code it
happened, and the whole traceback.

The runtime catches the exception; this module only words it. The place shown is the
innermost frame of the behaviour's own source file (else the innermost outside subsume and
the standard library), so a user sees their own line, not the framework's:

>>> class Seek:
...     def run(self) -> float:
...         return 1 / 0
>>> try:
...     Seek().run()
... except ZeroDivisionError as exc:
...     report = describe_failure(exc, Seek)
>>> report.summary
'ZeroDivisionError: division by zero'
>>> report.where.endswith(": return 1 / 0")
True
"""

from __future__ import annotations

import inspect
import os
import sysconfig
import traceback
from dataclasses import dataclass
from pathlib import Path

__all__ = ["FailureReport", "describe_failure"]

#: subsume/ itself (this module is in subsume/core/): frames there are not the user's.
_PACKAGE_DIR = str(Path(__file__).resolve().parent.parent) + os.sep
_STDLIB_DIRS = tuple(
    str(Path(p).resolve()) + os.sep
    for p in {sysconfig.get_paths()["stdlib"], sysconfig.get_paths()["platstdlib"]}
)


@dataclass(frozen=True)
class FailureReport:
    """A failure in words."""

    #: ``ZeroDivisionError: float division by zero`` (``Type`` alone without a message).
    summary: str
    #: ``seek.py:12: x = 1 / y``: the user's file, line and source line; None if unknown.
    where: str | None
    #: The whole traceback, as Python prints it.
    traceback: str

    def message(self, *, verbose: bool = False) -> str:
        """The summary, then where (by default) or the whole traceback (``verbose``)."""
        if verbose:
            return f"{self.summary}\n{self.traceback.rstrip()}"
        return f"{self.summary}\n  at {self.where}" if self.where else self.summary


def _summary(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _source_file(cls: type | None) -> str | None:
    if cls is None:
        return None
    try:
        path = inspect.getsourcefile(cls)
    except (TypeError, OSError):
        return None
    return str(Path(path).resolve()) if path else None


def _is_framework(filename: str) -> bool:
    path = str(Path(filename).resolve())
    return path.startswith(_PACKAGE_DIR) or path.startswith(_STDLIB_DIRS)


def describe_failure(exc: BaseException, behaviour_type: type | None = None) -> FailureReport:
    """Describe ``exc``, raised by a behaviour of type ``behaviour_type``."""
    frames = traceback.extract_tb(exc.__traceback__)
    own = _source_file(behaviour_type)
    chosen = next(
        (f for f in reversed(frames) if own is not None and str(Path(f.filename).resolve()) == own),
        None,
    ) or next((f for f in reversed(frames) if not _is_framework(f.filename)), None)
    where = None
    if chosen is not None:
        line = (chosen.line or "").strip()
        where = f"{_shown_path(chosen.filename)}:{chosen.lineno}" + (f": {line}" if line else "")
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return FailureReport(summary=_summary(exc), where=where, traceback=text)


def _shown_path(filename: str) -> str:
    """A path relative to the working directory when it is below it (shorter to read)."""
    try:
        return (
            os.path.relpath(filename)
            if not os.path.relpath(filename).startswith("..")
            else filename
        )
    except ValueError:  # another drive on Windows
        return filename
