"""The ros2 backend against a peer node, real rclpy in a loopback-only namespace."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Literal

import pytest
from ros2_peer import Capture, Peer, robot

from subsume.backends.ros2.mapping import SensorMapping
from subsume.core.behaviour import Behaviour
from subsume.core.registry import register
from subsume.core.session import Session
from subsume.schema.plugins import SENSOR_KINDS
from subsume.schema.sensor import SensorConfig

REPO = Path(__file__).resolve().parents[3]

EVERY_KIND = {
    "range": {"kind": "rangefinder", "count": 2, "angles_deg": [20, -20]},
    "sonar": {"kind": "sonar"},
    "light": {"kind": "light", "count": 4, "angles_deg": [-50, -15, 15, 50]},
    "heading": {"kind": "heading"},
    "odom": {"kind": "odometry"},
    "encoder": {"kind": "wheel_encoder"},
    "bump": {"kind": "bump"},
    "line": {"kind": "line", "count": 3},
}
VALUES = {
    # Range carries float32: these are exact in it.
    "range": (0.25, 0.5),
    "sonar": (1.25,),
    "light": (0.1, 0.2, 0.3, 0.4),
    "heading": 42.5,
    "odom": (1.5, -0.25, 0.75),
    "encoder": 123,
    "bump": (True, False),
    "line": (0.125, 0.875, 0.5),
}
MESSAGES = {
    "range": "sensor_msgs/msg/Range",
    "sonar": "sensor_msgs/msg/Range",
    "light": "sensor_msgs/msg/Illuminance",
    "heading": "sensor_msgs/msg/Imu",
    "odom": "nav_msgs/msg/Odometry",
    "encoder": "sensor_msgs/msg/JointState",
    "bump": "std_msgs/msg/UInt8MultiArray",
    "line": "std_msgs/msg/Float64MultiArray",
}


def subscriptions(peer: Peer) -> dict[str, set[str]]:
    """Sensor -> the message types the robot's node subscribes to its topic with (as the
    peer's view of the graph has it, once it has heard of every one)."""
    node = peer.nt.node

    def now() -> dict[str, set[str]]:
        out: dict[str, set[str]] = {}
        for sensor in peer.topics.sensors:
            topic = f"{peer.topics.namespace}/{sensor.topic}"
            infos = node.get_subscriptions_info_by_topic(topic)
            out[sensor.name] = {i.topic_type for i in infos if i.node_name == "subsume"}
        return out

    peer.wait_for(lambda: all(now().values()), "the peer hearing of every subscription")
    return now()


def test_every_sensor_kind_arrives_as_its_standard_message_on_its_own_topic() -> None:
    config = robot("kinds", EVERY_KIND)
    with Peer(config, VALUES) as peer:
        capture = Capture(on_start=lambda: subscriptions(peer))
        Session(config, backend="ros2", duration_s=0.5, observers=[capture]).run_sync()
    assert capture.started == {name: {message} for name, message in MESSAGES.items()}
    got = capture.values
    for name in ("range", "sonar", "light", "encoder", "bump", "line"):
        assert got[name] == VALUES[name], name
    assert got["heading"] == pytest.approx(42.5, abs=1e-9)
    assert got["odom"] == pytest.approx(VALUES["odom"], abs=1e-9)


class GasConfig(SensorConfig):
    """A plug-in kind: one gas reading, a std_msgs/Float32 on ROS 2."""

    kind: Literal["t_gas"]

    def initial_value(self) -> float:
        return 0.0

    def check_value(self, value: Any) -> str | None:
        return None if isinstance(value, float) else "a float"

    def ros2_mapping(self) -> SensorMapping:
        return SensorMapping(
            "std_msgs/msg/Float32",
            fill=lambda msg, value, cfg: setattr(msg, "data", float(value)),
            read=lambda msg, cfg: float(msg.data),
        )


SENSOR_KINDS.register("t_gas")(GasConfig)


