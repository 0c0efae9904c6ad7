"""Virtual time: an asyncio event loop whose clock jumps instead of waiting.

When every task is waiting, the loop moves its clock to the next instant something is due
(a timer, or the next event a *stepper* such as the simulator announces) and lets the
stepper advance its world inline up to that instant. Behaviours only ever use
``asyncio.sleep`` and timeouts, so the same code runs here and on the ordinary loop.

>>> loop = VirtualTimeLoop()
>>> loop.run_until_complete(asyncio.sleep(3600.0))
>>> loop.time()
3600.0
>>> loop.close()
"""

from __future__ import annotations

import asyncio
import heapq
import math
import time
from collections.abc import Callable
from typing import Any, Protocol

__all__ = ["DeadlockError", "Stepper", "StepperError", "VirtualTimeLoop", "run_virtual"]

#: Real file descriptors (the signal wake-up pipe, subprocess pipes) are polled at most this
#: often in wall time: a system call per pass would cost more than a control iteration.
_POLL_EVERY_S = 0.001
#: How long to wait on real descriptors when nothing virtual is pending before giving up.
_DEADLOCK_WAIT_S = 1.0


class Stepper(Protocol):
    """Something that advances a world as virtual time moves (the simulator backend)."""

    def next_event_time(self) -> float:
        """The next instant at which the stepper has something to publish (``inf``: never)."""
        ...

    def advance_to(self, t: float) -> None:
        """Advance the world up to ``t`` and publish what is due at ``t``."""
        ...


class DeadlockError(RuntimeError):
    """Every task waits on something that can never happen in virtual time."""


