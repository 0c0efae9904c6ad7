"""Virtual time: an asyncio event loop whose clock jumps instead of waiting.

When every task waits, the clock moves to the next instant something is due (a timer, a
:meth:`~VirtualTimeLoop.call_last_at` callback, or a *stepper*'s next event, advanced inline).
Like trio's ``MockClock`` it uses only what a loop subclass may do in public: ``time()`` is a
number it sets, and its selector moves that number instead of sleeping.

>>> loop = VirtualTimeLoop()
>>> loop.run_until_complete(asyncio.sleep(3600.0))
>>> loop.time(), loop.close()
(3600.0, None)
"""

from __future__ import annotations

import asyncio
import functools
import heapq
import itertools
import math
import selectors
import time
from collections.abc import Callable
from contextvars import Context
from typing import Any, Protocol, TypeVarTuple

from subsume.core.cancel import CANCEL_GRACE_S, abandon, abandoned, wait_bounded

__all__ = ["CANCEL_GRACE_S", "DeadlockError", "Stepper", "StepperError", "VirtualTimeLoop"]
__all__ += ["abandon", "abandoned", "run_virtual", "wait_bounded"]

_Ts = TypeVarTuple("_Ts")
_push, _pop, _monotonic, _INF = heapq.heappush, heapq.heappop, time.monotonic, math.inf
_base_call_soon, _base_call_at = asyncio.SelectorEventLoop.call_soon, asyncio.BaseEventLoop.call_at
_Events = list[tuple[selectors.SelectorKey, int]]
_NO_EVENTS: _Events = []  # one list for every pass: asyncio only iterates it
#: Real descriptors are polled at most this often in wall time (a system call per pass costs
#: more than a control iteration), and this often while virtual time stands still: a poll
#: releases the interpreter lock, and every 1 ms a spinning loop starved the watchdog of it.
_POLL_EVERY_S, _SPIN_POLL_EVERY_S = 0.001, 0.02
#: How long to wait on real descriptors, when nothing virtual is pending, before giving up.
_DEADLOCK_WAIT_S = 1.0


class Stepper(Protocol):
    """Something that advances a world as virtual time moves (the simulator backend)."""

    def next_event_time(self) -> float:
        """The next instant at which the stepper has something to publish (``inf``: never)."""

    def advance_to(self, t: float) -> None:
        """Advance the world up to ``t`` and publish what is due at ``t``."""


class DeadlockError(RuntimeError):
    """Every task waits on something that can never happen in virtual time."""


class StepperError(RuntimeError):
    """A stepper did not move its own schedule forward, which would stall virtual time."""


