"""The watchdog: notices a behaviour that computes without ever awaiting, and fails it.

Behaviours are coroutines on one event loop. One that loops without an ``await`` holds the
loop: no other behaviour runs, no control iteration happens, and the motors keep the last
powers sent. The runtime bumps :attr:`Watchdog.beats` once per control iteration (an int
increment, nothing more). A daemon thread looks at it a few times per ``hang_after_s``; when
it has not moved for ``hang_after_s`` seconds of *wall* time, the thread interrupts the main
thread with ``SIGUSR1``. Python runs the handler between two bytecodes of whatever holds the
loop. When that is a behaviour's task (named ``behaviour:<name>`` by the runtime), the
handler raises :class:`BehaviourHang` right there, so the behaviour fails as if it had
raised and the others go on. Anything else that stalls the loop (the stepper, a hook) cannot
be blamed on a behaviour: it is reported through ``on_stall`` and left alone.

In virtual time a behaviour can also stop the run while it awaits: ``while True:
propose(...); await asyncio.sleep(0)`` is always ready, so the loop never falls quiet and
virtual time never reaches the next control iteration. The watchdog tells the two apart by
the clock's :attr:`~subsume.core.clock.Clock.turns` (the loop went round in the second half of
the stall: the behaviour awaits) and says which happened. On the wall clock the same loop
is only wasteful: time passes and the run goes on.

Signals reach only the main thread. A loop on another thread (a Dask worker runs episodes
on one) gets the exception through ``PyThreadState_SetAsyncExc`` instead, which CPython
delivers between two bytecodes of that thread, as it runs a signal handler. The watchdog
thread sends it only after it saw that the loop's current task is the behaviour's, under a
lock :meth:`Watchdog.stop` takes too, and takes it back if the loop moved on meanwhile; one
still pending when the watchdog stops is cleared, so it never lands in code after the run.

>>> dog = Watchdog(hang_after_s=1.0)
>>> dog.beats += 1  # what the control loop does once per iteration
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import FrameType
from typing import Any, Literal

from subsume.core.clock import clock_of
from subsume.errors import SubsumeError

__all__ = [
    "BEHAVIOUR_TASK_PREFIX",
    "REAL_TIME_HANG_PERIODS",
    "VIRTUAL_TIME_HANG_AFTER_S",
    "BehaviourHang",
    "Watchdog",
    "default_hang_after_s",
]

#: The runtime names each behaviour's task ``behaviour:<name>``; the watchdog relies on it.
BEHAVIOUR_TASK_PREFIX = "behaviour:"
#: In virtual time a control iteration takes microseconds of wall time, so a loop that has
#: not iterated for a whole second is stuck.
VIRTUAL_TIME_HANG_AFTER_S = 1.0
#: In real time: the loop counts as hung after this many control periods without an
#: iteration (or twice ``late_after_periods``, if that is more), so that a late iteration
#: is reported before a hang is.
REAL_TIME_HANG_PERIODS = 10.0

StallHandler = Callable[[str | None, float], None]
BusyHandler = Callable[["asyncio.Task[Any]", "BehaviourHang"], None]


class BehaviourHang(SubsumeError):
    """Raised inside a behaviour that held the event loop for too long without awaiting.

    The message names the threshold, not the measured stall, so that a trace of a run
    with a hang does not depend on how busy the machine was.
    """

    def __init__(
        self, behaviour: str, hang_after_s: float, stalled_s: float, *, busy: bool = False
    ) -> None:
        self.behaviour = behaviour
        self.hang_after_s = hang_after_s
        #: How long the loop had been held when the watchdog fired, wall-clock seconds.
        self.stalled_s = stalled_s
        #: True: the behaviour awaited, but only what was ready at once, so virtual time
        #: stood still (False: it never awaited at all).
        self.busy = busy
        if busy:
            message = (
                f"never let virtual time advance for {hang_after_s:g} s: each await was"
                " ready at once (asyncio.sleep(0) in a loop?); await a reading or"
                " asyncio.sleep(period) instead"
            )
        else:
            message = f"hung: no await for {hang_after_s:g} s"
        super().__init__(message)


def default_hang_after_s(rate_hz: float, late_after_periods: float, *, virtual: bool) -> float:
    """How long the loop may go without a control iteration before it counts as hung."""
    if virtual:
        return VIRTUAL_TIME_HANG_AFTER_S
    return max(REAL_TIME_HANG_PERIODS, 2.0 * late_after_periods) / rate_hz


def _supported() -> bool:
    return hasattr(signal, "pthread_kill") and hasattr(signal, "SIGUSR1")


def _async_exc_supported() -> bool:
    try:
        import ctypes
    except ImportError:  # pragma: no cover - an interpreter without ctypes
        return False
    return hasattr(getattr(ctypes, "pythonapi", None), "PyThreadState_SetAsyncExc")


def _set_async_exc(ident: int, exc_type: type[BaseException] | None) -> None:
    """Raise ``exc_type`` in thread ``ident`` at its next bytecode (None: clear a pending one)."""
    import ctypes

    exc = ctypes.py_object(exc_type) if exc_type is not None else ctypes.c_void_p(None)
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(ident), exc)


class _Flush(BaseException):
    """Raised by :func:`_flush_async_exc` in its own thread, and caught there at once."""


def _flush_async_exc() -> None:
    """Replace an exception pending for this thread by one caught here at once.

    CPython 3.11 keeps one "asynchronous exception pending" flag per interpreter, set by
    every ``PyThreadState_SetAsyncExc`` (clearing with NULL too) and cleared only when an
    exception is delivered. Left set, every thread takes the slow path of the eval loop at
    every call and loop: a test run after an off-main-thread run became 100x slower.
    """
    try:
        _set_async_exc(threading.get_ident(), _Flush)
        for _ in range(1000):  # delivered at the first backward jump
            pass
    except _Flush:
        return


def _ready_at_once(task: asyncio.Task[Any]) -> bool:
    """True when ``task`` is suspended at a bare ``yield`` (``asyncio.sleep(0)`` ends in
    one): asyncio then runs it again at once, without waiting for anything.

    A task waiting for a future ends its chain of awaits in the future's iterator instead.
    """
    if task.done():
        return False
    obj: Any = task.get_coro()
    for _ in range(1000):  # a chain of awaits is never this deep; a cycle would be
        inner = getattr(obj, "cr_await", None)
        if inner is None:
            inner = getattr(obj, "gi_yieldfrom", None)
        if inner is None:
            break
        obj = inner
    return inspect.isgenerator(obj) and inspect.getgeneratorstate(obj) == inspect.GEN_SUSPENDED


def _idle(frame: FrameType | None) -> bool:
    """True when the interrupted code is the loop waiting on its selector: nothing is hung."""
    return frame is not None and frame.f_code.co_filename.endswith("selectors.py")


class StallTimer:
    """When the watchdog thread fires, from what it reads at each wake-up (every
    :attr:`poll_s`): kept apart from the thread, so that its timing can be checked on
    times a test makes up."""

    def __init__(self, hang_s: float, counted: bool, beats: int, now: float, turns: int) -> None:
        self.hang_s = hang_s
        self.poll_s = min(max(hang_s / 10.0, 0.005), 0.1)  # ten looks per threshold
        #: The loop's turns are counted (virtual time): a stall in which the loop kept
        #: turning is a busy behaviour, not a hung one.
        self.counted = counted
        #: How long the loop had been held at the last verdict, seconds.
        self.stalled_s = 0.0
        self._seen, self._since = beats, now
        #: The loop's turns at the previous wake-up. A thread that wakes late (the loop's
        #: thread kept the interpreter lock: seen for a second on a quiet machine) would
        #: sample the halfway mark and fire in one wake-up, and see the loop standing
        #: still; it counts from its previous wake-up instead.
        self._previous = turns
        self._arm(now)

    def _arm(self, now: float) -> None:
        self._fire_at, self._sample_at = now + self.hang_s, now + self.hang_s / 2
        #: The loop's turns when the stall was half over (None: not yet, or not counted).
        self._halfway: int | None = None

    def step(self, now: float, beats: int, turns: int) -> Literal["hung", "busy"] | None:
        """ "hung": no beat for the threshold; "busy": the same, but the loop kept turning
        in the stall's second half; None: neither (yet)."""
        late = now >= self._fire_at
        if beats != self._seen:
            self._seen, self._since, self._previous = beats, now, turns
            self._arm(now)
            return None
        if self.counted and self._halfway is None and now >= self._sample_at:
            self._halfway = self._previous if late else turns
        self._previous = turns
        if not late:
            return None
        # Re-armed: if the loop is still stuck (the behaviour swallowed the exception, or
        # it is not a behaviour), say so again after another period.
        turned = self._halfway is not None and turns != self._halfway
        self._arm(now)
        self.stalled_s = now - self._since
        return "busy" if turned else "hung"


