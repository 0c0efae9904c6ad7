"""A ROS 2 node of its own context, spun on a thread of its own (shared by the backend, the
simulated robot and the latency bench).

Each :class:`NodeThread` has its own rclpy context, so two in one process (two robots, a
robot and its simulator in a test) are as separate as two processes. Callbacks run on the
node's thread; whoever subscribes hands values to its asyncio loop with
``call_soon_threadsafe``.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import threading
from typing import Any

__all__ = ["SWITCH_INTERVAL_S", "NodeThread", "qos"]

log = logging.getLogger("subsume.ros2")

#: The interpreter's thread switch interval while a node spins (Python's default is 5 ms).
#: Each message crosses from the executor's thread to the run's loop; with the default, the
#: loop's thread waited for the interpreter lock up to 5 ms a message: bench_ros2_latency's
#: Range -> Twist p50 went from 8.0 ms to 3.5 ms with 0.2 ms (a bare rclpy node: 3.4 ms).
SWITCH_INTERVAL_S = 0.0002


def qos(kind: str, depth: int = 10) -> Any:
    """The QoS of a topic: ``sensor`` (best effort, ROS 2's sensor-data profile), ``command``
    (reliable, volatile), ``latched`` (reliable, the last message kept for late joiners)."""
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        QoSProfile,
        ReliabilityPolicy,
        qos_profile_sensor_data,
    )

    if kind == "sensor":
        return qos_profile_sensor_data
    durability = (
        DurabilityPolicy.TRANSIENT_LOCAL if kind == "latched" else DurabilityPolicy.VOLATILE
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1 if kind == "latched" else depth,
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
        self._closed = False

    def start(self) -> None:
        with _spinning_lock:
            if not _spinning:
                _saved_switch[:] = [sys.getswitchinterval()]
                sys.setswitchinterval(min(_saved_switch[0], SWITCH_INTERVAL_S))
            _spinning.add(id(self))
        self._thread.start()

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
        with contextlib.suppress(Exception):
            self.executor.shutdown(timeout_sec=5.0)
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        with contextlib.suppress(Exception):
            self.node.destroy_node()
        with contextlib.suppress(Exception):
            self.context.try_shutdown()


def _executor(context: Any) -> Any:
    # The single-threaded executor: rclpy's experimental events executor made both nodes of
    # a robot and its simulator stall here (no callbacks after the first few).
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


def _no_signals() -> Any:
    from rclpy.signals import SignalHandlerOptions

    return SignalHandlerOptions.NO
