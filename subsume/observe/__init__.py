"""Views of a run: plots, animations, explanations of a trace, and a live terminal view.

:mod:`subsume.observe.reader` reads a trace once, its records checked, for folds over it;
:mod:`subsume.observe.trace_data` loads it into arrays for every view. The views
import their heavy dependencies (matplotlib, rich) only when used; the commands ``subsume
plot``, ``subsume animate`` and ``subsume explain`` live in :mod:`subsume.observe.commands`.
See ``docs/observing.md``.
"""

from __future__ import annotations