def test_a_plug_in_kind_travels_as_the_message_its_mapping_declares() -> None:
    config = robot("gasbot", {"gas": {"kind": "t_gas", "rate_hz": 50}})
    with Peer(config, {"gas": 0.625}) as peer:
        capture = Capture(on_start=lambda: subscriptions(peer))
        Session(config, backend="ros2", duration_s=0.5, observers=[capture]).run_sync()
    assert capture.started == {"gas": {"std_msgs/msg/Float32"}}
    assert capture.values["gas"] == 0.625


def test_a_silent_sensor_topic_stops_the_robot_and_is_an_event_of_the_run() -> None:
    config = robot("stalebot", {"range": EVERY_KIND["range"], "light": EVERY_KIND["light"]})
    with Peer(config, VALUES) as peer:

        def silence_range_once_it_drives() -> None:
            peer.wait_for(lambda: peer.moving() >= 10, "driving")
            peer.silent.add("range")

        threading.Thread(target=silence_range_once_it_drives, daemon=True).start()
        result = Session(config, backend="ros2", duration_s=2.0).run_sync()
        from diagnostic_msgs.msg import DiagnosticStatus

        def stale_in_diagnostics() -> bool:
            return any(
                s.name == "subsume/stalebot/sensors"
                and s.level == DiagnosticStatus.WARN
                and s.message == "stale: range; the robot is stopped"
                for array in peer.diagnostics
                for s in array.status
            )

        peer.wait_for(stale_in_diagnostics, "/diagnostics naming the stale sensor")
    stale = [e for e in result.events if e.kind == "topic_stale" and e.data["sensor"] == "range"]
    assert stale, [e.kind for e in result.events]
    assert stale[0].data["topic"] == "/stalebot/range"
    # In flight when it went stale: a command or two; after that only zero commands.
    after = [(v, w) for t, v, w in peer.commands if t > stale[0].time_s + 0.2]
    assert after and set(after) == {(0.0, 0.0)}
    assert peer.moving() >= 10


def test_the_last_command_at_the_end_of_a_run_is_a_zero_command() -> None:
    config = robot("endbot", {"range": EVERY_KIND["range"]})
    with Peer(config, VALUES) as peer:
        Session(config, backend="ros2", duration_s=0.5).run_sync()
        peer.wait_for(lambda: bool(peer.commands), "a command")
    assert peer.moving() > 0
    assert peer.commands[-1][1:] == (0.0, 0.0)


