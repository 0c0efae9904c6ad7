"""What the virtual clock relies on that asyncio does not document, all in one module.

:mod:`subsume.vtime` builds its clock on asyncio's public extension points (a loop's
``time()``, the selector it is given). For speed, on the CPython versions in
:data:`TESTED_PYTHONS` and outside debug mode, it also runs the functions here, which read
and write asyncio's private fields: the loop's ready queue (``_ready``), its timer heap
(``_scheduled``, ``_timer_cancelled_count``), ``_stopping`` and ``_process_events``, and the
fields of ``Handle`` and ``TimerHandle``. CPython 3.11 to 3.13 keep them alike;
``tests/core/test_vtime.py`` checks each one and runs the clock's semantics tests both with
these functions and without, and ``tests/core/test_no_private_asyncio.py`` fails if any
other module of subsume touches an asyncio internal.

- :func:`lean_call_soon`: ``call_soon`` in one Python frame (asyncio's takes four).
- :func:`make_timer`: ``call_at`` in one frame of its own (asyncio's takes five).
- :func:`run_passes`: the loop's passes, fused with the clock's ``select``, in one frame for
  the whole run, callbacks run without ``Handle._run``'s frame.
- :func:`quiet_destroy`: the flag that tells asyncio a pending task was given up on.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import heapq
import math
import sys
import time
from asyncio import format_helpers
from collections.abc import Callable
from contextvars import Context, copy_context
from typing import Any

__all__ = [
    "TESTED_PYTHONS",
    "lean_call_soon",
    "make_timer",
    "quiet_destroy",
    "run_passes",
    "supported",
    "timer_records",
]

#: The minor versions of CPython whose event loop these functions were tested against. The
#: clock also relies on one behaviour of ``BaseEventLoop`` that the documentation does not
#: promise (see ``subsume.vtime._Clock``); ``tests/core/test_vtime.py`` checks both and fails
#: loudly on an interpreter where they differ.
TESTED_PYTHONS = ((3, 11), (3, 12), (3, 13))

_heappop = heapq.heappop
_heappush = heapq.heappush
_monotonic = time.monotonic
_INF = math.inf
_Handle = asyncio.Handle
_new_handle = _Handle.__new__
_TimerHandle = asyncio.TimerHandle
_new_timer = _TimerHandle.__new__
#: asyncio's own threshold for sweeping cancelled timers out of the heap.
_MIN_TIMERS_TO_CLEAN = 100
#: The fused pass reads the wall clock (to know when to poll) once in this many passes.
_PASSES_PER_WALL_CHECK = 8


def supported(loop: asyncio.AbstractEventLoop) -> bool:
    """True on a tested Python whose loop has the ready queue and timer heap expected."""
    return (
        sys.version_info[:2] in TESTED_PYTHONS
        and type(getattr(loop, "_ready", None)) is collections.deque
        and type(getattr(loop, "_scheduled", None)) is list
    )


def lean_call_soon(loop: asyncio.AbstractEventLoop) -> Callable[..., asyncio.Handle] | None:
    """``loop.call_soon`` as asyncio's does it outside debug mode, in one Python call
    instead of four: a task wakes through it twice a control iteration, and asyncio's
    ``call_soon``, ``_check_closed``, ``_call_soon`` and ``Handle.__init__`` cost about 7%
    of one. The handle's fields are the ones ``Handle.__init__`` sets (a test compares them).

    None where :func:`supported` says no: the loop then runs asyncio's own ``call_soon``.
    """
    if not supported(loop):
        return None
    append = loop._ready.append  # type: ignore[attr-defined]

    def call_soon(
        callback: Callable[..., object], *args: Any, context: Context | None = None
    ) -> asyncio.Handle:
        # Handle.__init__'s fields outside debug mode, set here: its frame and its
        # get_debug() call cost a third of a wake-up.
        handle: Any = _new_handle(_Handle)
        handle._callback = callback
        handle._args = args
        handle._loop = loop
        handle._cancelled = False
        handle._context = copy_context() if context is None else context
        handle._repr = None
        handle._source_traceback = None
        append(handle)
        return handle  # type: ignore[no-any-return]

    return call_soon


def make_timer(
    loop: asyncio.AbstractEventLoop,
    when: float,
    callback: Callable[..., object],
    args: tuple[Any, ...],
    context: Context | None,
) -> asyncio.TimerHandle:
    """asyncio's ``call_at`` outside debug mode, on an open loop: the timer, on its heap.

    The fields are :func:`lean_call_soon`'s and ``TimerHandle``'s, written out again: a
    shared helper would be the very frame this saves (a behaviour's every sleep and timeout
    comes here).
    """
    if when is None:
        raise TypeError("when cannot be None")
    timer: Any = _new_timer(_TimerHandle)
    timer._callback = callback
    timer._args = args
    timer._loop = loop
    timer._cancelled = False
    timer._context = copy_context() if context is None else context
    timer._repr = None
    timer._source_traceback = None
    timer._when = when
    timer._scheduled = True
    _heappush(loop._scheduled, timer)  # type: ignore[attr-defined]
    return timer  # type: ignore[no-any-return]


def timer_records(loop: asyncio.AbstractEventLoop) -> list[tuple[float, int, asyncio.TimerHandle]]:
    """``(deadline, order, timer)`` of every timer on the loop's heap."""
    scheduled: list[Any] = getattr(loop, "_scheduled", [])
    return [(h._when, i, h) for i, h in enumerate(scheduled)]