class StepperError(RuntimeError):
    """A stepper did not move its own schedule forward, which would stall virtual time."""


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """An event loop on virtual time, optionally paced to the wall clock.

    ``pace``: None runs as fast as possible; ``1.0`` keeps virtual time in step with the wall
    clock (for watching a simulation); ``k`` runs k times faster than real time.

    One pass of the loop (``_run_once``) runs the ready callbacks; when nothing is ready and
    no timer is due at the current instant, the instant is *quiet*: the loop runs the
    instant's :meth:`call_last_at` callbacks, and only then moves the clock on.
    """

    def __init__(self, *, pace: float | None = None) -> None:
        super().__init__()
        self._now = 0.0
        self._stepper: Stepper | None = None
        self._pace = pace
        self._wall0 = time.monotonic()
        self._polled = -math.inf
        self._last: list[tuple[float, int, Callable[[], None]]] = []
        self._last_seq = 0

    def time(self) -> float:
        return self._now

    def set_stepper(self, stepper: Stepper | None) -> None:
        """Let ``stepper`` advance its world inline whenever the clock moves."""
        self._stepper = stepper

    def call_last_at(self, when: float, callback: Callable[[], None]) -> None:
        """Run ``callback`` at virtual time ``when``, after everything else due then.

        "Everything else" is every timer due at ``when``, the stepper's readings for it and
        every task they wake, transitively: the callback runs once the instant is quiet.
        The control loop uses this so that each iteration sees every behaviour's reaction
        to the readings of that instant, whatever order their timers were set in.
        """
        self._last_seq += 1
        heapq.heappush(self._last, (when, self._last_seq, callback))

    def cancel_last(self, callback: Callable[[], None]) -> None:
        """Forget every pending :meth:`call_last_at` of ``callback``."""
        # In place: a pass of the loop may hold this list while a callback cancels another;
        # a new list there would leave the old one's entries to run a second time.
        self._last[:] = [e for e in self._last if e[2] is not callback]
        heapq.heapify(self._last)

    # The loop's own pass. asyncio's BaseEventLoop._run_once computes a select timeout from
    # the wall clock; here time only moves when the instant is quiet, so the pass is ours.
    def _run_once(self) -> None:
        ready = self._ready  # type: ignore[attr-defined]
        sched = self._scheduled  # type: ignore[attr-defined]
        while sched and sched[0]._cancelled:
            self._timer_cancelled_count -= 1  # type: ignore[attr-defined]
            heapq.heappop(sched)._scheduled = False

        wall = time.monotonic()
        if wall - self._polled >= _POLL_EVERY_S:
            self._polled = wall
            events = self._selector.select(0)  # type: ignore[attr-defined]
            if events:
                self._process_events(events)  # type: ignore[attr-defined]

        now = self._now
        end = now + self._clock_resolution  # type: ignore[attr-defined]
        if not ready and not self._stopping and not (sched and sched[0]._when < end):  # type: ignore[attr-defined]
            last = self._last
            if last and last[0][0] < end:
                heapq.heappop(last)[2]()
            else:
                self._advance(sched, last)
                end = self._now + self._clock_resolution  # type: ignore[attr-defined]

        while sched and sched[0]._when < end:
            handle = heapq.heappop(sched)
            handle._scheduled = False
            ready.append(handle)

        for _ in range(len(ready)):
            handle = ready.popleft()
            if not handle._cancelled:
                handle._run()
        handle = None  # break the reference cycle an exception in a callback would leave
        # The instant often goes quiet right here: run its last callbacks without another
        # pass (a pass costs more than a control iteration's own work).
        last = self._last
        while (
            last
            and not ready
            and last[0][0] < end
            and not self._stopping  # type: ignore[attr-defined]
            and not (sched and sched[0]._when < end)
        ):
            heapq.heappop(last)[2]()

    def _advance(self, sched: list[Any], last: list[tuple[float, int, Any]]) -> None:
        """Move the clock to the next instant anything is due and step the world to it."""
        target = sched[0]._when if sched else math.inf
        stepper = self._stepper
        if stepper is not None:
            target = min(target, stepper.next_event_time())
        if last and last[0][0] < target:
            target = last[0][0]
        if math.isinf(target):
            self._wait_for_real_io()
            return
        if self._pace is not None:
            # Wait on the real descriptors until the wall clock catches up with ``target``,
            # so a signal (Ctrl-C) or I/O still wakes the loop promptly.
            delay = self._wall0 + target / self._pace - time.monotonic()
            if delay > 0:
                events = self._selector.select(delay)  # type: ignore[attr-defined]
                if events:
                    self._process_events(events)  # type: ignore[attr-defined]
                    return
        self._now = max(self._now, target)
        if stepper is not None:
            stepper.advance_to(target)
            if stepper.next_event_time() <= target:
                raise StepperError(
                    f"{type(stepper).__name__}.advance_to({target}) left its next event"
                    " due at or before that time; a stepper must move its schedule forward"
                )

    def _wait_for_real_io(self) -> None:
        # Nothing is pending in virtual time; only real I/O (a signal, a pipe) can still
        # wake a task. Wait a little for it, then say what is wrong.
        events = self._selector.select(_DEADLOCK_WAIT_S)  # type: ignore[attr-defined]
        if events:
            self._process_events(events)  # type: ignore[attr-defined]
            return
        if self._ready:  # type: ignore[attr-defined]
            return
        raise DeadlockError(
            "virtual time cannot advance: every task waits and nothing is scheduled"
        )


def run_virtual(coro: Any, *, pace: float | None = None) -> Any:
    """Run ``coro`` to completion on a fresh :class:`VirtualTimeLoop` and close it."""
    loop = VirtualTimeLoop(pace=pace)
    try:
        asyncio.set_event_loop(loop)
        return loop.run_until_complete(coro)
    finally:
        try:
            _cancel_all(loop)
        finally:
            asyncio.set_event_loop(None)
            loop.close()


def _cancel_all(loop: asyncio.AbstractEventLoop) -> None:
    tasks = [t for t in asyncio.all_tasks(loop) if not t.done()]
    for t in tasks:
        t.cancel()
    if tasks:
        loop.run_until_complete(asyncio.gather(*tasks, return_exceptions=True))
    loop.run_until_complete(loop.shutdown_asyncgens())