class _Clock(selectors.DefaultSelector):
    """The loop's selector (an ordinary one for real descriptors) and its clock.

    asyncio's pass calls ``select(timeout)`` before it collects due timers, with ``0`` when a
    callback is ready, the loop stops or a timer is due, else the delay to its next timer (or
    None): any other timeout means the instant is *quiet*, and time may move. (The state
    lives here, as CPython finds a loop's attributes fastest while it has at most 30.)
    """

    def __init__(self, loop: VirtualTimeLoop, pace: float | None) -> None:
        super().__init__()
        self.loop, self.pace, self.wall0 = loop, pace, _monotonic()
        self.stepper: Stepper | None = None
        self.now, self.stepped_to, self.polled, self.polled_at = 0.0, -_INF, -_INF, -_INF
        self.poll_every, self.turns, self.seq, self.made = _POLL_EVERY_S, 0, 0, 0
        #: ``[when, seq, callback or None]`` of the last callbacks; ``(when, seq, timer)`` of
        #: every timer, so a jump lands on its deadline, not ``now + timeout`` (rounding).
        self.last: list[list[Any]] = []
        self.timers: list[tuple[float, int, asyncio.TimerHandle]] = []
        self.sweep_at = 128  # past this many, the timers are swept of cancelled ones
        self.resolution = time.get_clock_info("monotonic").resolution  # asyncio's "due now"

    def select(self, timeout: float | None = None) -> _Events:
        """Poll real I/O now and then; on a quiet instant run its last callbacks, then jump."""
        wall = _monotonic()
        if wall - self.polled >= (self.poll_every if self.now == self.polled_at else _POLL_EVERY_S):
            self.polled, self.turns = wall, self.turns + 1
            self.poll_every = _POLL_EVERY_S if self.now != self.polled_at else _SPIN_POLL_EVERY_S
            self.polled_at = self.now
            if events := super().select(0):
                return events
        if timeout is not None and timeout < self.resolution:
            return _NO_EVENTS  # something is ready or due: not quiet
        now, timers, last = self.now, self.timers, self.last
        end = now + self.resolution
        while timers and timers[0][0] < end:
            _pop(timers)  # run or cancelled: when quiet, asyncio has no timer due
        if len(timers) > self.sweep_at:
            timers[:] = [t for t in timers if not t[2].cancelled()]
            heapq.heapify(timers)
            self.sweep_at = max(128, 2 * len(timers))
        if last and last[0][0] < end:
            # While they run, call_soon counts what they schedule: if nothing, and no timer
            # is set for now, time moves on in this same pass (a pass costs more).
            self.made, loop = 0, self.loop
            loop.call_soon = self.counting_call_soon  # type: ignore[method-assign]
            try:
                while last and last[0][0] < end:
                    if (callback := _pop(last)[2]) is not None:
                        callback()
                        if self.made or (timers and timers[0][0] < end):
                            return _NO_EVENTS
            finally:
                del loop.call_soon
        target = _INF
        if (stepper := self.stepper) is not None:
            target = stepper.next_event_time()
            if target <= self.stepped_to:
                msg = f"{type(stepper).__name__} left its next event due: it must move its schedule"
                raise StepperError(f"{msg} forward (advance_to({self.stepped_to}))")
        while last and last[0][2] is None:
            _pop(last)  # cancelled
        if last and last[0][0] < target:
            target = last[0][0]
        while timers and timers[0][0] < target:  # only a timer before it can move it
            if not timers[0][2].cancelled():
                target = timers[0][0]
                break
            _pop(timers)
        if (target == _INF or self.pace is not None) and (events := self.wait(target)):
            return events
        if target > now:
            self.now = target
        if stepper is not None:
            self.stepped_to = target  # its guard is checked at the next jump
            stepper.advance_to(target)
        return _NO_EVENTS

    def counting_call_soon(
        self, callback: Callable[[*_Ts], object], *args: *_Ts, context: Context | None = None
    ) -> asyncio.Handle:
        self.made += 1
        return _base_call_soon(self.loop, callback, *args, context=context)

    def wait(self, target: float) -> _Events:
        """Wait on real I/O until the wall clock reaches ``target`` (paced), or a while
        when nothing virtual is pending: a signal still wakes the loop."""
        if target < _INF:
            delay = self.wall0 + target / (self.pace or 1.0) - _monotonic()
            return super().select(delay) if delay > 0 else _NO_EVENTS
        if events := super().select(_DEADLOCK_WAIT_S):
            return events
        raise DeadlockError(
            "virtual time cannot advance: every task waits and nothing is scheduled"
        )


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """An event loop on virtual time: ``pace=None`` runs it as fast as it can, ``1.0`` in
    step with the wall clock, ``k`` k times faster."""

    def __init__(self, *, pace: float | None = None) -> None:
        self._clock = _Clock(self, pace)
        super().__init__(self._clock)

    def time(self) -> float:
        return self._clock.now

    def set_debug(self, enabled: bool) -> None:
        super().set_debug(enabled)
        # Asked for every future and handle made: a C callable costs no Python frame.
        self.get_debug = itertools.repeat(bool(enabled)).__next__  # type: ignore[method-assign]

    @property
    def pace(self) -> float | None:
        return self._clock.pace  # virtual seconds per wall second (None: flat out)

    def lag(self) -> float:
        """Seconds this loop's time is behind the wall clock's pace (0 when unpaced)."""
        c = self._clock
        return 0.0 if c.pace is None else max(0.0, _monotonic() - c.wall0 - c.now / c.pace)

    @property
    def turns(self) -> int:
        """Passes of the loop, counted at most once per poll of the real descriptors (the
        watchdog reads it from its thread)."""
        return self._clock.turns

    def call_at(
        self,
        when: float,
        callback: Callable[[*_Ts], object],
        *args: *_Ts,
        context: Context | None = None,
    ) -> asyncio.TimerHandle:
        timer = _base_call_at(self, when, callback, *args, context=context)
        clock = self._clock
        clock.seq += 1
        _push(clock.timers, (timer.when(), clock.seq, timer))
        return timer

    def call_later(
        self,
        delay: float,
        callback: Callable[[*_Ts], object],
        *args: *_Ts,
        context: Context | None = None,
    ) -> asyncio.TimerHandle:
        when = self._clock.now + delay  # a None delay raises TypeError, as asyncio's does
        return self.call_at(when, callback, *args, context=context)

    def set_pace(self, pace: float | None) -> None:
        """Run on at ``pace`` (None: flat out) from now on: a pause is not caught up."""
        clock = self._clock
        clock.pace, clock.wall0 = pace, _monotonic() - clock.now / (pace or 1.0)

    def set_stepper(self, stepper: Stepper | None) -> None:
        """Let ``stepper`` advance its world inline whenever the clock moves."""
        self._clock.stepper, self._clock.stepped_to = stepper, -_INF

    def call_last_at(self, when: float, callback: Callable[[], None]) -> Callable[[], None]:
        """Run ``callback`` at ``when`` once the instant is quiet: after every timer due
        then, the stepper's readings for it and every task they wake, transitively.
        Returns a function that cancels it."""
        clock = self._clock
        clock.seq += 1
        entry = [when, clock.seq, callback]
        _push(clock.last, entry)
        return functools.partial(entry.__setitem__, 2, None)


def run_virtual(coro: Any, *, pace: float | None = None) -> Any:
    """Run ``coro`` to completion on a fresh :class:`VirtualTimeLoop` and close it."""
    loop = VirtualTimeLoop(pace=pace)
    try:
        asyncio.set_event_loop(loop)
        return loop.run_until_complete(coro)
    finally:
        try:
            if tasks := [t for t in asyncio.all_tasks(loop) if not t.done()]:
                for t in tasks:
                    t.cancel()
                for t in loop.run_until_complete(wait_bounded(tasks, CANCEL_GRACE_S)):
                    abandon(t)
            loop.run_until_complete(loop.shutdown_asyncgens())
        finally:
            asyncio.set_event_loop(None)
            loop.close()