def quiet_destroy(task: asyncio.Future[Any]) -> None:
    """Tell asyncio not to report ``task`` as "destroyed but pending" (the flag asyncio itself
    keeps for this)."""
    with contextlib.suppress(AttributeError):
        task._log_destroy_pending = False  # type: ignore[attr-defined]


def run_passes(loop: asyncio.AbstractEventLoop, clock: Any) -> None:
    """Run the loop's passes until it stops, or until the fused pass is turned off.

    What one of asyncio's passes and the clock's ``select`` do together, in one Python frame
    for the whole run rather than four calls per pass: poll the real descriptors (at most
    every millisecond or so), on a quiet instant run its last callbacks and move time on,
    collect the due timers, run the ready callbacks. ``clock`` is the loop's
    ``subsume.vtime._Clock``.
    """
    base: Any = loop  # asyncio's fields, untyped: the loop as its own pass sees it
    ready: collections.deque[Any] = base._ready
    popleft = ready.popleft
    scheduled: list[Any] = base._scheduled
    last = clock.last
    resolution = clock.resolution
    countdown = 1
    while True:
        countdown -= 1
        if not countdown:
            # The wall clock is read every few passes (a pass takes microseconds): the
            # real descriptors are still polled at most every millisecond or so.
            countdown = _PASSES_PER_WALL_CHECK
            wall = _monotonic()
            if wall - clock.polled >= clock.poll_every:
                events = clock.poll(wall)
                if events:
                    base._process_events(events)
        if not ready and not base._stopping:
            now = base._now
            end = now + resolution
            # (A cancelled timer due now makes one more pass, where it is dropped.)
            if not scheduled or scheduled[0]._when >= end:
                # Quiet: the instant's last callbacks, then (if they made nothing ready
                # and set no timer for now) on to the next instant, in this same pass.
                while last and last[0][0] < end:
                    _heappop(last)[2]()
                    if ready or (scheduled and scheduled[0]._when < end):
                        break
                else:
                    # clock.next_instant() and clock.jump() written out for the usual
                    # case (two calls an instant fewer); they run for the rest.
                    target = _INF
                    if base._timer_cancelled_count:  # (asyncio counts those on the heap)
                        _drop_cancelled_timers(base, scheduled)
                    if scheduled:
                        target = scheduled[0]._when
                    stepper = clock.stepper
                    if stepper is not None:
                        at = stepper.next_event_time()
                        if at <= clock.stepped_to:
                            clock.next_instant()  # raises StepperError, with its message
                        if at < target:
                            target = at
                    if last and last[0][0] < target:
                        target = last[0][0]
                    if target == _INF or clock.pace is not None:
                        events = clock.jump(now, target)
                        if events:
                            base._process_events(events)
                    else:
                        if target > now:
                            base._now = target
                        if stepper is not None:
                            clock.stepped_to = target
                            stepper.advance_to(target)
        end = base._now + resolution
        while scheduled and scheduled[0]._when < end:
            handle = _heappop(scheduled)
            handle._scheduled = False
            if handle._cancelled:
                base._timer_cancelled_count -= 1
            else:
                ready.append(handle)
        for _ in range(len(ready)):
            handle = popleft()
            if handle._cancelled:
                continue
            # Handle._run without its frame: the same call, the same error handling.
            try:
                handle._context.run(handle._callback, *handle._args)
            except (SystemExit, KeyboardInterrupt):
                raise
            except BaseException as exc:
                _callback_failed(base, handle, exc)
        handle = None  # no cycle through a failed callback
        if base._stopping or not clock.fused:
            return


def _drop_cancelled_timers(base: Any, scheduled: list[Any]) -> None:
    """Drop the cancelled timers at the heap's head, and every cancelled one once they
    are most of it (asyncio's rules)."""
    if len(scheduled) > _MIN_TIMERS_TO_CLEAN and base._timer_cancelled_count * 2 > len(scheduled):
        for handle in scheduled:
            if handle._cancelled:
                handle._scheduled = False
        scheduled[:] = [h for h in scheduled if not h._cancelled]
        heapq.heapify(scheduled)
        base._timer_cancelled_count = 0
        return
    while scheduled and scheduled[0]._cancelled:
        base._timer_cancelled_count -= 1
        _heappop(scheduled)._scheduled = False


def _callback_failed(base: Any, handle: Any, exc: BaseException) -> None:
    # What Handle._run reports (debug mode, with its source traceback, never comes here).
    callback = handle._callback
    source = format_helpers._format_callback_source(callback, handle._args)
    base.call_exception_handler(
        {"message": f"Exception in callback {source}", "exception": exc, "handle": handle}
    )
