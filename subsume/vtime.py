"""Virtual time: an asyncio event loop whose clock jumps instead of waiting.

When every task is waiting, the loop moves its clock to the next instant something is due
(a timer, or the next event a *stepper* such as the simulator announces) and lets the
stepper advance its world inline up to that instant. Behaviours only ever use
``asyncio.sleep`` and timeouts, so the same code runs here and on the ordinary loop.

The loop is an ordinary ``asyncio.SelectorEventLoop`` built on two public extension points:
its :meth:`~VirtualTimeLoop.time` is a number it sets itself, and the selector it is given
(a :class:`selectors.BaseSelector`) does not sleep when asked to wait: it moves the clock
(the approach of trio's ``MockClock`` with ``autojump_threshold=0`` and of ``looptime``).
This module uses no private part of asyncio. For speed, on the Pythons it was tested on
and outside debug mode, the loop also runs the functions of
:mod:`subsume.asyncio_internals`, the one module that does: a leaner ``call_soon`` and
``call_at``, and a pass that does asyncio's and the selector's work in one Python frame.
Elsewhere asyncio's own pass, ``call_soon`` and ``call_at`` run.

>>> loop = VirtualTimeLoop()
>>> loop.run_until_complete(asyncio.sleep(3600.0))
>>> loop.time()
3600.0
>>> loop.close()
"""

from __future__ import annotations

import asyncio
import atexit
import contextlib
import heapq
import itertools
import math
import selectors
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Mapping
from contextvars import Context
from typing import Any, Protocol, TypeVarTuple

from subsume import asyncio_internals as internals
from subsume.asyncio_internals import TESTED_PYTHONS

_Ts = TypeVarTuple("_Ts")
_heappop = heapq.heappop
_heappush = heapq.heappush
_monotonic = time.monotonic
_base_call_soon = asyncio.SelectorEventLoop.call_soon
_INF = math.inf
#: What ``select`` returns when no real descriptor is ready (asyncio only iterates it): one
#: list for every pass, not a new one each.
_NO_EVENTS: list[tuple[selectors.SelectorKey, int]] = []
_base_call_at = asyncio.SelectorEventLoop.call_at
#: Whether loops made from now on run the fused pass where they can (tests turn it off to run
#: the clock's semantics on asyncio's own pass too).
_FUSED_PASS = True

__all__ = [
    "CANCEL_GRACE_S",
    "TESTED_PYTHONS",
    "DeadlockError",
    "Stepper",
    "StepperError",
    "VirtualTimeLoop",
    "abandon",
    "abandoned",
    "run_virtual",
    "wait_bounded",
]

#: Real file descriptors (the signal wake-up pipe, subprocess pipes) are polled at most this
#: often in wall time while callbacks are ready: a system call per pass would cost more than
#: a control iteration.
_POLL_EVERY_S = 0.001
#: ... and this often while virtual time stands still between two polls (a behaviour spins
#: on ``asyncio.sleep(0)``). Well above the interpreter's 5 ms switch interval: a poll gives
#: the interpreter lock up for an instant, and a thread waiting for the lock is woken by
#: each such release, finds it taken again and never asks for it; polled every millisecond,
#: a spinning loop starved the watchdog's thread for seconds.
_SPIN_POLL_EVERY_S = 0.02
#: How long to wait on real descriptors when nothing virtual is pending before giving up.
_DEADLOCK_WAIT_S = 1.0
#: How long cancelled tasks get to finish, in wall seconds and in seconds of the loop's own
#: clock (whichever runs out first), before a task that ignores cancellation is abandoned:
#: a run must end within a second of its duration or a signal, whatever a behaviour does.
CANCEL_GRACE_S = 0.5

if sys.version_info[:2] not in TESTED_PYTHONS:  # pragma: no cover - other interpreters
    warnings.warn(
        f"subsume's virtual clock was not tested on Python {sys.version_info[0]}."
        f"{sys.version_info[1]}; run tests/core/test_vtime.py before trusting simulated runs",
        RuntimeWarning,
        stacklevel=2,
    )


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


