"""The MCAP export in ROS 2 form, read back with a ROS 2 bag reader from PyPI (rosbags)."""

from __future__ import annotations

import json
from pathlib import Path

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
