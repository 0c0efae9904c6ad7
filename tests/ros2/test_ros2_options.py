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
