"""Virtual time: an asyncio event loop whose clock jumps instead of waiting.

When every task waits, the clock moves to the next instant something is due (a timer, a
:meth:`~VirtualTimeLoop.call_last_at` callback, or a *stepper*'s next event, advanced inline).
Like trio's ``MockClock`` it uses only what a loop subclass may do in public: ``time()`` is a
number it sets, and its selector moves that number instead of sleeping. It keeps its timers
itself (asyncio's heap compares them in Python, log N times each); a due one's callback goes
to the ready queue through ``call_soon``, where asyncio would put it.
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
from contextvars import Context, copy_context
from typing import Any, Protocol, TypeVarTuple

from subsume.core.cancel import CANCEL_GRACE_S, abandon, abandoned, close_loop, wait_bounded

__all__ = ["CANCEL_GRACE_S", "DeadlockError", "Stepper", "StepperError", "VirtualTimeLoop"]
__all__ += ["abandon", "abandoned", "run_virtual", "wait_bounded"]

_Ts = TypeVarTuple("_Ts")
_push, _pop, _monotonic, _INF = heapq.heappush, heapq.heappop, time.monotonic, math.inf
_base_call_soon = asyncio.SelectorEventLoop.call_soon
_Events = list[tuple[selectors.SelectorKey, int]]
_Ctx = Context | None
_NO_EVENTS: _Events = []  # one list for every pass: asyncio only iterates it
#: Real descriptors are polled at most this often in wall time (a system call per pass costs
#: more than a control iteration), and this often while virtual time stands still: a poll
#: releases the interpreter lock, and every 1 ms a spinning loop starved the watchdog of it.
_POLL_EVERY_S, _SPIN_POLL_EVERY_S = 0.001, 0.02
_DEADLOCK_WAIT_S = 1.0  # waited on real descriptors with nothing virtual due, then a deadlock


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


class _Timer(asyncio.TimerHandle):
    """A timer of the clock's own; once due, cancelling it cancels its ready callback too."""

    __slots__ = ("ready",)
    ready: asyncio.Handle | None

    def cancel(self) -> None:
        super().cancel()
        if self.ready is not None:
            self.ready.cancel()


class _Clock(selectors.DefaultSelector):
    """The loop's selector (an ordinary one for real descriptors) and its clock.

    asyncio's pass calls ``select(timeout)`` before it runs what is ready: ``0`` when a callback
    is ready or the loop stops, else None (it holds no timer), and the instant is *quiet*
    unless a timer is due. (The state is here: CPython finds a loop's first 30 fastest.)
    """

    def __init__(self, loop: VirtualTimeLoop, pace: float | None) -> None:
        super().__init__()
        self.loop, self.pace, self.wall0 = loop, pace, _monotonic()
        self.stepper: Stepper | None = None
        self.now, self.stepped_to, self.polled, self.polled_at = 0.0, -_INF, -_INF, -_INF
        self.poll_every, self.turns, self.seq, self.made = _POLL_EVERY_S, 0, 0, 0
        #: ``[when, seq, callback or None]`` of the last callbacks, soonest first.
        self.last: list[list[Any]] = []
        self.timers: list[tuple[Any, ...]] = []  # (when, seq, timer, callback, args, context)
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
        now, timers, last = self.now, self.timers, self.last
        end = now + self.resolution
        fired = timers and timers[0][0] < end and self.fire(end)
        if fired or (timeout is not None and timeout < self.resolution):
            return _NO_EVENTS  # something is ready or due: not quiet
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
                        if self.made or (timers and timers[0][0] < end and self.fire(end)):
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
        if timers and timers[0][0] < self.now + self.resolution:
            self.fire(self.now + self.resolution)  # after the readings' wake-ups, as asyncio
        return _NO_EVENTS

    def fire(self, end: float) -> bool:
        """Hand every timer due before ``end`` to the ready queue; True if one was."""
        timers, fired = self.timers, False
        while timers and timers[0][0] < end:
            _, _, timer, callback, args, context = _pop(timers)
            if not timer.cancelled():
                timer.ready = _base_call_soon(self.loop, callback, *args, context=context)
                fired = True
        return fired

    def counting_call_soon(
        self, callback: Callable[[*_Ts], object], *args: *_Ts, context: _Ctx = None
    ) -> asyncio.Handle:
        self.made += 1
        return _base_call_soon(self.loop, callback, *args, context=context)

    def wait(self, target: float) -> _Events:
        """Wait on real I/O until the wall clock reaches ``target`` (paced), or a while (inf)."""
        if target < _INF:
            delay = self.wall0 + target / (self.pace or 1.0) - _monotonic()
            return super().select(delay) if delay > 0 else _NO_EVENTS
        if events := super().select(_DEADLOCK_WAIT_S):
            return events
        msg = "virtual time cannot advance: every task waits and nothing is scheduled"
        raise DeadlockError(msg)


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
        """Passes of the loop, counted once per poll of real descriptors (for the watchdog)."""
        return self._clock.turns

    def call_at(
        self, when: float, callback: Callable[[*_Ts], object], *args: *_Ts, context: _Ctx = None
    ) -> asyncio.TimerHandle:
        if context is None:
            context = copy_context()  # as asyncio's Handle does; kept to run it in
        timer = _Timer(when, callback, args, self, context)
        timer.ready = None
        clock = self._clock
        clock.seq += 1
        _push(clock.timers, (when, clock.seq, timer, callback, args, context))
        return timer

    def call_later(
        self, delay: float, callback: Callable[[*_Ts], object], *args: *_Ts, context: _Ctx = None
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
        """Run ``callback`` at ``when`` once the instant is quiet (after every timer due then,
        the stepper's readings for it and every task they wake); returns its cancel."""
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
        close_loop(loop)