class _Clock(selectors.BaseSelector):
    """The loop's selector, and its virtual clock: waiting moves virtual time.

    Real descriptors are delegated to an ordinary selector. What the clock relies on
    (``BaseEventLoop._run_once`` on every tested Python): once per pass, before moving due
    timers to the ready queue, the loop calls ``select(timeout)`` with ``timeout == 0`` when
    a callback is ready, the loop is stopping or a timer is already due, and otherwise with
    the delay until its earliest timer (None when it has none). So a call with a positive or
    no timeout means the instant is *quiet*.

    The clock's state lives here, not on the loop: CPython keeps an object's attributes in
    a compact per-instance form only while it has at most 30 of them (``asyncio`` gives the
    loop 24), and only in that form does the interpreter find the loop's attributes and
    methods at their cached places on every pass (with them all on the loop, a control
    iteration cost about 3% more).
    """

    def __init__(self, loop: VirtualTimeLoop, pace: float | None) -> None:
        self._real = selectors.DefaultSelector()
        self._loop = loop
        self.stepper: Stepper | None = None
        self.pace = pace
        self._wall0 = time.monotonic()
        self.polled = -math.inf
        self.poll_every = _POLL_EVERY_S
        #: Virtual time at the latest poll of the real descriptors.
        self.polled_at = -math.inf
        #: How often the loop went round, counted at most once per poll (see _POLL_EVERY_S).
        self.turns = 0
        #: The :meth:`VirtualTimeLoop.call_last_at` callbacks, by instant.
        self.last: list[tuple[float, int, Callable[[], None]]] = []
        self.last_seq = 0
        #: Every timer handed out, by deadline: the loop's own queue is private, and the
        #: jump goes to a timer's exact deadline, not to ``now + timeout`` (which rounding
        #: can land a hair short of it).
        self.timers: list[tuple[float, int, asyncio.TimerHandle]] = []
        self.timer_seq = 0
        #: Handles the running last callbacks made ready (see :meth:`select`).
        self._made_ready: list[asyncio.Handle] = []
        #: The loop's ``call_soon`` outside the last callbacks: the lean one where this
        #: Python's loop is as tested, else None (asyncio's own); set by the loop.
        self.lean_call_soon: Callable[..., asyncio.Handle] | None = None
        self._counting = self.counting_call_soon
        #: True while the instant's last callbacks run (``call_soon`` is then counting).
        self.counting = False
        #: True while the loop runs its fused pass (see :meth:`VirtualTimeLoop._run_once`).
        self.fused = False
        #: The instant the stepper was last advanced to (its guard is checked at the next jump).
        self.stepped_to = -math.inf
        #: What the loop itself counts as "due now" (``BaseEventLoop`` uses the same).
        self.resolution = time.get_clock_info("monotonic").resolution

    def set_stepper(self, stepper: Stepper | None) -> None:
        self.stepper = stepper
        self.stepped_to = -math.inf

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def get_map(self) -> Mapping[Any, selectors.SelectorKey]:
        return self._real.get_map()

    def close(self) -> None:
        self._real.close()

    def counting_call_soon(
        self,
        callback: Callable[[*_Ts], object],
        *args: *_Ts,
        context: Context | None = None,
    ) -> asyncio.Handle:
        """The loop's ``call_soon`` while the instant's last callbacks run: it notes what
        they make ready."""
        lean = self.lean_call_soon
        if lean is not None:
            handle = lean(callback, *args, context=context)
        else:
            handle = _base_call_soon(self._loop, callback, *args, context=context)
        self._made_ready.append(handle)
        return handle

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        """Poll real I/O, and on a quiet instant move time on."""
        wall = _monotonic()
        if wall - self.polled >= self.poll_every:
            events = self.poll(wall)
            if events:
                return events
        if timeout is not None and timeout < self.resolution:
            return _NO_EVENTS  # a callback is ready or a timer is due: the instant is not quiet
        # Quiet: the loop has no timer due now, so every handle before ``end`` has run.
        loop = self._loop
        now = loop._now
        end = now + self.resolution
        timers = self.timers
        while timers and timers[0][0] < end:
            _heappop(timers)
        last = self.last
        if last and last[0][0] < end:
            # While the instant's last callbacks run, ``call_soon`` counts what they make
            # ready; when they make nothing ready and set no timer for now, the instant is
            # still quiet and time moves on in this same pass (a pass of the loop costs
            # more than a control iteration's own work). Counting only here, through an
            # instance attribute, keeps every other ``call_soon`` at its ordinary cost.
            made = self._made_ready
            made.clear()
            loop.call_soon = self._counting  # type: ignore[method-assign]
            self.counting = True
            try:
                while last and last[0][0] < end:
                    _heappop(last)[2]()
                    if made or (timers and timers[0][0] < end):
                        return _NO_EVENTS
            finally:
                self.counting = False
                lean = self.lean_call_soon
                if lean is None:
                    del loop.call_soon
                else:
                    loop.call_soon = lean  # type: ignore[method-assign,assignment]
        # The next instant anything is due: the stepper's next event, the next last
        # callback, or a timer before both.
        target = self.next_instant()
        # Only a timer before that instant can move it; whether it was cancelled is asked
        # of that timer alone (a Python call each pass would cost, most passes for nothing).
        while timers and timers[0][0] < target:
            if not timers[0][2].cancelled():
                target = timers[0][0]
                break
            _heappop(timers)
        if not timers and timeout is not None and now + timeout < target:
            target = now + timeout  # a timer made without call_at, if ever there is one
        return self.jump(now, target)

    def next_instant(self) -> float:
        """The stepper's next event or the next last callback, whichever comes first."""
        target = _INF
        stepper = self.stepper
        if stepper is not None:
            target = stepper.next_event_time()
            if target <= self.stepped_to:
                raise StepperError(
                    f"{type(stepper).__name__}.advance_to({self.stepped_to}) left its next"
                    " event due at or before that time; a stepper must move its schedule"
                    " forward"
                )
        last = self.last
        if last and last[0][0] < target:
            target = last[0][0]
        return target

    def jump(self, now: float, target: float) -> list[tuple[selectors.SelectorKey, int]]:
        """Move the clock from ``now`` to ``target`` and advance the stepper there.

        Returns the real events that arrived first (the clock has not moved then), if any.
        """
        if target == _INF:  # (a comparison, not a call: target is never -inf or NaN)
            return self._wait_for_real_io()
        if self.pace is not None:
            # Wait on the real descriptors until the wall clock catches up with ``target``,
            # so a signal (Ctrl-C) or I/O still wakes the loop promptly.
            delay = self._wall0 + target / self.pace - time.monotonic()
            if delay > 0:
                events = self._real.select(delay)
                if events:
                    return events
        if target > now:
            self._loop._now = target
        stepper = self.stepper
        if stepper is not None:
            # Its guard (the next event after ``target``) is checked at the next jump: the
            # stepper is asked for its next event once per jump, not twice.
            self.stepped_to = target
            stepper.advance_to(target)
        return _NO_EVENTS

    def poll(self, wall: float) -> list[tuple[selectors.SelectorKey, int]]:
        """Poll the real descriptors (at ``wall``, the monotonic clock) and count a turn."""
        self.polled = wall
        self.turns += 1
        now = self._loop._now
        self.poll_every = _POLL_EVERY_S if now != self.polled_at else _SPIN_POLL_EVERY_S
        self.polled_at = now
        return self._real.select(0)

    def _wait_for_real_io(self) -> list[tuple[selectors.SelectorKey, int]]:
        # Nothing is pending in virtual time; only real I/O (a signal, a pipe) can still
        # wake a task. Wait a little for it, then say what is wrong.
        events = self._real.select(_DEADLOCK_WAIT_S)
        if events:
            return events
        raise DeadlockError(
            "virtual time cannot advance: every task waits and nothing is scheduled"
        )


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """An event loop on virtual time, optionally paced to the wall clock.

    ``pace``: None runs as fast as possible; ``1.0`` keeps virtual time in step with the wall
    clock (for watching a simulation); ``k`` runs k times faster than real time.

    Each pass of the loop runs the ready callbacks; when nothing is ready and no timer is
    due at the current instant, the instant is *quiet*: the loop runs the instant's
    :meth:`call_last_at` callbacks, and only then moves the clock on.
    """

    def __init__(self, *, pace: float | None = None) -> None:
        # Two attributes of its own, beside asyncio's (see _Clock for why so few).
        self._now = 0.0
        self._clock_selector = _Clock(self, pace)
        super().__init__(self._clock_selector)
        self._use_fast_paths(not self.get_debug())

    def time(self) -> float:
        return self._now

    def set_debug(self, enabled: bool) -> None:
        super().set_debug(enabled)
        if hasattr(self, "_clock_selector"):  # asyncio sets it once before __init__ ends
            self._use_fast_paths(not enabled)
        # Asked for every future and handle made (four times a control iteration): a C
        # callable in the instance costs no Python frame.
        self.get_debug = itertools.repeat(bool(enabled)).__next__  # type: ignore[method-assign]

    def close(self) -> None:
        super().close()
        self._use_fast_paths(False)  # a closed loop's call_soon raises, as asyncio's does

    def _use_fast_paths(self, on: bool) -> None:
        # Not in debug mode, where asyncio's call_soon checks the thread and the callback
        # and its pass times each callback.
        clock = self._clock_selector
        had = clock.lean_call_soon is not None
        lean = clock.lean_call_soon = internals.lean_call_soon(self) if on else None
        was_fused = clock.fused
        clock.fused = _FUSED_PASS and lean is not None
        if clock.fused:
            clock.timers.clear()  # the fused pass and call_at use the loop's own heap
        elif was_fused:
            # asyncio's pass and the clock's select take over: they need the clock's record
            # of every timer, which the fused pass does not keep.
            clock.timers[:] = internals.timer_records(self)
            heapq.heapify(clock.timers)
            clock.timer_seq = len(clock.timers)
        if clock.counting:
            return  # the last callbacks are running: select() puts it in place after them
        if lean is not None:
            self.call_soon = lean  # type: ignore[method-assign,assignment]
        elif had:
            del self.call_soon

    def _run_once(self) -> None:
        """Run the loop's passes: the fused pass where it is on, else asyncio's own pass.

        The fused pass (:func:`subsume.asyncio_internals.run_passes`, on the tested Pythons
        outside debug mode) does what asyncio's passes and the clock's ``select`` do, in one
        Python frame until the loop stops; ``tests/core/test_vtime.py`` runs the clock's
        semantics tests both ways.
        """
        if self._clock_selector.fused:
            internals.run_passes(self, self._clock_selector)
        else:
            super()._run_once()  # type: ignore[misc]

    @property
    def turns(self) -> int:
        """How often the loop went round, counted at most once per poll of the real descriptors.

        The watchdog reads it from its thread: a loop that turns while neither the clock nor
        the control loop moves has tasks that await only what is ready at once.
        """
        return self._clock_selector.turns

    def call_at(
        self,
        when: float,
        callback: Callable[[*_Ts], object],
        *args: *_Ts,
        context: Context | None = None,
    ) -> asyncio.TimerHandle:
        clock = self._clock_selector
        if clock.fused:
            # The fused pass reads the loop's own heap: two frames instead of asyncio's five.
            return internals.make_timer(self, when, callback, args, context)
        timer = _base_call_at(self, when, callback, *args, context=context)
        clock.timer_seq += 1
        _heappush(clock.timers, (timer.when(), clock.timer_seq, timer))
        return timer

    def call_later(
        self,
        delay: float,
        callback: Callable[[*_Ts], object],
        *args: *_Ts,
        context: Context | None = None,
    ) -> asyncio.TimerHandle:
        if delay is None:
            raise TypeError("delay must not be None")
        return self.call_at(self._now + delay, callback, *args, context=context)

    def set_stepper(self, stepper: Stepper | None) -> None:
        """Let ``stepper`` advance its world inline whenever the clock moves."""
        self._clock_selector.set_stepper(stepper)

    def call_last_at(self, when: float, callback: Callable[[], None]) -> None:
        """Run ``callback`` at virtual time ``when``, after everything else due then.

        "Everything else" is every timer due at ``when``, the stepper's readings for it and
        every task they wake, transitively: the callback runs once the instant is quiet.
        The control loop uses this so that each iteration sees every behaviour's reaction
        to the readings of that instant, whatever order their timers were set in.
        """
        clock = self._clock_selector
        clock.last_seq += 1
        heapq.heappush(clock.last, (when, clock.last_seq, callback))

    def cancel_last(self, callback: Callable[[], None]) -> None:
        """Forget every pending :meth:`call_last_at` of ``callback``."""
        # In place: a pass of the loop may hold this list while a callback cancels another;
        # a new list there would leave the old one's entries to run a second time.
        last = self._clock_selector.last
        last[:] = [e for e in last if e[2] is not callback]
        heapq.heapify(last)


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
        for t in loop.run_until_complete(wait_bounded(tasks, CANCEL_GRACE_S)):
            abandon(t)
    loop.run_until_complete(loop.shutdown_asyncgens())


