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

>>> dog = Watchdog(hang_after_s=1.0)
>>> dog.beats += 1  # what the control loop does once per iteration
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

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


class BehaviourHang(SubsumeError):
    """Raised inside a behaviour that held the event loop for too long without awaiting.

    The message names the threshold, not the measured stall, so that a trace of a run
    with a hang does not depend on how busy the machine was.
    """

    def __init__(self, behaviour: str, hang_after_s: float, stalled_s: float) -> None:
        self.behaviour = behaviour
        self.hang_after_s = hang_after_s
        #: How long the loop had been held when the watchdog fired, wall-clock seconds.
        self.stalled_s = stalled_s
        super().__init__(f"hung: no await for {hang_after_s:g} s")


def default_hang_after_s(rate_hz: float, late_after_periods: float, *, virtual: bool) -> float:
    """How long the loop may go without a control iteration before it counts as hung."""
    if virtual:
        return VIRTUAL_TIME_HANG_AFTER_S
    return max(REAL_TIME_HANG_PERIODS, 2.0 * late_after_periods) / rate_hz


def _supported() -> bool:
    return hasattr(signal, "pthread_kill") and hasattr(signal, "SIGUSR1")


def _idle(frame: FrameType | None) -> bool:
    """True when the interrupted code is the loop waiting on its selector: nothing is hung."""
    return frame is not None and frame.f_code.co_filename.endswith("selectors.py")


@dataclass
class Watchdog:
    """Fails a behaviour that holds the event loop for ``hang_after_s`` of wall time.

    :meth:`start` on the main thread, with the loop the behaviours run on; :meth:`stop`
    when the run ends (it restores the previous ``SIGUSR1`` handler). Elsewhere (another
    thread, a platform without ``pthread_kill``) both are no-ops.
    """

    #: Wall-clock seconds without a heartbeat after which the loop counts as hung.
    hang_after_s: float = VIRTUAL_TIME_HANG_AFTER_S
    #: Called on the loop, soon after a stall that was not inside a behaviour, with the
    #: name of the task that held the loop (None: a plain callback) and the stall in seconds.
    on_stall: StallHandler | None = None
    #: The heartbeat: the control loop adds 1 per iteration.
    beats: int = field(default=0, init=False)
    _loop: asyncio.AbstractEventLoop | None = field(default=None, init=False, repr=False)
    _thread: threading.Thread | None = field(default=None, init=False, repr=False)
    _halt: threading.Event = field(default_factory=threading.Event, init=False, repr=False)
    _previous: Any = field(default=None, init=False, repr=False)
    _suspect: int = field(default=-1, init=False, repr=False)
    _stalled_s: float = field(default=0.0, init=False, repr=False)

    @property
    def armed(self) -> bool:
        """True between a :meth:`start` that installed the watchdog and :meth:`stop`."""
        return self._thread is not None

    def start(self, loop: asyncio.AbstractEventLoop) -> bool:
        """Arm the watchdog for ``loop``; returns False where it cannot run (and does nothing)."""
        if self.armed:
            raise RuntimeError("the watchdog is already running")
        if not _supported() or threading.current_thread() is not threading.main_thread():
            return False
        if not self.hang_after_s > 0:
            raise ValueError(f"hang_after_s must be > 0, not {self.hang_after_s}")
        self._loop = loop
        self._suspect = -1
        self._halt.clear()
        self._previous = signal.signal(signal.SIGUSR1, self._interrupted)
        self._thread = threading.Thread(
            target=self._watch,
            args=(threading.main_thread().ident,),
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
        # Join before restoring: a SIGUSR1 the thread already sent is then delivered to our
        # handler, never to the default action (which would end the process).
        thread.join()
        # None: the previous handler was not installed from Python (faulthandler's, say),
        # and cannot be put back from Python either.
        previous = signal.SIG_DFL if self._previous is None else self._previous
        signal.signal(signal.SIGUSR1, previous)
        self._previous = None
        self._loop = None

    def __enter__(self) -> Watchdog:
        self.start(asyncio.get_running_loop())
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _watch(self, main_ident: int | None) -> None:
        hang = self.hang_after_s
        poll = min(max(hang / 10.0, 0.005), 0.1)
        seen = self.beats
        since = time.monotonic()
        while not self._halt.wait(poll):
            beats = self.beats
            now = time.monotonic()
            if beats != seen:
                seen, since = beats, now
                continue
            if now - since >= hang and main_ident is not None:
                self._stalled_s = now - since
                self._suspect = beats
                # Re-armed: if the loop is still stuck (the behaviour swallowed the
                # exception, or it is not a behaviour), say so again after another period.
                since = now
                with contextlib.suppress(OSError):  # the process is exiting
                    signal.pthread_kill(main_ident, signal.SIGUSR1)

    def _interrupted(self, signum: int, frame: FrameType | None) -> None:
        loop = self._loop
        if loop is None or self._suspect < 0 or self.beats != self._suspect:
            return  # the loop moved on after the thread fired (or we are stopping)
        self._suspect = -1
        task = asyncio.current_task(loop)
        name = task.get_name() if task is not None else None
        if name is not None and name.startswith(BEHAVIOUR_TASK_PREFIX):
            raise BehaviourHang(
                name.removeprefix(BEHAVIOUR_TASK_PREFIX), self.hang_after_s, self._stalled_s
            )
        if (task is None and _idle(frame)) or self.on_stall is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop is closed
            loop.call_soon(self.on_stall, name, self._stalled_s)
