"""The ROS 2 backend: a robot's sensors from ROS 2 topics, its motor commands to one.

Each sensor is subscribed to with the sensor-data QoS (best effort, the latest few) and its
messages become the sensor's signal, stamped with the run's clock on arrival; commands are
published reliably at every control iteration. Safety, as on the serial link:

* a sensor silent for longer than its staleness limit (``stale_after_periods`` of its
  period) stops the robot: every command is a zero command until it speaks again, and the
  run's events say ``stale`` (and ``fresh`` when it is back);
* on every way out (the end of the run, Ctrl-C, SIGTERM, an error) :meth:`close` publishes a
  zero command and waits, up to half a second, for the subscribers to acknowledge it before
  the node goes down.

With ``use_sim_time`` the run's loop is a :class:`~subsume.backends.ros2.clock.RosTimeLoop`
on ``/clock``. What subsume tells ROS (the winner, ``/diagnostics``) is the observer of
:mod:`subsume.backends.ros2.report`, which this backend gives its session.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

from subsume.backends.base import Backend, BackendEvent
from subsume.backends.ros2.mapping import message_class, twist_from_powers
from subsume.backends.ros2.node import NodeThread, qos
from subsume.errors import BackendError

if TYPE_CHECKING:
    from subsume.backends.ros2.config import Ros2BackendConfig
    from subsume.backends.ros2.topics import RobotTopics, SensorTopic
    from subsume.core.observer import Observer
    from subsume.core.signals import Signal, SignalBus
    from subsume.schema.robot import RobotConfig

__all__ = ["READINGS_KEPT", "Ros2Backend", "sensor_qos"]

log = logging.getLogger("subsume.ros2")

#: How long close() waits for the zero command to be acknowledged, wall seconds.
ACK_WAIT_S = 0.5
#: Readings a sensor's subscription keeps while the reader is late. The sensor-data profile
#: keeps 5 messages, and a 4-element light sensor sends 4 a reading: a reader late by two
#: readings (25 ms at ros2-sim --speed 3) lost whole readings and closed others with stale
#: elements. robot4 against ros2-sim --speed 3 on a loaded machine (load average 11), 100 s
#: of its time: 96% of its readings arrived with 5 kept, all of them with room for ten.
READINGS_KEPT = 10
_NO_EVENTS: list[BackendEvent] = []


class _Sensor:
    """One sensor's subscription: assembles a reading and hands it to the loop."""

    __slots__ = ("deliver", "parts", "read", "signal", "topic")

    def __init__(self, topic: SensorTopic, signal: Signal[Any]) -> None:
        self.topic = topic
        self.signal = signal
        self.read = topic.mapping.read
        self.parts: list[Any] = list(signal.value) if topic.mapping.per_element else []
        self.deliver: Callable[[Any], None] = _dropped

    def on_message(self, msg: Any) -> None:
        topic = self.topic
        try:
            if not topic.mapping.per_element:
                self.deliver(self.read(msg, topic.cfg))
                return
            index = _element_index(msg.header.frame_id, topic.elements)
            self.parts[index] = self.read(msg, topic.cfg)
            if index == topic.elements - 1:  # the last element closes a reading
                self.deliver(tuple(self.parts))
        except Exception as exc:  # a malformed message is dropped, never the node
            log.debug("dropped a message on %s: %s", topic.topic, exc)


def _dropped(value: Any) -> None:
    pass


def _element_index(frame_id: str, elements: int) -> int:
    """``range_1`` -> 1; a frame without an index is element 0."""
    _, _, tail = frame_id.rpartition("_")
    index = int(tail) if tail.isdigit() else 0
    if not 0 <= index < elements:
        raise ValueError(f"frame '{frame_id}' names no element of {elements}")
    return index


