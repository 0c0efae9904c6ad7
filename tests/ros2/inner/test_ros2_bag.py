"""The MCAP export in ROS 2 form, read back with a ROS 2 bag reader from PyPI (rosbags)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from subsume.backends.ros2.mapping import twist_from_powers
from subsume.cli import main

REPO = Path(__file__).resolve().parents[3]


def test_a_trace_exported_with_ros2_opens_as_a_ros2_bag_with_the_runs_messages(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rosbags.highlevel import AnyReader

    trace, bag = tmp_path / "run.jsonl", tmp_path / "run.mcap"
    robot4 = str(REPO / "robots" / "robot4.yaml")
    assert main(["run", robot4, "--seed", "3", "--duration", "3", "--trace", str(trace)]) == 0
    assert main(["export", str(trace), "-o", str(bag), "--ros2"]) == 0
    capsys.readouterr()
    records = [json.loads(line) for line in trace.read_text(encoding="utf-8").splitlines()]
    its = [r for r in records if r["type"] == "it"]
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        messages: dict[str, list[tuple[int, object]]] = {}
        for conn, stamp, raw in reader.messages():
            messages.setdefault(conn.topic, []).append(
                (stamp, reader.deserialize(raw, conn.msgtype))
            )
    assert types == {
        "/robot4/cmd_vel": "geometry_msgs/msg/Twist",
        "/robot4/winner": "std_msgs/msg/String",
        "/robot4/light": "sensor_msgs/msg/Illuminance",
        "/robot4/range": "sensor_msgs/msg/Range",
        "/robot4/encoder": "sensor_msgs/msg/JointState",
        "/robot4/pose": "geometry_msgs/msg/PoseStamped",
    } | ({"/robot4/events": "std_msgs/msg/String"} if counts.get("/robot4/events") else {})
    assert counts["/robot4/cmd_vel"] == len(its) == 60
    assert counts["/robot4/light"] == 4 * len(its)  # one Illuminance per element
    # The messages carry the trace's values at the trace's times.
    stamp, twist = messages["/robot4/cmd_vel"][10]
    left, right = its[10]["motor"]
    assert stamp == round(its[10]["t"] * 1e9)
    linear, angular = twist_from_powers(left, right, wheel_base_m=0.2, max_speed_m_s=0.25)
    assert (twist.linear.x, twist.angular.z) == pytest.approx((linear, angular))  # type: ignore[attr-defined]
    ranges = [m for _, m in messages["/robot4/range"][20:22]]
    assert [r.range for r in ranges] == pytest.approx(its[10]["sensors"]["range"], abs=1e-6)  # type: ignore[attr-defined]
    assert [r.header.frame_id for r in ranges] == ["range_0", "range_1"]  # type: ignore[attr-defined]
    first = json.loads(messages["/robot4/winner"][0][1].data)  # type: ignore[attr-defined]
    assert first["winner"] == its[0]["winner"]


EVERY_KIND_ROBOT = """\
robot: kinds
sensors:
  range: {kind: rangefinder, count: 2, angles_deg: [20, -20]}
  sonar: {kind: sonar}
  light: {kind: light, count: 4, angles_deg: [-50, -15, 15, 50]}
  heading: {kind: heading}
  odom: {kind: odometry}
  encoder: {kind: wheel_encoder}
  bump: {kind: bump}
  line: {kind: line, count: 3}
motor:
  moves: {forward: [0.8, 0.8], spin_left: [-0.6, 0.6], spin_right: [0.6, -0.6]}
behaviours:
  - {name: walk, type: random_walk, priority: 1}
backend: {type: sim, arena: ARENA}
"""


def test_every_sensor_kinds_message_reads_back_from_the_bag_with_the_traces_values(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import math

    from rosbags.highlevel import AnyReader

    robot = tmp_path / "kinds.yaml"
    robot.write_text(EVERY_KIND_ROBOT.replace("ARENA", str(REPO / "sims" / "arena.yaml")))
    trace, bag = tmp_path / "run.jsonl", tmp_path / "run.mcap"
    assert main(["run", str(robot), "--seed", "2", "--duration", "1", "--trace", str(trace)]) == 0
    assert main(["export", str(trace), "-o", str(bag), "--ros2"]) == 0
    capsys.readouterr()
    records = [json.loads(line) for line in trace.read_text(encoding="utf-8").splitlines()]
    last = [r for r in records if r["type"] == "it"][-1]["sensors"]
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        newest: dict[str, list[object]] = {}
        for conn, _, raw in reader.messages():
            newest.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert {t: m for t, m in types.items() if t.removeprefix("/kinds/") in last} == {
        "/kinds/range": "sensor_msgs/msg/Range",
        "/kinds/sonar": "sensor_msgs/msg/Range",
        "/kinds/light": "sensor_msgs/msg/Illuminance",
        "/kinds/heading": "sensor_msgs/msg/Imu",
        "/kinds/odom": "nav_msgs/msg/Odometry",
        "/kinds/encoder": "sensor_msgs/msg/JointState",
        "/kinds/bump": "std_msgs/msg/UInt8MultiArray",
        "/kinds/line": "std_msgs/msg/Float64MultiArray",
    }
    got: dict[str, Any] = {t.removeprefix("/kinds/"): m for t, m in newest.items()}
    approx = pytest.approx
    assert [m.range for m in got["range"][-2:]] == approx(last["range"], abs=1e-6)
    assert [m.range for m in got["sonar"][-1:]] == approx(last["sonar"], abs=1e-6)
    assert [m.illuminance for m in got["light"][-4:]] == approx(last["light"], abs=1e-9)
    q = got["heading"][-1].orientation
    yaw = math.degrees(math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2)))
    assert yaw == approx(last["heading"], abs=1e-6)
    pose = got["odom"][-1].pose.pose.position
    assert (pose.x, pose.y) == approx(tuple(last["odom"][:2]), abs=1e-9)
    assert list(got["encoder"][-1].position) == approx([last["encoder"]])
    assert [bool(b) for b in got["bump"][-1].data] == last["bump"]
    assert list(got["line"][-1].data) == approx(last["line"], abs=1e-9)
