"""ROS 2 options that are refused before anything ROS 2 is loaded (no node, no rclpy)."""

from __future__ import annotations

from pathlib import Path

import pytest

from subsume.cli import main

ROBOT4 = Path(__file__).resolve().parents[2] / "robots" / "robot4.yaml"


def test_a_namespace_for_another_backend_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(ROBOT4), "--namespace", "lab"]) == 2
    assert "--namespace is a ROS 2 namespace: for --backend ros2" in capsys.readouterr().err


def test_the_ros2_backend_is_a_robot_files_backend_type_with_every_field_defaulted() -> None:
    from subsume.backends.ros2.config import Ros2BackendConfig
    from subsume.core.files import load_robot
    from subsume.core.session import backend_config

    settings = backend_config(load_robot(ROBOT4), "ros2")
    assert isinstance(settings, Ros2BackendConfig)
    assert (settings.command, settings.command_topic, settings.use_sim_time) == (
        "twist",
        "cmd_vel",
        False,
    )


ROS2_ROBOT = """\
robot: r2
sensors:
  range: {kind: rangefinder, count: 2}
motor: {moves: {forward: [1, 1], spin_left: [-1, 1], spin_right: [1, -1]}}
behaviours:
  - {name: avoid, type: proximity_avoid, priority: 2, inputs: {range: range}}
backends:
  - type: ros2
    sensors:
      sonar: {topic: front}
      range: {message: sensor_msgs/msg/Nope}
"""


def test_check_reports_the_ros2_sections_mistakes_on_their_lines_without_a_node(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "r2.yaml"
    path.write_text(ROS2_ROBOT)
    assert main(["check", str(path)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"{path}:10:7: backends.0.sensors.sonar: the robot has no sensor 'sonar' (its"
        " sensors: range)",
        f"{path}:11:15: backends.0.sensors.range.message: unknown message type"
        " 'sensor_msgs/msg/Nope': use one of sensor_msgs/msg/Range,"
        " std_msgs/msg/Float64MultiArray",
    ]
    path.write_text(
        ROS2_ROBOT.replace("      sonar: {topic: front}\n", "").replace("Nope", "Range")
    )
    assert main(["check", str(path)]) == 0