@dataclass
class Watchdog:
    """Fails a behaviour that holds the event loop for ``hang_after_s`` of wall time.

    :meth:`start` on the thread of the loop the behaviours run on; :meth:`stop` when the
    run ends, on that thread (on the main thread it restores the previous ``SIGUSR1``
    handler). Where it cannot interrupt that thread (no ``pthread_kill`` on the main
    thread, no ctypes off it) both are no-ops.
    """

    #: Wall-clock seconds without a heartbeat after which the loop counts as hung.
    hang_after_s: float = VIRTUAL_TIME_HANG_AFTER_S
    #: Called on the loop, soon after a stall that was not inside a behaviour, with the
    #: name of the task that held the loop (None: a plain callback) and the stall in seconds.
    on_stall: StallHandler | None = None
    #: Called on the loop with a behaviour's task that keeps virtual time from advancing
    #: (see the module docstring) and the error to fail it with; None: the task is
    #: cancelled with that error as the message.
    on_busy: BusyHandler | None = None
    #: The heartbeat: the control loop adds 1 per iteration.
    beats: int = field(default=0, init=False)
    _loop: asyncio.AbstractEventLoop | None = field(default=None, init=False, repr=False)
    _thread: threading.Thread | None = field(default=None, init=False, repr=False)
    _halt: threading.Event = field(default_factory=threading.Event, init=False, repr=False)
    _previous: Any = field(default=None, init=False, repr=False)
    _suspect: int = field(default=-1, init=False, repr=False)
    _stalled_s: float = field(default=0.0, init=False, repr=False)
    #: Off the main thread: the loop's thread, and the exception type raised in it.
    _async_ident: int | None = field(default=None, init=False, repr=False)
    _async_hang: type[BehaviourHang] | None = field(default=None, init=False, repr=False)
    _hang_args: tuple[str, float, float] = field(default=("", 0.0, 0.0), init=False, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, init=False, repr=False)

    @property
    def armed(self) -> bool:
        """True between a :meth:`start` that installed the watchdog and :meth:`stop`."""
        return self._thread is not None

    def start(self, loop: asyncio.AbstractEventLoop) -> bool:
        """Arm the watchdog for ``loop``; returns False where it cannot run (and does nothing)."""
        if self.armed:
            raise RuntimeError("the watchdog is already running")
        on_main = threading.current_thread() is threading.main_thread()
        if not (_supported() if on_main else _async_exc_supported()):
            return False
        if not self.hang_after_s > 0:
            raise ValueError(f"hang_after_s must be > 0, not {self.hang_after_s}")
        self._loop = loop
        self._suspect = -1
        self._halt.clear()
        if on_main:
            self._async_ident = None
            self._previous = signal.signal(signal.SIGUSR1, self._interrupted)
        else:
            self._async_ident = threading.get_ident()
            self._async_hang = self._hang_type()
        self._thread = threading.Thread(
            target=self._watch,
            args=(threading.get_ident(), loop),
            name="subsume-watchdog",
            daemon=True,
        )
        self._thread.start()
        return True

    def stop(self) -> None:
        """Disarm: end the thread, then put the previous ``SIGUSR1`` handler back."""
        thread, self._thread = self._thread, None
        if thread is None:
            return
        self._suspect = -1
        self._halt.set()
        if self._async_ident is not None:
            self._stop_off_main(thread, self._async_ident)
            return
        # Join before restoring: a SIGUSR1 the thread already sent is then delivered to our
        # handler, never to the default action (which would end the process).
        thread.join()
        # None: the previous handler was not installed from Python (faulthandler's, say),
        # and cannot be put back from Python either.
        previous = signal.SIG_DFL if self._previous is None else self._previous
        signal.signal(signal.SIGUSR1, previous)
        self._previous = None
        self._loop = None

    def _stop_off_main(self, thread: threading.Thread, ident: int) -> None:
        hang = self._async_hang
        assert hang is not None
        try:
            try:
                # Once the lock is ours the watchdog thread sends nothing more.
                with self._lock:
                    self._loop = None
                    # One sent that has not landed yet must not land in code after the run.
                    if ident != threading.get_ident():
                        _set_async_exc(ident, None)
                    _flush_async_exc()
                thread.join()
            except hang:  # landed here, as the run ended: the behaviour is gone already
                pass
        finally:
            self._async_ident = None

    def __enter__(self) -> Watchdog:
        self.start(asyncio.get_running_loop())
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _hang_type(self) -> type[BehaviourHang]:
        """The :class:`BehaviourHang` raised off the main thread: an asynchronous exception is
        raised by its class, so it takes what it says from this watchdog."""
        dog = self

        class _Hang(BehaviourHang):
            def __init__(self) -> None:
                super().__init__(*dog._hang_args)

        _Hang.__name__ = _Hang.__qualname__ = "BehaviourHang"
        return _Hang

    def _raise_off_main(self, ident: int) -> None:
        """From the watchdog thread: fail the behaviour that holds a loop off the main thread."""
        with self._lock:
            loop, hang, suspect = self._loop, self._async_hang, self._suspect
            if loop is None or hang is None or self.beats != suspect:
                return  # stopping, or the loop moved on
            self._suspect = -1
            task = asyncio.current_task(loop)
            name = task.get_name() if task is not None else None
            if name is None or not name.startswith(BEHAVIOUR_TASK_PREFIX):
                if name is not None and self.on_stall is not None:
                    with contextlib.suppress(RuntimeError):  # the loop is closed
                        loop.call_soon_threadsafe(self.on_stall, name, self._stalled_s)
                return
            self._hang_args = (
                name.removeprefix(BEHAVIOUR_TASK_PREFIX),
                self.hang_after_s,
                self._stalled_s,
            )
            _set_async_exc(ident, hang)
            # Had the loop moved on between the look and the send (this thread lost the
            # interpreter lock in between), take it back: it must not land in other code
            # (stop() then clears the flag that leaves set: see _flush_async_exc).
            if self.beats != suspect or asyncio.current_task(loop) is not task:
                _set_async_exc(ident, None)

    def _watch(self, loop_ident: int, loop: asyncio.AbstractEventLoop) -> None:
        clock = clock_of(loop)
        counted = clock.turns is not None  # (in virtual time)
        timer = StallTimer(
            self.hang_after_s, counted, self.beats, time.monotonic(), clock.turns or 0
        )
        while not self._halt.wait(timer.poll_s):
            beats = self.beats
            verdict = timer.step(time.monotonic(), beats, clock.turns or 0)
            if verdict is None:
                continue
            if verdict == "busy":
                # The loop turns, so a signal would land in its selector, not in the task
                # that keeps it busy: look for that task from the loop itself.
                with contextlib.suppress(RuntimeError):  # the loop is closed
                    loop.call_soon_threadsafe(self._blame_busy, beats, timer.stalled_s)
                continue
            self._stalled_s = timer.stalled_s
            self._suspect = beats
            if self._async_ident is not None:
                self._raise_off_main(loop_ident)
                continue
            with contextlib.suppress(OSError):  # the process is exiting
                signal.pthread_kill(loop_ident, signal.SIGUSR1)

    def _blame_busy(self, beats: int, stalled_s: float) -> None:
        """On the loop: fail each behaviour task that keeps virtual time from moving."""
        loop = self._loop
        if loop is None or beats != self.beats:
            return  # the control loop moved on meanwhile
        busy = sorted(
            (
                t
                for t in asyncio.all_tasks(loop)
                if t.get_name().startswith(BEHAVIOUR_TASK_PREFIX) and _ready_at_once(t)
            ),
            key=asyncio.Task.get_name,
        )
        for task in busy:
            name = task.get_name().removeprefix(BEHAVIOUR_TASK_PREFIX)
            hang = BehaviourHang(name, self.hang_after_s, stalled_s, busy=True)
            if self.on_busy is None:
                task.cancel(str(hang))
            else:
                self.on_busy(task, hang)
        if not busy and self.on_stall is not None:
            self.on_stall(None, stalled_s)

    def _interrupted(self, signum: int, frame: FrameType | None) -> None:
        loop = self._loop
        if loop is None or self._suspect < 0 or self.beats != self._suspect:
            return  # the loop moved on after the thread fired (or we are stopping)
        self._suspect = -1
        task = asyncio.current_task(loop)
        name = task.get_name() if task is not None else None
        if name is not None and name.startswith(BEHAVIOUR_TASK_PREFIX):
            raise BehaviourHang(
                name.removeprefix(BEHAVIOUR_TASK_PREFIX),
                self.hang_after_s,
                self._stalled_s,
            )
        if (task is None and _idle(frame)) or self.on_stall is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop is closed
            loop.call_soon(self.on_stall, name, self._stalled_s)
