"""A run's clock: the one module that asks which kind of loop a run is on.

On virtual time (:class:`subsume.core.vtime.VirtualTimeLoop`) the clock jumps to the next due
instant, advances a stepper inline and can run a callback as an instant's last; on an
ordinary loop it is the wall clock. Everything else in subsume asks :func:`clock_of`.

>>> loop = new_loop(virtual=True)
>>> clock = clock_of(loop)
>>> clock.virtual, clock.time(), loop.close()
(True, 0.0, None)
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Protocol

from subsume.core.vtime import Stepper, VirtualTimeLoop

__all__ = ["Clock", "clock_of", "new_loop"]


class Clock(Protocol):
    """What a run needs of its loop's time."""

    @property
    def virtual(self) -> bool:
        """True when time jumps to the next due instant (simulation), False on the wall clock."""

    def time(self) -> float:
        """The loop's clock in seconds (``loop.time()``)."""

    def call_last_at(self, when: float, callback: Callable[[], None]) -> Callable[[], None]:
        """Run ``callback`` at ``when``; on virtual time as that instant's last callback,
        after every other callback and task step due then. Returns a function that cancels
        the call."""

    def set_stepper(self, stepper: Stepper | None) -> None:
        """Advance ``stepper`` inline as virtual time jumps; on the wall clock a stepper is
        refused (RuntimeError) and None is a no-op."""

    def set_pace(self, pace: float | None) -> None:
        """On virtual time, run on at ``pace`` times the wall clock (None: as fast as it can),
        counted from now; the wall clock keeps its own pace (anything but 1.0 is refused)."""

    @property
    def turns(self) -> int | None:
        """Passes the loop has made (the watchdog's stall check); None where not counted."""

    @property
    def follows_wall(self) -> bool:
        """True when the loop's time keeps pace with the wall clock (an ordinary loop, or
        virtual time paced): work handed to a thread then returns at a time the wall
        decides, not virtual time's next jump."""

    def lag(self) -> float:
        """Seconds paced virtual time is behind the wall clock (a held loop catches up in
        a burst); 0 elsewhere (the wall clock is never behind itself)."""


class _VirtualClock:
    virtual = True

    def __init__(self, loop: VirtualTimeLoop) -> None:
        self._loop = loop
        self.time = loop.time
        self.call_last_at = loop.call_last_at
        self.set_stepper = loop.set_stepper
        self.set_pace = loop.set_pace

    @property
    def follows_wall(self) -> bool:
        return self._loop.pace is not None  # set_pace may change it while running

    def lag(self) -> float:
        return self._loop.lag()

    @property
    def turns(self) -> int | None:
        return self._loop.turns


class _WallClock:
    virtual = False
    turns = None
    follows_wall = True

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self.time = loop.time

    def call_last_at(self, when: float, callback: Callable[[], None]) -> Callable[[], None]:
        return self._loop.call_at(when, callback).cancel

    def lag(self) -> float:
        return 0.0

    def set_pace(self, pace: float | None) -> None:
        if pace != 1.0:
            raise RuntimeError("the wall clock runs at its own pace: only virtual time has another")

    def set_stepper(self, stepper: Stepper | None) -> None:
        if stepper is not None:
            raise RuntimeError(
                f"{type(stepper).__name__} needs virtual time: run it on a loop made by"
                " subsume.core.clock.new_loop(virtual=True)"
            )


def clock_of(loop: asyncio.AbstractEventLoop | None = None) -> Clock:
    """The clock of ``loop`` (default: the running loop)."""
    if loop is None:
        loop = asyncio.get_running_loop()
    if isinstance(loop, VirtualTimeLoop):
        return _VirtualClock(loop)
    return _WallClock(loop)


def new_loop(*, virtual: bool, pace: float | None = None) -> asyncio.AbstractEventLoop:
    """A fresh loop: on virtual time (``pace=1.0`` keeps it in step with the wall clock, ``k``
    k times faster, None as fast as it can), or an ordinary one, which always runs on the
    wall clock."""
    return VirtualTimeLoop(pace=pace) if virtual else asyncio.new_event_loop()
