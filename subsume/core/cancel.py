r"""Cancelling tasks within a bound, and giving up on those that ignore it.

A task that catches ``CancelledError`` and goes on would hang a run's end (and the host)
forever: the runtime waits for its tasks with :func:`wait_bounded` and :func:`abandon`\ s
those still running after :data:`CANCEL_GRACE_S`.
"""

from __future__ import annotations

import asyncio
import atexit
import contextlib
import functools
import heapq
import os
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["CANCEL_GRACE_S", "abandon", "abandoned", "close_loop", "wait_bounded"]

#: How long cancelled tasks get to finish, in wall seconds and in the loop's own seconds
#: (whichever runs out first), before one that ignores cancellation is abandoned.
CANCEL_GRACE_S = 0.5


async def wait_bounded(tasks: Iterable[asyncio.Future[Any]], timeout_s: float) -> set[Any]:
    """Wait for ``tasks`` at most ``timeout_s`` on the wall clock *and* on the loop's clock
    (the wall bound holds even when a task keeps virtual time still); returns those still
    pending."""
    if not (pending := {t for t in tasks if not t.done()}):
        return pending
    loop = asyncio.get_running_loop()
    expired: asyncio.Future[None] = loop.create_future()

    def expire() -> None:
        if not expired.done():
            expired.set_result(None)

    def from_thread() -> None:
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            loop.call_soon_threadsafe(expire)

    cancel_alarm = _alarms.after(timeout_s, from_thread)
    handle = loop.call_later(timeout_s, expire)
    try:
        while pending and not expired.done():
            await asyncio.wait({*pending, expired}, return_when=asyncio.FIRST_COMPLETED)
            pending = {t for t in pending if not t.done()}
    finally:
        cancel_alarm()
        handle.cancel()
    return pending


class _WallAlarms:
    """One thread for the wall-clock bounds of every :func:`wait_bounded` under way.

    A ``threading.Timer`` each cost a thread started, and waited for, at the end of every
    run: a team of 300 robots ends 300 runs at once, an environment one per episode. The
    thread leaves when nothing is due, and the next bound starts another.
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        #: ``(due, seq, [callback or None])``: a cancelled bound stays until it is due.
        self._due: list[tuple[float, int, list[Callable[[], None] | None]]] = []
        self._seq = 0
        self._running = False

    def after(self, delay_s: float, callback: Callable[[], None]) -> Callable[[], None]:
        """Call ``callback`` from the thread ``delay_s`` wall seconds from now; returns a
        function that cancels it."""
        entry: list[Callable[[], None] | None] = [callback]
        with self._cond:
            self._seq += 1
            heapq.heappush(self._due, (time.monotonic() + delay_s, self._seq, entry))
            if self._running:
                self._cond.notify()
            else:
                self._running = True
                threading.Thread(target=self._run, name="subsume-wall-bound", daemon=True).start()
        return functools.partial(entry.__setitem__, 0, None)

    def _run(self) -> None:
        due = self._due
        with self._cond:
            try:
                while due:
                    wait = due[0][0] - time.monotonic()
                    if wait > 0:
                        self._cond.wait(wait)
                        continue
                    callback = heapq.heappop(due)[2][0]
                    if callback is not None:
                        self._cond.release()
                        try:
                            callback()
                        finally:
                            self._cond.acquire()
            finally:
                self._running = False  # (a callback that raised: the next bound starts anew)


_alarms = _WallAlarms()


def _after_fork_in_child() -> None:
    global _alarms
    _alarms = _WallAlarms()  # the parent's thread is not in the child, its lock may be held


os.register_at_fork(after_in_child=_after_fork_in_child)


#: Tasks given up on, kept alive: were one collected, Python would close its coroutine and
#: so run its code again. The command line leaves with ``os._exit`` when there are any.
_abandoned: list[asyncio.Future[Any]] = []
_hushed: set[int] = set()  # their ids (a reference would keep them alive)


def abandon(task: asyncio.Future[Any]) -> None:
    """Give up on a task that ignores cancellation: it stays pending and referenced."""
    _abandoned.append(task)


def abandoned() -> int:
    """How many tasks this process has given up on (see :func:`abandon`)."""
    return len(_abandoned)


def close_loop(loop: asyncio.AbstractEventLoop) -> None:
    """Cancel the tasks still on ``loop`` (not running), give up on those still there after
    :data:`CANCEL_GRACE_S`, close its async generators, unset it as the current loop and
    close it."""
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


def _hush(previous: Any, loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
    """An exception handler that drops the "destroyed but pending" report of an abandoned
    task (the run recorded it already) and passes on every other."""
    if id(context.get("task")) not in _hushed or "pending" not in context.get("message", ""):
        (previous or type(loop).default_exception_handler)(loop, context)


@atexit.register
def _close_abandoned() -> None:
    # Closed while the interpreter is whole: at its shutdown their cleanup code would run
    # with the modules' globals gone.
    while _abandoned:
        task = _abandoned.pop()
        _hushed.add(id(task))
        loop, coro = task.get_loop(), task.get_coro() if isinstance(task, asyncio.Task) else None
        if getattr(previous := loop.get_exception_handler(), "func", None) is not _hush:
            loop.set_exception_handler(functools.partial(_hush, previous))
        if coro is not None:
            with contextlib.suppress(BaseException):
                coro.close()
        del task
