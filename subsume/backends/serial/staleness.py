"""The host's half of the link's safety: notice when SENSORS stop arriving.

:class:`StaleWatch` keeps the time of the latest SENSORS frame and one timer, re-armed
lazily at the next instant the link could go stale (never per frame: at 50 Hz that would
be a timer per frame for nothing). Silent for ``stale_after_s``, it calls ``on_stale``;
silent for ``reset_after_s`` more, ``on_lost``, and stops.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable

__all__ = ["STALE_RESET_S", "StaleWatch"]

#: A link stale this long past the stale mark is treated as lost: close, reopen, handshake.
STALE_RESET_S = 1.0
#: ``call_at`` may fire up to the clock's resolution early.
_EARLY_S = 1e-4


class StaleWatch:
    """Calls ``on_stale(silent_s)``, then ``on_lost(silent_s)``, as SENSORS stay away."""

    __slots__ = (
        "_loop",
        "_on_lost",
        "_on_stale",
        "_stale",
        "_timer",
        "last_sensors",
        "reset_after_s",
        "stale_after_s",
    )

    def __init__(
        self,
        stale_after_s: float,
        *,
        on_stale: Callable[[float], None],
        on_lost: Callable[[float], None],
        reset_after_s: float = STALE_RESET_S,
    ) -> None:
        self.stale_after_s = stale_after_s
        self.reset_after_s = reset_after_s
        self._on_stale = on_stale
        self._on_lost = on_lost
        #: Loop time of the latest SENSORS frame acted on (``-inf``: none on this port yet).
        self.last_sensors = -math.inf
        self._stale = False
        self._timer: asyncio.TimerHandle | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """Watch for the stale mark after the latest SENSORS (after a handshake or a resume)."""
        self._loop = loop
        self._stale = False
        self._arm(self.last_sensors + self.stale_after_s)

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _arm(self, when: float) -> None:
        self.stop()
        assert self._loop is not None
        self._timer = self._loop.call_at(when, self._check)

    def _check(self) -> None:
        self._timer = None
        loop = self._loop
        if loop is None:
            return
        silent = loop.time() - self.last_sensors
        mark = self.stale_after_s - _EARLY_S
        lost_at = self.last_sensors + self.stale_after_s + self.reset_after_s
        if not self._stale:
            if silent >= mark:
                self._stale = True
                self._on_stale(silent)
                self._arm(lost_at)
            else:
                self._arm(self.last_sensors + self.stale_after_s)
        elif silent >= mark + self.reset_after_s:
            self._on_lost(silent)
        else:
            self._arm(lost_at)
