"""A run on /clock: what the sensors' reader takes in one round reaches the loop as one; a
namespace's own clock."""

from __future__ import annotations

import asyncio
import threading
from typing import Any

from ros2_peer import Peer, robot

from subsume.backends.ros2.backend import Ros2Backend
from subsume.backends.ros2.clock import RosTimeLoop
from subsume.backends.ros2.node import NodeThread, qos
from subsume.backends.ros2.topics import robot_topics
from subsume.core.observer import Observer
from subsume.core.session import Session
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


class _StartTime(Observer):
    def __init__(self) -> None:
        self.at: float | None = None

    def start(self, run: Any) -> None:
        self.at = run.time()


def test_a_robot_on_its_namespaces_clock_never_follows_another_simulators() -> None:
    # Two simulators in one ROS graph: /clock is one topic for all. With clock_topic
    # "clock", each pair's time is its namespace's own (ros2-sim publishes it there too).
    from rosgraph_msgs.msg import Clock

    sensors = {"range": {"kind": "rangefinder", "count": 2}}
    config = robot("ownclock", sensors, use_sim_time=True, clock_topic="clock")
    clocks = NodeThread("clocks", "/ownclock")
    own = clocks.node.create_publisher(Clock, "clock", qos("sensor"))
    foreign = clocks.node.create_publisher(Clock, "/clock", qos("sensor"))
    stop = threading.Event()

    def tick() -> None:
        t, msg = 0.0, Clock()
        while not stop.wait(0.01):
            t += 0.01
            for pub, now in ((own, t), (foreign, 1000.0 + t)):
                msg.clock.sec, msg.clock.nanosec = int(now), round((now - int(now)) * 1e9)
                pub.publish(msg)

    clocks.start()
    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    started = _StartTime()
    try:
        with Peer(config, {"range": (0.5, 0.5)}, settings=config.backend):  # type: ignore[arg-type]
            result = Session(config, backend="ros2", duration_s=1.0, observers=[started]).run_sync()
    finally:
        stop.set()
        ticker.join(timeout=5)
        clocks.close()
    assert started.at is not None and started.at < 100.0  # its own clock, not the other's
    assert result.sim_time_s > 0.99 and result.wall_time_s > 0.5  # its clock: real time
