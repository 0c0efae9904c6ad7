"""An event loop on ROS time: with ``use_sim_time`` a run's clock is the latest ``/clock``.

Behaviours sleep with ``asyncio.sleep`` and the control loop runs at its rate, all in the
loop's time; on this loop that time is what the simulator publishes on ``/clock``, so a
simulator that runs five times faster than real time runs the robot five times faster too,
and one that pauses pauses it. The backend moves it (:meth:`RosTimeLoop.move_to`, on the
loop's thread) to the latest ``/clock`` together with the readings that came with it; from
another thread :meth:`RosTimeLoop.advance` moves it and wakes the loop, which then runs
whatever came due. Time never goes back.

>>> loop = RosTimeLoop()
>>> loop.advance(2.5); loop.time()
2.5
>>> loop.close()
"""

from __future__ import annotations

import asyncio
import contextlib

__all__ = ["RosTimeLoop"]


def _nothing() -> None:
    pass


class RosTimeLoop(asyncio.SelectorEventLoop):
    """An ordinary selector loop whose ``time()`` is set from outside (thread-safe)."""

    def __init__(self) -> None:
        super().__init__()
        self._ros_now = 0.0

    def time(self) -> float:
        return self._ros_now

    def move_to(self, now: float) -> None:
        """Move the clock to ``now`` (seconds), on the loop's own thread: no wake-up needed."""
        if now > self._ros_now:
            self._ros_now = now

    def advance(self, now: float) -> None:
        """Move the clock to ``now`` (seconds) and wake the loop; from any thread."""
        if now > self._ros_now:
            # One float store is atomic under the interpreter lock; the wake-up makes the
            # loop look at its timers again (it may be waiting in select for a long delay).
            self._ros_now = now
            with contextlib.suppress(RuntimeError):  # closed: the run is over
                self.call_soon_threadsafe(_nothing)
