"""The simulator as a ROS 2 robot (``subsume ros2-sim ROBOT``).

It runs the pymunk world of :mod:`subsume.backends.sim` for a robot file, publishes every
sensor on the robot's topics (the mapping of :mod:`~subsume.backends.ros2.mapping`, stamped
with the simulator's time), drives from the command topic and publishes its time on
``/clock``. It runs on virtual time paced to the wall clock: ``speed=1`` in real time, ``5``
five times faster (a robot node with ``use_sim_time`` then runs five times faster too).
Like a base controller it stops the wheels when no command came for ``motor_timeout_s``.

What happens in the world (a bulb reached, a bucket touched) is printed on stdout as one JSON
object a line, after a first ``{"kind": "ready", ...}`` line.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import signal
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TextIO

from subsume.backends.ros2.mapping import message_class, powers_from_twist
from subsume.backends.ros2.node import NodeThread, qos
from subsume.core.signals import Signal, SignalBus

if TYPE_CHECKING:
    from subsume.backends.ros2.config import Ros2BackendConfig
    from subsume.backends.ros2.topics import RobotTopics, SensorTopic
    from subsume.core.backend import SteppedBackend
    from subsume.schema.robot import RobotConfig

__all__ = ["SimulatedRobot", "sensor_messages"]

#: Seconds of simulated time between two /clock messages: the robot's timers land on this grid.
CLOCK_EVERY_S = 0.01


def _stamp(msg: Any, t: float) -> None:
    sec = math.floor(t)
    msg.sec, msg.nanosec = int(sec), min(round((t - sec) * 1e9), 999_999_999)


def sensor_messages(sensor: SensorTopic, value: Any, t: float) -> list[Any]:
    """One reading of ``sensor`` as the messages that carry it, stamped ``t`` seconds: one
    per element (frame ``NAME_i``, the last element last) or one for the whole reading."""
    mapping = sensor.mapping
    cls = message_class(mapping.message)
    fill, cfg = mapping.fill, sensor.cfg
    if mapping.per_element:
        out = []
        for i, element in enumerate(value):
            msg = cls()
            fill(msg, element, cfg)
            _stamp(msg.header.stamp, t)
            msg.header.frame_id = f"{sensor.name}_{i}"
            out.append(msg)
        return out
    msg = cls()
    fill(msg, value, cfg)
    if hasattr(msg, "header"):
        _stamp(msg.header.stamp, t)
        msg.header.frame_id = sensor.name
    return [msg]


class SimulatedRobot:
    """A simulated robot on ROS 2: sensors out, commands in, ``/clock`` out."""

    def __init__(
        self,
        robot: RobotConfig,
        topics: RobotTopics,
        world: SteppedBackend,
        *,
        speed: float = 1.0,
        motor_timeout_s: float = 0.5,
        out: TextIO | None = None,
    ) -> None:
        self.robot = robot
        self.topics = topics
        self.world = world
        self.speed = speed
        self.motor_timeout_s = motor_timeout_s
        self.out = out if out is not None else sys.stdout
        self.commands = 0
        self._last_command = -math.inf
        self._stop: asyncio.Event | None = None

    def request_stop(self) -> None:
        if self._stop is not None:
            self._stop.set()

    def run_sync(self, duration_s: float | None = None) -> int:
        """Run on a virtual-time loop paced at ``speed`` until ``duration_s`` or a signal."""
        from subsume.core.clock import new_loop

        loop = new_loop(virtual=True, pace=self.speed)
        asyncio.set_event_loop(loop)
        try:
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
                with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                    loop.add_signal_handler(sig, self.request_stop)
            loop.run_until_complete(self.run(duration_s))
        finally:
            asyncio.set_event_loop(None)
            loop.close()
        return 0

    async def run(self, duration_s: float | None = None) -> None:
        from subsume.core.clock import clock_of

        loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        bus = SignalBus()
        for name, cfg in self.robot.sensors.items():
            bus.add(Signal(name, cfg.initial_value(), period_s=1.0 / cfg.rate_hz))
        bus.bind(loop)
        world = self.world
        world.attach(bus)
        clock = clock_of(loop)
        clock.set_stepper(world)
        settings = self.topics.settings
        nt = NodeThread("simulated_robot", self.topics.namespace)
        tasks: list[asyncio.Task[None]] = []
        try:
            await world.open()
            node = nt.node
            for sensor in self.topics.sensors:
                pub = node.create_publisher(
                    message_class(sensor.mapping.message), sensor.topic, qos("sensor")
                )
                tasks.append(loop.create_task(self._publish_sensor(sensor, bus[sensor.name], pub)))
            from rosgraph_msgs.msg import Clock

            clock_pub = node.create_publisher(Clock, settings.clock_topic, qos("sensor"))
            self._subscribe_commands(node, loop, settings)
            nt.start()
            self._print({"kind": "ready", "namespace": self.topics.namespace, "speed": self.speed})
            tasks.append(loop.create_task(self._tick(clock_pub)))
            waiter = loop.create_task(self._stop.wait())
            await asyncio.wait([waiter], timeout=duration_s)
            waiter.cancel()
        finally:
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            with contextlib.suppress(Exception):
                world.set_motors(0.0, 0.0)
                await world.close()
            clock.set_stepper(None)
            nt.close()
            self._print({"kind": "end", "time_s": round(loop.time(), 4), "commands": self.commands})

    async def _publish_sensor(self, sensor: SensorTopic, sig: Signal[Any], pub: Any) -> None:
        loop = asyncio.get_running_loop()
        publish = pub.publish
        while True:
            value = await sig.next()
            for msg in sensor_messages(sensor, value, loop.time()):
                publish(msg)

    def _subscribe_commands(
        self, node: Any, loop: asyncio.AbstractEventLoop, settings: Ros2BackendConfig
    ) -> None:
        body = self.robot.body
        base, top = body.wheel_base_m, body.max_speed_m_s
        call = loop.call_soon_threadsafe

        def drive(left: float, right: float) -> None:
            self.commands += 1
            self._last_command = loop.time()
            self.world.set_motors(left, right)

        def on_twist(msg: Any) -> None:
            twist = getattr(msg, "twist", msg)
            powers = powers_from_twist(
                twist.linear.x, twist.angular.z, wheel_base_m=base, max_speed_m_s=top
            )
            with contextlib.suppress(RuntimeError):
                call(drive, *powers)

        if settings.command == "wheels":
            from std_msgs.msg import Float64

            wheels = [0.0, 0.0]

            def on_wheel(index: int) -> Callable[[Any], None]:
                def on_msg(msg: Any) -> None:
                    wheels[index] = max(-1.0, min(1.0, float(msg.data)))
                    with contextlib.suppress(RuntimeError):
                        call(drive, wheels[0], wheels[1])

                return on_msg

            for index, topic in enumerate(settings.wheel_topics):
                node.create_subscription(Float64, topic, on_wheel(index), qos("command"))
        else:
            from geometry_msgs.msg import Twist, TwistStamped

            cls = TwistStamped if settings.command == "twist_stamped" else Twist
            node.create_subscription(cls, settings.command_topic, on_twist, qos("command"))

    async def _tick(self, clock_pub: Any) -> None:
        from rosgraph_msgs.msg import Clock

        loop = asyncio.get_running_loop()
        msg = Clock()
        while True:
            now = loop.time()
            _stamp(msg.clock, now)
            clock_pub.publish(msg)
            if now - self._last_command > self.motor_timeout_s and self.world.last_motors != (
                0.0,
                0.0,
            ):
                self.world.set_motors(0.0, 0.0)  # the robot went quiet: stop, as a base would
            for event in self.world.drain_events():
                self._print({"time_s": round(event.time_s, 4), "kind": event.kind, **event.data})
            await asyncio.sleep(CLOCK_EVERY_S)

    def _print(self, data: dict[str, Any]) -> None:
        print(json.dumps(data, default=str), file=self.out, flush=True)
