"""Views of a run: plots, animations, explanations of a trace, and a live terminal view.

:mod:`subsume.observe.trace_data` loads a trace into arrays for every view. The views
import their heavy dependencies (matplotlib, rich) only when used; the commands ``subsume
plot``, ``subsume animate`` and ``subsume explain`` live in :mod:`subsume.observe.commands`.
See ``docs/observing.md``.
"""

from __future__ import annotations

from subsume.observe.trace_data import NONE, TraceData, TraceEvent, load_trace

__all__ = ["NONE", "TraceData", "TraceEvent", "load_trace"]
