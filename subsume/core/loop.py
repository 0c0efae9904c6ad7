"""The control loop: one body for real and virtual time.

Each iteration runs through the clock's :meth:`~subsume.core.clock.Clock.call_last_at`: in
virtual time as the instant's last callback, after every behaviour has reacted to that
instant's readings and timers, whatever their order; on the wall clock at its due time,
and an iteration that runs more than ``late_s`` after it was due is reported as late.

With the ``on_change`` trigger a proposal change also runs an iteration at once (at the end
of its instant in virtual time), and so does the end of a wire's hold or a commitment.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable

from subsume.core.clock import Clock

__all__ = ["ControlLoop", "Iterate"]

#: One control iteration at time ``now``; returns True when the run should end.
Iterate = Callable[[float], bool]


def _no_deadline(now: float) -> float:
    return math.inf


class ControlLoop:
    """Runs ``iterate`` every ``period`` seconds from ``t0``, ``last`` times (or for ever).

    ``on_late(k, now, late_s)`` hears of an iteration that ran late; ``deadline(now)`` gives
    the next instant after ``now`` when arbitration changes by itself (a hold ending), where
    an ``on_change`` loop runs an extra iteration.
    """

    def __init__(
        self,
        clock: Clock,
        *,
        period: float,
        late_s: float,
        on_late: Callable[[int, float, float], None],
        on_change: bool = False,
        deadline: Callable[[float], float] = _no_deadline,
    ) -> None:
        self._clock = clock
        self._period = period
        self._late_s = late_s
        self._on_late = on_late
        self._on_change = on_change
        self._deadline = deadline
        self._iterate: Iterate | None = None
        self._done: asyncio.Future[None] | None = None
        self._pending = False
        self._deadline_at = math.inf
        self._wake: Callable[[], None] | None = None

    async def run(self, iterate: Iterate, t0: float, last: float) -> None:
        """Iterate until ``last`` iterations ran or an iteration says the run should end."""
        if last <= 0:
            return
        loop = asyncio.get_running_loop()
        now_of = loop.time
        call_last_at = self._clock.call_last_at
        period, late_s, on_late = self._period, self._late_s, self._on_late
        if self._on_change:
            iterate = self._once_per_instant(iterate)
        self._iterate = iterate
        done = self._done = loop.create_future()
        count = 0
        cancel: Callable[[], None]
        # Paced virtual time runs each iteration at its instant, and after a held loop it
        # catches up in a burst: late is how far behind the wall it then is, above the least
        # it has been (the start, importing numpy and pymunk, leaves it behind a while).
        clock = self._clock
        lag = clock.lag if clock.virtual and clock.follows_wall else None
        floor = math.inf

        def tick() -> None:
            nonlocal count, cancel, floor
            count += 1
            now = now_of()
            late = now - (t0 + count * period)  # on the wall clock
            if lag is not None:
                behind = lag()
                floor = min(floor, behind)
                late = behind - floor
            if late > late_s:
                on_late(count, now, late)
            try:
                stop = iterate(now)
            except BaseException as exc:
                if not done.done():
                    done.set_exception(exc)
                return
            if stop or count >= last:
                if not done.done():
                    done.set_result(None)
            else:
                cancel = call_last_at(t0 + (count + 1) * period, tick)

        cancel = call_last_at(t0 + period, tick)
        try:
            await done
        finally:
            cancel()
            self._iterate = self._done = None
            self._cancel_wake()

    def changed(self) -> None:
        """A proposal changed: with ``on_change``, run an iteration at the end of this instant."""
        if not self._on_change or self._pending or self._iterate is None:
            return
        self._pending = True
        clock = self._clock
        clock.call_last_at(clock.time(), self._takeover)

    def _takeover(self) -> None:
        self._pending = False
        iterate, done = self._iterate, self._done
        if iterate is None or done is None:
            return
        try:
            stop = iterate(self._clock.time())
        except BaseException as exc:
            if not done.done():
                done.set_exception(exc)
            return
        if stop and not done.done():
            done.set_result(None)  # the backend finished: end the run as a periodic one would

    def _once_per_instant(self, iterate: Iterate) -> Iterate:
        """``iterate``, skipped when an iteration already ran at this very instant."""
        last_at = -math.inf
        deadline = self._deadline

        def once(now: float) -> bool:
            nonlocal last_at
            if now == last_at:
                return False
            last_at = now
            stop = iterate(now)
            if not stop:
                self._wake_at(deadline(now))
            return stop

        return once

    def _wake_at(self, when: float) -> None:
        """Run a takeover iteration at ``when``, when a wire's hold or a commitment ends."""
        if not math.isfinite(when) or when == self._deadline_at:
            return
        self._deadline_at = when

        def due() -> None:
            if self._deadline_at == when:  # a later pick may have moved the deadline
                self._deadline_at = math.inf
                self._takeover()

        self._cancel_wake()
        self._wake = self._clock.call_last_at(when, due)

    def _cancel_wake(self) -> None:
        # A pending wake-up after the run would move virtual time past the run's end.
        cancel, self._wake = self._wake, None
        if cancel is not None:
            cancel()
