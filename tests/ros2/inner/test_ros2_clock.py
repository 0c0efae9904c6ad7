"""A run on /clock: what the sensors' reader takes in one round reaches the loop as one."""

from __future__ import annotations

import asyncio
import threading
from typing import Any

from ros2_peer import robot

from subsume.backends.ros2.backend import Ros2Backend
from subsume.backends.ros2.clock import RosTimeLoop
from subsume.backends.ros2.topics import robot_topics
from subsume.core.signals import Signal
from subsume.schema.backend import RunContext


def test_readings_taken_with_a_clock_jump_are_stamped_with_the_clock_they_came_with() -> None:
    # A simulator catching up on a loaded machine sends 0.2 s of its time at once, more than
    # the sensor's staleness limit (0.15 s). Handed over one by one, the clock moved on the
    # reader's thread while the readings still waited for the loop: stale, the robot stopped.
    config = robot("burstbot", {"range": {"kind": "rangefinder", "count": 2}}, use_sim_time=True)
    backend = Ros2Backend(
        config, config.backend, robot_topics(config, config.backend, RunContext())
    )  # type: ignore[arg-type]
    loop = RosTimeLoop()
    signal: Signal[Any] = Signal("range", (0.0, 0.0), period_s=0.05)
    signal.bind(loop)
    pending: list[Any] = []
    clock: list[float] = []
    first = threading.Event()
    round_done = backend._hand_over(loop, pending, clock, threading.Event())
    seen: list[tuple[float, bool]] = []

    def reader() -> None:  # what the reader thread does in one round of its wait
        clock[:] = [1.2]
        pending.extend([(signal.publish, (0.5, 0.5), first), (signal.publish, (0.4, 0.4), first)])
        round_done()

    async def run() -> None:
        loop.move_to(1.0)
        signal.publish((0.6, 0.6), 1.0)
        thread = threading.Thread(target=reader)
        thread.start()
        await asyncio.sleep(0.2)  # on /clock: until the round's 1.2 s has come
        thread.join()
        seen.append((signal.stamp, signal.is_stale(loop.time())))

    try:
        loop.run_until_complete(run())
    finally:
        loop.close()
    assert seen == [(1.2, False)]
    assert signal.value == (0.4, 0.4) and backend.messages == 2
    assert first.is_set()  # what waits for the first reading hears of it once it is on the loop
