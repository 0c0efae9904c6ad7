"""A ROS 2 node of its own context, spun on a thread of its own (shared by the backend, the
simulated robot and the latency bench).

Each :class:`NodeThread` has its own rclpy context, so two in one process (two robots, a
robot and its simulator in a test) are as separate as two processes. Callbacks run on the
node's thread; whoever subscribes hands values to its asyncio loop with
``call_soon_threadsafe``.

Subscriptions made with :meth:`NodeThread.subscribe_direct` are not the executor's: a reader
thread of their own waits on them alone, takes each message as it comes and calls back. The
executor is written in Python and, after every callback, rebuilds its wait set twice (its
own guard condition wakes it again), holding the interpreter lock for about as long as the
run's loop needs to answer the message: on a sensor message's way to the command it caused,
the loop waited for that lock. The reader holds it only to take the message.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["SWITCH_INTERVAL_S", "NodeThread", "qos"]

log = logging.getLogger("subsume.ros2")

#: The interpreter's thread switch interval while a node spins (Python's default is 5 ms).
#: Each message crosses from the executor's thread to the run's loop; with the default, the
#: loop's thread waited for the interpreter lock up to 5 ms a message: bench_ros2_latency's
#: Range -> Twist p50 went from 8.0 ms to 3.5 ms with 0.2 ms (a bare rclpy node: 3.4 ms).
SWITCH_INTERVAL_S = 0.0002


def qos(kind: str, depth: int | None = None) -> Any:
    """The QoS of a topic: ``sensor`` (best effort, ROS 2's sensor-data profile; its history
    ``depth`` messages, 5 by default), ``command`` (reliable, volatile, 10 by default),
    ``latched`` (reliable, the last message kept for late joiners)."""
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        QoSProfile,
        ReliabilityPolicy,
        qos_profile_sensor_data,
    )

    if kind == "sensor":
        if depth is None or depth == qos_profile_sensor_data.depth:
            return qos_profile_sensor_data
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=depth,
            reliability=qos_profile_sensor_data.reliability,
            durability=qos_profile_sensor_data.durability,
        )
    durability = (
        DurabilityPolicy.TRANSIENT_LOCAL if kind == "latched" else DurabilityPolicy.VOLATILE
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1 if kind == "latched" else depth or 10,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=durability,
    )


#: The nodes spinning now (the switch interval is lowered while there is one).
_spinning: set[int] = set()
_spinning_lock = threading.Lock()
_saved_switch: list[float] = []


class NodeThread:
    """One node in one context, spun by a single-threaded executor on a daemon thread."""

    def __init__(self, name: str, namespace: str, *, use_sim_time: bool = False) -> None:
        import rclpy
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        self.context = rclpy.Context()
        # No signal handlers of rclpy's own: the run's loop handles SIGINT and SIGTERM, so
        # that the zero command goes out before the node goes down.
        rclpy.init(context=self.context, signal_handler_options=_no_signals())
        overrides = [Parameter("use_sim_time", Parameter.Type.BOOL, use_sim_time)]
        self.node = Node(
            name, namespace=namespace, context=self.context, parameter_overrides=overrides
        )
        self.executor = _executor(self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f"ros2 {namespace}", daemon=True)
        self._direct: list[Any] = []
        self._group: Any = None
        self._wake: Any = None
        self._reader: threading.Thread | None = None
        self._round_done: Callable[[], None] = _nothing
        self._closed = False

    def subscribe_direct(
        self, msg_type: Any, topic: str, callback: Callable[[Any], None], qos_profile: Any
    ) -> Any:
        """A subscription the reader thread takes, not the executor (before :meth:`start`);
        ``callback`` runs on the reader thread, for every message in the order they came."""
        assert self._reader is None, "subscribe_direct() comes before start()"
        if self._group is None:
            self._group = _direct_group()
        sub = self.node.create_subscription(
            msg_type, topic, callback, qos_profile, callback_group=self._group
        )
        self._direct.append(sub)
        return sub

    def after_each_round(self, callback: Callable[[], None]) -> None:
        """``callback`` runs on the reader thread once the messages that one wake-up found
        have all been taken and called back (before :meth:`start`)."""
        self._round_done = callback

    def start(self) -> None:
        with _spinning_lock:
            if not _spinning:
                _saved_switch[:] = [sys.getswitchinterval()]
                sys.setswitchinterval(min(_saved_switch[0], SWITCH_INTERVAL_S))
            _spinning.add(id(self))
        if self._direct:
            from rclpy.guard_condition import GuardCondition

            self._wake = GuardCondition(callback=None, callback_group=None, context=self.context)
            name = f"ros2 {self.node.get_namespace()} reader"
            self._reader = threading.Thread(target=self._read, name=name, daemon=True)
            self._reader.start()
        self._thread.start()

    def _read(self) -> None:
        try:
            self._take_direct()
        except Exception:
            if not self._closed:  # as in _spin: a node closed under the reader is its end
                log.exception("the ROS 2 node's reader stopped")

    def _take_direct(self) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        context, wake, round_done = self.context, self._wake, self._round_done
        ctx_handle = context.handle
        if ctx_handle is None:  # shut down before the reader started
            return
        with contextlib.ExitStack() as held:  # the handles live while the reader waits on them
            entries = []
            events = []
            for sub in self._direct:
                held.enter_context(sub.handle)
                entries.append((sub.handle, sub.msg_type, sub.raw, sub.callback))
                for handler in sub.event_handlers:
                    held.enter_context(handler)
                    events.append(handler)
            held.enter_context(wake.handle)
            held.enter_context(ctx_handle)
            waits = _rclpy.WaitSet(len(entries), 1, 0, 0, 0, len(events), ctx_handle)
            held.callback(waits.destroy_when_not_in_use)
            handles = [e[0] for e in entries]
            while not self._closed:
                waits.clear_entities()
                for handle in handles:
                    waits.add_subscription(handle)
                for handler in events:
                    handler.add_to_wait_set(waits)
                waits.add_guard_condition(wake.handle)
                waits.wait(-1)  # without the interpreter lock, until a message or close()
                if self._closed or not context.ok():
                    return
                ready = waits.get_ready_entities("subscription")
                for handle, msg_type, raw, callback in entries:
                    if handle.pointer in ready:
                        taken = handle.take_message(msg_type, raw)
                        while taken is not None:
                            callback(taken[0])
                            taken = handle.take_message(msg_type, raw)
                for handler in events:
                    if handler.is_ready(waits):
                        event = handler.take_data()
                        if event:
                            handler.callback(event)
                round_done()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:
            # Closing pulls the node from under a spin that has not noticed the shutdown yet
            # (a loaded machine): whatever rclpy raises then is the end of the spin, not news.
            if not self._closed:
                log.exception("the ROS 2 node's executor stopped")

    def close(self) -> None:
        """Stop spinning and destroy the node and its context; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        with _spinning_lock:
            _spinning.discard(id(self))
            if not _spinning and _saved_switch:
                sys.setswitchinterval(_saved_switch.pop())  # the last node: as it was
        if self._reader is not None:
            with contextlib.suppress(Exception):
                self._wake.trigger()
            self._reader.join(timeout=5.0)
        with contextlib.suppress(Exception):
            self.executor.shutdown(timeout_sec=5.0)
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        with contextlib.suppress(Exception):
            self.node.destroy_node()
        if self._wake is not None:
            with contextlib.suppress(Exception):
                self._wake.destroy()
        with contextlib.suppress(Exception):
            self.context.try_shutdown()


def _nothing() -> None:
    pass


def _executor(context: Any) -> Any:
    # The single-threaded executor: rclpy's experimental events executor made both nodes of
    # a robot and its simulator stall here (no callbacks after the first few).
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


def _direct_group() -> Any:
    """A callback group the executor leaves alone: the reader waits on its subscriptions and
    on their QoS events (rclpy's warnings of an incompatible publisher) both. rmw keeps one
    waiter per subscription: with its events in the executor's wait set, the reader missed
    its wake-ups (bench_ros2_latency: a Range's way to the reader, p50 4.7 ms against 2.4 ms
    with the events the reader's too, on a loaded machine)."""
    from rclpy.callback_groups import ReentrantCallbackGroup

    class DirectGroup(ReentrantCallbackGroup):
        def can_execute(self, entity: Any) -> bool:  # type: ignore[override]
            return False

    return DirectGroup()


def _no_signals() -> Any:
    from rclpy.signals import SignalHandlerOptions

    return SignalHandlerOptions.NO