ROBOT_FILE = """\
robot: termbot
sensors:
  range: {kind: rangefinder, count: 2, angles_deg: [20, -20]}
motor:
  rate_hz: 50
  moves: {forward: [0.8, 0.8], spin_left: [-0.6, 0.6], spin_right: [0.6, -0.6]}
behaviours:
  - name: mover
    type: random_walk
    priority: 1
    params: {forward_s: [100, 100], spin_s: [0.1, 0.1]}
backend: {type: ros2}
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_or_ctrl_c_publishes_a_zero_command_before_the_node_goes_down(
    tmp_path: Path, sig: signal.Signals
) -> None:
    path = tmp_path / "termbot.yaml"
    path.write_text(ROBOT_FILE, encoding="utf-8")
    from subsume.core.files import load_robot

    config = load_robot(path)
    with Peer(config, VALUES) as peer:
        proc = subprocess.Popen(
            [sys.executable, "-m", "subsume.cli", "run", str(path), "--duration", "inf"],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            peer.wait_for(lambda: peer.moving() >= 5, "driving")
            proc.send_signal(sig)
            out, err = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
        peer.wait_for(lambda: peer.commands[-1][1:] == (0.0, 0.0), "a zero command")
    assert proc.returncode == 0, err
    assert f"stopped by {sig.name.lower()}" in out
    assert peer.commands[-1][1:] == (0.0, 0.0)


def test_two_robots_in_two_namespaces_never_hear_each_other() -> None:
    sensors = {"range": EVERY_KIND["range"]}
    alpha = robot("alpha", sensors, move="forward")
    beta = robot("beta", sensors, move="spin_left")
    results: dict[str, Any] = {}

    def run(config: Any, key: str) -> None:
        capture = Capture()
        Session(config, backend="ros2", duration_s=1.5, observers=[capture]).run_sync()
        results[key] = capture.values

    with Peer(alpha, {"range": (0.25, 0.25)}) as pa, Peer(beta, {"range": (0.75, 0.75)}) as pb:
        threads = [
            threading.Thread(target=run, args=(alpha, "alpha")),
            threading.Thread(target=run, args=(beta, "beta")),
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=60)
        pa.wait_for(lambda: bool(pa.diagnostics), "diagnostics")
    assert results["alpha"]["range"] == (0.25, 0.25)
    assert results["beta"]["range"] == (0.75, 0.75)
    # alpha drives straight, beta spins: each peer hears only its own robot.
    a_moving = {(v, w) for _, v, w in pa.commands if (v, w) != (0.0, 0.0)}
    b_moving = {(v, w) for _, v, w in pb.commands if (v, w) != (0.0, 0.0)}
    assert len(a_moving) == 1 and next(iter(a_moving))[1] == 0.0
    assert len(b_moving) == 1 and next(iter(b_moving))[0] == 0.0
    assert {w["winner"] for w in pa.winners} <= {"mover", None} and pa.winners
    assert all(w["move"] in ("forward", "stop") for w in pa.winners)
    assert all(w["move"] in ("spin_left", "stop") for w in pb.winners)
    names = {s.name for array in pa.diagnostics for s in array.status}
    assert {"subsume/alpha/behaviour/mover", "subsume/beta/behaviour/mover"} <= names
    assert {"subsume/alpha/control", "subsume/alpha/sensors"} <= names
    rates = [
        float(kv.value)
        for array in pa.diagnostics
        for s in array.status
        if s.name == "subsume/alpha/control"
        for kv in s.values
        if kv.key == "iteration_rate_hz"
    ]
    assert rates and all(math.isfinite(r) and r > 0 for r in rates)


def test_the_winner_topic_says_who_took_control_and_why() -> None:
    config = robot("winbot", {"range": EVERY_KIND["range"]})
    with Peer(config, VALUES) as peer:
        Session(config, backend="ros2", duration_s=0.5).run_sync()
        peer.wait_for(lambda: bool(peer.winners), "a winner message")
    first = peer.winners[0]
    assert first["winner"] == "mover"
    assert first["reason"] == "mover (1) proposes forward: nobody was in control"
    assert time.monotonic() > 0


@register("t_ros2_crash")
class CrashAfterReadings(Behaviour):
    """Drives forward for 25 readings of its sensor, then raises."""

    INPUTS = ("range",)

    async def run(self) -> None:
        for _ in range(25):
            await self.inputs.range.next()
            self.propose("forward")
        raise RuntimeError("crashed on purpose")


def test_a_crashing_behaviour_leaves_a_zero_command_when_no_layer_is_left() -> None:
    config = robot("crashbot", {"range": EVERY_KIND["range"]})
    data = config.model_dump(mode="json")
    data["behaviours"] = [
        {"name": "mover", "type": "t_ros2_crash", "priority": 1, "inputs": {"range": "range"}}
    ]
    from subsume.schema.robot import RobotConfig

    config = RobotConfig.model_validate(data)
    with Peer(config, VALUES) as peer:
        result = Session(config, backend="ros2", duration_s=2.0).run_sync()
        peer.wait_for(lambda: bool(peer.commands), "a command")
    assert "mover" in result.failures
    failed = next(e.time_s for e in result.events if e.kind == "behaviour_failed")
    assert peer.moving() > 0
    after = {(v, w) for t, v, w in peer.commands if t > failed + 0.2}
    assert after == {(0.0, 0.0)}


class ParticleConfig(SensorConfig):
    """A plug-in kind whose message package is not installed."""

    kind: Literal["t_particle"]

    def ros2_mapping(self) -> SensorMapping:
        return SensorMapping("t_particle_msgs/msg/Count", fill=setattr, read=getattr)


SENSOR_KINDS.register("t_particle")(ParticleConfig)


def test_a_plug_in_kind_whose_message_is_not_installed_is_one_line_before_any_node() -> None:
    from subsume.errors import UsageError

    config = robot("particlebot", {"count": {"kind": "t_particle"}})
    with pytest.raises(UsageError) as info:
        Session(config, backend="ros2", duration_s=0.5).run_sync()
    assert str(info.value) == (
        "message type 't_particle_msgs/msg/Count' is not installed (no module"
        " 't_particle_msgs'): install the ROS 2 package that provides it"
    )


@pytest.mark.parametrize("command", ["twist_stamped", "wheels"])
def test_the_command_goes_out_stamped_or_as_one_float64_per_wheel(command: str) -> None:
    from geometry_msgs.msg import TwistStamped
    from std_msgs.msg import Float64

    from subsume.backends.ros2.node import NodeThread, qos

    config = robot("modebot", {"range": EVERY_KIND["range"]}, command=command)
    config = config.model_copy(
        update={"backend": config.backend.model_copy(update={"command_topic": "base/cmd_vel"})}
    )
    heard: list[tuple[Any, ...]] = []
    base = NodeThread("base", "/modebot")
    if command == "twist_stamped":

        def on_stamped(m: Any) -> None:
            stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            heard.append((stamp, m.twist.linear.x, m.twist.angular.z))

        base.node.create_subscription(TwistStamped, "base/cmd_vel", on_stamped, qos("command"))
    else:
        for wheel in ("left", "right"):
            base.node.create_subscription(
                Float64,
                f"{wheel}_wheel",
                lambda m, wheel=wheel: heard.append((wheel, m.data)),
                qos("command"),
            )
    base.start()
    try:
        with Peer(config, VALUES) as peer:
            Session(config, backend="ros2", duration_s=0.5).run_sync()
            peer.wait_for(lambda: len(heard) > 2 and heard[-1][-1] == 0.0, "a zero command")
    finally:
        base.close()
    top = config.body.max_speed_m_s
    if command == "twist_stamped":
        moving = [h for h in heard if h[1] != 0.0]
        assert moving and all((v, w) == pytest.approx((0.8 * top, 0.0)) for _, v, w in moving)
        assert all(stamp > 0 for stamp, _, _ in heard)  # stamped on the node's clock
        assert heard[-1][1:] == (0.0, 0.0)
    else:
        for wheel in ("left", "right"):
            powers = [p for w, p in heard if w == wheel]
            assert pytest.approx(0.8) in powers and powers[-1] == 0.0, (wheel, powers)


def test_open_returns_with_every_sensor_holding_its_first_reading() -> None:
    # What waited for the first readings was told before they were on the run's loop: the
    # conformance suite's first command after open() found a sensor stale and was zero.
    import asyncio

    from subsume.core.session import build_backend
    from subsume.core.signals import Signal, SignalBus

    config = robot("firstbot", EVERY_KIND)

    async def open_and_drive() -> tuple[set[str], tuple[float, float]]:
        backend = build_backend(config, backend="ros2")
        bus = SignalBus()
        for name, cfg in config.sensors.items():
            bus.add(Signal(name, cfg.initial_value(), period_s=1.0 / cfg.rate_hz))
        bus.bind(asyncio.get_running_loop())
        backend.attach(bus)
        await backend.open()
        try:
            unread = {name for name, sig in bus.items() if not math.isfinite(sig.stamp)}
            backend.set_motors(0.5, -0.25)
            return unread, backend.last_motors
        finally:
            await backend.close()

    with Peer(config, VALUES):
        for _ in range(5):
            assert asyncio.run(open_and_drive()) == (set(), (0.5, -0.25))
