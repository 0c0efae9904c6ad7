"""The run engine's old home: :class:`Runtime`, :class:`RunResult` and :func:`make_bus`.

They live in :mod:`subsume.core` now; build a run with :class:`subsume.Session`.
"""

from __future__ import annotations

from subsume.core.result import MAX_DURATION_S, RunResult
from subsume.core.runtime import Runtime, make_bus

__all__ = ["MAX_DURATION_S", "RunResult", "Runtime", "make_bus"]
