"""A test's own ROS 2 node: it stands for the robot (publishes its sensors) and listens to
what subsume sends (commands, the winner, /diagnostics)."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from subsume.backends.ros2.config import Ros2BackendConfig
from subsume.backends.ros2.node import NodeThread, qos
from subsume.backends.ros2.sim import sensor_messages
from subsume.backends.ros2.topics import robot_topics
from subsume.core.observer import Observer
from subsume.schema.backend import RunContext
from subsume.schema.robot import RobotConfig

#: Wall seconds: how often the peer publishes every sensor, and the longest a wait lasts.
PERIOD_S = 0.02
WAIT_S = 20.0


class Peer:
    """Publishes ``values`` (sensor name -> reading) every 20 ms on a thread of its own,
    except the sensors in :attr:`silent`; records every command with its arrival time."""

    def __init__(
        self,
        robot: RobotConfig,
        values: Mapping[str, Any],
        *,
        namespace: str | None = None,
        settings: Ros2BackendConfig | None = None,
    ) -> None:
        from geometry_msgs.msg import Twist
        from std_msgs.msg import String

        settings = settings or Ros2BackendConfig()
        context = RunContext(options={"namespace": namespace})
        self.topics = robot_topics(robot, settings, context)
        self.values = dict(values)
        self.silent: set[str] = set()
        self.commands: list[tuple[float, float, float]] = []
        self.winners: list[dict[str, Any]] = []
        self.diagnostics: list[Any] = []
        self.nt = NodeThread("peer", self.topics.namespace)
        node = self.nt.node
        self._pubs = {
            s.name: (s, node.create_publisher(_cls(s.mapping.message), s.topic, qos("sensor")))
            for s in self.topics.sensors
        }
        node.create_subscription(Twist, "cmd_vel", self._on_command, qos("command"))
        node.create_subscription(String, "winner", self._on_winner, qos("latched"))
        from diagnostic_msgs.msg import DiagnosticArray

        node.create_subscription(
            DiagnosticArray, "/diagnostics", self.diagnostics.append, qos("command")
        )
        self._stop = threading.Event()
        self._feeder = threading.Thread(target=self._feed, daemon=True)

    def _on_command(self, msg: Any) -> None:
        self.commands.append((time.monotonic(), msg.linear.x, msg.angular.z))

    def _on_winner(self, msg: Any) -> None:
        self.winners.append(json.loads(msg.data))

    def _feed(self) -> None:
        while not self._stop.wait(PERIOD_S):
            now = time.monotonic()
            for name, (sensor, pub) in self._pubs.items():
                if name not in self.silent:
                    for msg in sensor_messages(sensor, self.values[name], now):
                        pub.publish(msg)

    def moving(self) -> int:
        return sum(1 for _, v, w in self.commands if v != 0.0 or w != 0.0)

    def wait_for(self, cond: Any, what: str) -> None:
        deadline = time.monotonic() + WAIT_S
        while not cond():
            if time.monotonic() > deadline:
                raise AssertionError(f"{what} did not happen within {WAIT_S:g} s")
            time.sleep(0.005)

    def __enter__(self) -> Peer:
        self.nt.start()
        self._feeder.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._feeder.join(timeout=2)
        self.nt.close()


def _cls(name: str) -> Any:
    from subsume.backends.ros2.mapping import message_class

    return message_class(name)


class Capture(Observer):
    """The run's bus as it was at the end, and what was asked of ``on_start`` at the start."""

    def __init__(self, on_start: Any = None) -> None:
        self.values: dict[str, Any] = {}
        self.on_start = on_start
        self.started: Any = None
        self._run: Any = None

    def start(self, run: Any) -> None:
        self._run = run
        if self.on_start is not None:
            self.started = self.on_start()

    def end(self, result: Any) -> None:
        self.values = {name: sig.value for name, sig in self._run.bus.items()}


def robot(
    name: str, sensors: Mapping[str, Any], move: str = "forward", **backend: Any
) -> RobotConfig:
    """A robot of one scripted behaviour that proposes ``move`` from the start."""
    return RobotConfig.model_validate(
        {
            "robot": name,
            "sensors": dict(sensors),
            "motor": {
                "rate_hz": 50,
                "moves": {"forward": [0.8, 0.8], "spin_left": [-0.6, 0.6]},
            },
            "behaviours": [
                {
                    "name": "mover",
                    "type": "t_scripted",
                    "priority": 1,
                    "params": {"script": [[0.0, move]]},
                }
            ],
            "backend": {"type": "ros2", **backend},
        }
    )


def write_robot(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path
