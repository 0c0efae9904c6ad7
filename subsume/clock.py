"""The clock of a run: the one module that knows which kind of event loop a run is on.

Everything else asks :func:`clock_of` for the loop's clock and uses its few calls; nothing
else tests the loop's type. Virtual time (simulation) jumps to the next due instant; real
time is the ordinary loop on the wall clock.

>>> loop = new_loop(virtual=True)
>>> clock_of(loop).virtual
True
>>> loop.close()
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Protocol

from subsume.vtime import Stepper, VirtualTimeLoop

__all__ = ["Clock", "clock_of", "new_loop"]


class Clock(Protocol):
    """What a run asks of its loop's time."""

    @property
    def virtual(self) -> bool:
        """True when time jumps to the next due instant (simulation), False on the wall clock."""
        ...

    def time(self) -> float:
        """The loop's clock in seconds (``loop.time()``)."""
        ...

    def call_last_at(self, when: float, callback: Callable[[], None]) -> Callable[[], None]:
        """Run ``callback`` at ``when`` (virtual: as that instant's last callback, after
        everything else due then); returns a function that cancels this call."""
        ...

    def set_stepper(self, stepper: Stepper | None) -> None:
        """Virtual: advance ``stepper`` inline as time jumps. Real: only None is accepted."""
        ...

    @property
    def turns(self) -> int | None:
        """Passes the loop has made (the watchdog's stall check); None where not counted."""
        ...


class _VirtualClock:
    __slots__ = ("_loop",)

    def __init__(self, loop: VirtualTimeLoop) -> None:
        self._loop = loop

    @property
    def virtual(self) -> bool:
        return True

    def time(self) -> float:
        return self._loop.time()

    def call_last_at(self, when: float, callback: Callable[[], None]) -> Callable[[], None]:
        loop = self._loop
        loop.call_last_at(when, callback)
        return lambda: loop.cancel_last(callback)

    def set_stepper(self, stepper: Stepper | None) -> None:
        self._loop.set_stepper(stepper)

    @property
    def turns(self) -> int | None:
        return self._loop.turns


class _RealClock:
    __slots__ = ("_loop",)

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    @property
    def virtual(self) -> bool:
        return False

    def time(self) -> float:
        return self._loop.time()

    def call_last_at(self, when: float, callback: Callable[[], None]) -> Callable[[], None]:
        return self._loop.call_at(when, callback).cancel

    def set_stepper(self, stepper: Stepper | None) -> None:
        if stepper is not None:
            raise RuntimeError(f"{type(stepper).__name__} needs virtual time")

    @property
    def turns(self) -> int | None:
        return None


def clock_of(loop: asyncio.AbstractEventLoop | None = None) -> Clock:
    """The clock of ``loop`` (default: the running loop)."""
    if loop is None:
        loop = asyncio.get_running_loop()
    if isinstance(loop, VirtualTimeLoop):
        return _VirtualClock(loop)
    return _RealClock(loop)


def new_loop(*, virtual: bool, pace: float | None = None) -> asyncio.AbstractEventLoop:
    """A fresh loop: virtual time (``pace=1.0`` paces it to the wall clock) or an ordinary one."""
    if virtual:
        return VirtualTimeLoop(pace=pace)
    return asyncio.new_event_loop()