async def wait_bounded(tasks: Iterable[asyncio.Future[Any]], timeout_s: float) -> set[Any]:
    """Wait for ``tasks`` at most ``timeout_s`` on the wall clock *and* on the loop's clock.

    Returns those still pending. The wall-clock bound holds on a :class:`VirtualTimeLoop`
    too, even when a task keeps the loop busy so that virtual time never moves; the loop's
    bound keeps a fast virtual run from simulating many seconds while it waits.
    """
    pending: set[Any] = {t for t in tasks if not t.done()}
    if not pending:
        return pending
    loop = asyncio.get_running_loop()
    expired: asyncio.Future[None] = loop.create_future()

    def expire() -> None:
        if not expired.done():
            expired.set_result(None)

    def from_thread() -> None:
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            loop.call_soon_threadsafe(expire)

    timer = threading.Timer(timeout_s, from_thread)
    timer.daemon = True
    timer.start()
    handle = loop.call_later(timeout_s, expire)
    try:
        while pending and not expired.done():
            await asyncio.wait({*pending, expired}, return_when=asyncio.FIRST_COMPLETED)
            pending = {t for t in pending if not t.done()}
    finally:
        timer.cancel()
        handle.cancel()
    return pending


#: Tasks given up on, kept alive: were one collected, Python would close its coroutine,
#: which runs the task's code again (a behaviour that catches everything may then loop
#: for ever). The command line leaves with ``os._exit`` when this is not empty.
_abandoned: list[asyncio.Future[Any]] = []


@atexit.register
def _close_abandoned() -> None:
    # Close them while the interpreter is whole: collected during its shutdown instead,
    # their cleanup code would run with the modules' globals already gone.
    while _abandoned:
        task = _abandoned.pop()
        coro = task.get_coro() if isinstance(task, asyncio.Task) else None
        if coro is not None:
            with contextlib.suppress(BaseException):
                coro.close()


def abandon(task: asyncio.Future[Any]) -> None:
    """Give up on a task that ignores cancellation: it stays pending and referenced, and
    asyncio is told not to report it as "destroyed but pending" (the run has recorded it).
    ``_log_destroy_pending`` is the flag asyncio itself keeps for this."""
    _abandoned.append(task)
    internals.quiet_destroy(task)


def abandoned() -> int:
    """How many tasks this process has given up on (see :func:`abandon`)."""
    return len(_abandoned)
