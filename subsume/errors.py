"""One error hierarchy for the whole package, rooted in :class:`SubsumeError`.

User-facing errors carry one clear sentence; the command line prints ``str(error)``
and exits with the error's ``exit_code`` and never shows a traceback for them.
"""

from __future__ import annotations


class SubsumeError(Exception):
    """Base of every error subsume raises on purpose."""

    exit_code = 1


class ConfigError(SubsumeError):
    """A robot or arena file is invalid; ``str()`` lists ``FILE:LINE:COL: field: message`` lines."""

    exit_code = 2

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems
        super().__init__("\n".join(problems))


class UsageError(SubsumeError):
    """The command line was used wrongly (bad option value, missing file)."""

    exit_code = 2


class BackendError(SubsumeError):
    """A backend could not start or lost its robot (port missing, handshake failed)."""

    exit_code = 1


class PluginError(SubsumeError):
    """A plug-in (behaviour type, sensor kind, backend, mission) could not be found or loaded."""

    exit_code = 2


class BehaviourError(PluginError):
    """A behaviour type could not be found or built."""

    exit_code = 2


class TraceError(SubsumeError):
    """A trace file is missing, truncated or not a subsume trace."""

    exit_code = 2