class Ros2Backend(Backend):
    """A robot on ROS 2 (see the module docstring)."""

    kind: ClassVar[str] = "ros2"
    virtual_time: ClassVar[bool] = False

    def __init__(
        self, config: RobotConfig, settings: Ros2BackendConfig, topics: RobotTopics
    ) -> None:
        super().__init__()
        self.config = config
        self.settings = settings
        self.topics = topics
        self.namespace = topics.namespace
        self.node: NodeThread | None = None
        self.messages = 0
        self.stale_events = 0
        self._sensors: list[_Sensor] = []
        self._stale: set[str] = set()
        self._events: list[BackendEvent] = []
        self._publish: Callable[[float, float], None] = _no_command
        self._command_pubs: list[Any] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ros_loop: Any = None
        self._closed = False
        body = config.body
        self._base_m, self._top_m_s = body.wheel_base_m, body.max_speed_m_s

    # What the session asks besides the backend interface -------------------------------------

    def new_loop(self) -> asyncio.AbstractEventLoop | None:
        """The loop a run needs: on ``/clock`` with ``use_sim_time``, else an ordinary one."""
        if not self.settings.use_sim_time:
            return None
        from subsume.backends.ros2.clock import RosTimeLoop

        loop = RosTimeLoop()
        self._ros_loop = loop
        return loop

    def observers(self) -> Sequence[Observer]:
        """The winner topic and ``/diagnostics``, published as the run goes."""
        from subsume.backends.ros2.report import Ros2Report

        return (Ros2Report(self),)

    # Backend interface -----------------------------------------------------------------------

    def attach(self, bus: SignalBus) -> None:
        super().attach(bus)
        self._sensors = [_Sensor(t, bus[t.name]) for t in self.topics.sensors]

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self._loop = loop
        sim_time = self.settings.use_sim_time
        if sim_time and not hasattr(loop, "advance"):
            raise BackendError(
                "use_sim_time needs the run's loop on /clock: run it through a Session"
                " (subsume run), which makes that loop"
            )
        self.node = nt = NodeThread(self.settings.node_name, self.namespace, use_sim_time=sim_time)
        node = nt.node
        first: dict[str, threading.Event] = {}
        # What the reader took in one round of its wait, handed to the loop in one call at
        # the round's end (NodeThread.after_each_round): the latest /clock first, then the
        # readings, stamped with that time. Handed over one by one, a burst from a
        # simulator catching up (on a loaded machine) moved the clock on the reader's
        # thread while the readings that came with it still waited for the loop: the next
        # iteration found them older than their staleness limit and stopped the robot.
        pending: list[_Reading] = []
        clock: list[float] = []
        clock_seen = threading.Event()
        if sim_time:
            from rosgraph_msgs.msg import Clock

            def on_clock(msg: Any) -> None:
                clock[:] = [msg.clock.sec + msg.clock.nanosec * 1e-9]

            # Before the sensors: the reader takes each subscription's messages in this
            # order, so a round's clock is never ahead of the readings that came before it.
            nt.subscribe_direct(Clock, self.settings.clock_topic, on_clock, qos("sensor"))
        for sensor in self._sensors:
            seen = first[sensor.topic.name] = threading.Event()
            sensor.deliver = _collector(sensor.signal.publish, seen, pending)
            nt.subscribe_direct(
                message_class(sensor.topic.mapping.message),
                sensor.topic.topic,
                sensor.on_message,
                sensor_qos(sensor.topic.elements if sensor.topic.mapping.per_element else 1),
            )
        nt.after_each_round(self._hand_over(loop, pending, clock, clock_seen))
        self._make_command(node)
        nt.start()
        waits = [(self._full(self.settings.clock_topic), clock_seen)] if sim_time else []
        waits += [(self._full(s.topic.topic), first[s.topic.name]) for s in self._sensors]
        try:
            await self._wait_first(waits)
        except BaseException:
            await self.close()
            raise

    async def _wait_first(self, waits: list[tuple[str, threading.Event]]) -> None:
        # On the wall clock (a thread waits), not the run's: on /clock nothing moves yet.
        timeout = self.settings.start_timeout_s

        def wait_all() -> str | None:
            for topic, event in waits:
                if not event.wait(timeout):
                    return topic
            return None

        missing = await asyncio.get_running_loop().run_in_executor(None, wait_all)
        if missing is not None:
            raise BackendError(
                f"nothing on {missing} within {timeout:g} s: is the robot (or 'subsume"
                f" ros2-sim') running in namespace {self.namespace}?"
            )

    def _hand_over(
        self,
        loop: asyncio.AbstractEventLoop,
        pending: list[_Reading],
        clock: list[float],
        clock_seen: threading.Event,
    ) -> Callable[[], None]:
        """The reader's end of a round: one call to the loop with all it took. What waits
        for a first reading (or /clock) is told once it is on the loop, not before: open()
        then returns with every signal holding a value."""
        call = loop.call_soon_threadsafe
        now = loop.time
        move_to = getattr(loop, "move_to", None)

        def on_loop(batch: list[_Reading], t: float | None) -> None:
            if t is not None and move_to is not None:
                move_to(t)
                if not clock_seen.is_set():
                    clock_seen.set()
            stamp = now()
            self.messages += len(batch)
            for publish, value, seen in batch:
                publish(value, stamp)
                if not seen.is_set():
                    seen.set()

        def round_done() -> None:
            if not pending and not clock:
                return
            batch = pending[:]
            t = clock.pop() if clock else None
            pending.clear()
            with contextlib.suppress(RuntimeError):  # the loop closed: the run is over
                call(on_loop, batch, t)

        return round_done

    def _full(self, topic: str) -> str:
        return topic if topic.startswith("/") else f"{self.namespace}/{topic}"

    def _make_command(self, node: Any) -> None:
        command = self.settings.command
        reliable = qos("command")
        if command == "wheels":
            from std_msgs.msg import Float64

            pubs = [node.create_publisher(Float64, t, reliable) for t in self.settings.wheel_topics]
            left_msg, right_msg = Float64(), Float64()

            def publish(left: float, right: float) -> None:
                left_msg.data, right_msg.data = float(left), float(right)
                pubs[0].publish(left_msg)
                pubs[1].publish(right_msg)

            self._command_pubs = pubs
        else:
            from geometry_msgs.msg import Twist, TwistStamped

            stamped = command == "twist_stamped"
            pub = node.create_publisher(
                TwistStamped if stamped else Twist, self.settings.command_topic, reliable
            )
            msg = TwistStamped() if stamped else Twist()
            twist = msg.twist if stamped else msg
            base, top = self._base_m, self._top_m_s
            clock = node.get_clock()

            def publish(left: float, right: float) -> None:
                twist.linear.x, twist.angular.z = twist_from_powers(
                    left, right, wheel_base_m=base, max_speed_m_s=top
                )
                if stamped:
                    msg.header.stamp = clock.now().to_msg()
                pub.publish(msg)

            self._command_pubs = [pub]
        self._publish = publish

    def set_motors(self, left: float, right: float) -> None:
        if self._sensors:
            self._watch_staleness()
        if self._stale:
            left = right = 0.0
        self.last_motors = (left, right)
        if not self._closed:
            self._publish(left, right)

    def _watch_staleness(self) -> None:
        assert self._loop is not None
        now = self._loop.time()
        for sensor in self._sensors:
            name = sensor.topic.name
            if sensor.signal.is_stale(now):
                if name not in self._stale:
                    self._stale.add(name)
                    self.stale_events += 1
                    topic = self._full(sensor.topic.topic)
                    self._events.append(
                        BackendEvent(now, "topic_stale", {"sensor": name, "topic": topic})
                    )
                    log.warning("%s is silent: the robot stops", self._full(sensor.topic.topic))
            elif name in self._stale:
                self._stale.discard(name)
                topic = self._full(sensor.topic.topic)
                self._events.append(
                    BackendEvent(now, "topic_fresh", {"sensor": name, "topic": topic})
                )

    @property
    def stale(self) -> frozenset[str]:
        """The sensors now stale (the robot is stopped while there is one)."""
        return frozenset(self._stale)

    def stop_motors(self) -> None:
        with contextlib.suppress(Exception):  # never raises: it runs on every way out
            self.last_motors = (0.0, 0.0)
            if not self._closed:
                self._publish(0.0, 0.0)

    async def close(self) -> None:
        if self._closed or self.node is None:
            self._closed = True
            return
        self.stop_motors()
        self._closed = True
        node = self.node

        def finish() -> None:
            from rclpy.duration import Duration

            for pub in self._command_pubs:
                with contextlib.suppress(Exception):
                    pub.wait_for_all_acked(Duration(seconds=ACK_WAIT_S))
            node.close()

        # In a thread: acknowledgements take wall time, which a loop on /clock has not.
        await asyncio.get_running_loop().run_in_executor(None, finish)
        self._publish = _no_command

    def drain_events(self) -> list[BackendEvent]:
        if not self._events:
            return _NO_EVENTS
        out, self._events = self._events, []
        return out

    def summary(self) -> dict[str, Any]:
        return {"namespace": self.namespace, "messages": self.messages, "stale": self.stale_events}

    def header(self) -> dict[str, Any]:
        return {"type": self.kind, "namespace": self.namespace}


#: A reading on its way to the loop: the signal's publish, the value, its first-seen event.
_Reading = tuple[Callable[[Any, float], None], Any, threading.Event]


def _collector(
    publish: Callable[[Any, float], None], seen: threading.Event, pending: list[_Reading]
) -> Callable[[Any], None]:
    """A sensor's reading on the reader's thread: kept for the round's hand-over."""

    def deliver(value: Any) -> None:
        pending.append((publish, value, seen))

    return deliver


def sensor_qos(messages_per_reading: int) -> Any:
    """A sensor subscription's QoS: the sensor-data profile (best effort, volatile), with
    room for :data:`READINGS_KEPT` readings of ``messages_per_reading`` messages each."""
    return qos("sensor", depth=max(5, READINGS_KEPT * messages_per_reading))


def _no_command(left: float, right: float) -> None:
    pass
