"""Views of a run: plots, animations, explanations of a trace, and a live terminal view.

:mod:`subsume.observe.reader` reads a trace once, its records checked, for folds over it;
:mod:`subsume.observe.trace_data` loads it into arrays for every view. The views
import their heavy dependencies (matplotlib, rich) only when used; the commands ``subsume
plot``, ``subsume animate`` and ``subsume explain`` live in :mod:`subsume.observe.commands`.
See ``docs/observing.md``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["NONE", "TraceData", "TraceEvent", "load_trace"]


def __getattr__(name: str) -> Any:
    # Loaded on first use: the command line imports this package to register its commands,
    # and should not pay for numpy on every start.
    if name in __all__:
        from subsume.observe import trace_data

        return getattr(trace_data, name)
    raise AttributeError(f"module 'subsume.observe' has no attribute '{name}'")
