"""A robot file's ros2 section names what does not exist; the extra is not installed."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from subsume.cli import main

ROBOT = """\
robot: errbot
sensors:
  range: {kind: rangefinder, count: 2, angles_deg: [20, -20]}
motor:
  rate_hz: 20
  moves: {forward: [0.8, 0.8]}
behaviours:
  - {name: mover, type: t_scripted, priority: 1}
backend: {type: sim}
backends:
  - type: ros2
    sensors:
"""


def run(tmp_path: Path, tail: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    path = tmp_path / "errbot.yaml"
    path.write_text(ROBOT + tail, encoding="utf-8")
    code = main(["run", str(path), "--backend", "ros2", "--duration", "1"])
    return code, capsys.readouterr().err


def test_an_unknown_message_type_is_one_located_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = run(tmp_path, "      range: {message: sensor_msgs/msg/Rnage}\n", capsys)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"{tmp_path / 'errbot.yaml'}:13:15: " in err
    assert "backends.0.sensors.range.message: unknown message type 'sensor_msgs/msg/Rnage'" in err
    assert "sensor_msgs/msg/Range" in err  # what it could be


def test_a_message_its_kind_cannot_travel_as_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = run(tmp_path, "      range: {message: std_msgs/msg/String}\n", capsys)
    assert code == 2
    assert "a rangefinder cannot travel as 'std_msgs/msg/String'" in err


def test_a_sensor_the_robot_does_not_have_is_one_located_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = run(tmp_path, "      rnage: {topic: front}\n", capsys)
    assert code == 2
    assert err.count("\n") == 1
    assert "errbot.yaml:13:7: backends.0.sensors.rnage: the robot has no sensor 'rnage'" in err
    assert "range" in err


def test_a_missing_ros2_extra_says_how_to_install_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "rclpy", None)  # as if not installed: import fails
    code, err = run(tmp_path, "      range: {topic: front}\n", capsys)
    assert code == 2
    assert err.count("\n") == 1
    assert "needs the optional dependency 'rclpy'" in err and "[ros2]" in err


def test_ros2_sim_refuses_a_namespace_ros_2_would_not_take(
    capsys: pytest.CaptureFixture[str],
) -> None:
    robot4 = Path(__file__).resolve().parents[3] / "robots" / "robot4.yaml"
    code = main(["ros2-sim", str(robot4), "--namespace", "9lives"])
    assert code == 2
    assert "'9lives' is not a ROS 2 namespace" in capsys.readouterr().err


def test_a_missing_message_package_of_the_extra_says_how_to_install_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # rclpy there, sensor_msgs not (both names: an earlier test may have imported its .msg).
    monkeypatch.setitem(sys.modules, "sensor_msgs", None)
    monkeypatch.setitem(sys.modules, "sensor_msgs.msg", None)
    code, err = run(tmp_path, "      range: {topic: front}\n", capsys)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "needs the optional dependency 'sensor_msgs'" in err and "[ros2]" in err


def test_ros2_sim_without_the_extra_says_how_to_install_it() -> None:
    import subprocess

    robot4 = Path(__file__).resolve().parents[3] / "robots" / "robot4.yaml"
    hide = "import sys; sys.modules['rclpy'] = None; from subsume.cli import main;"
    done = subprocess.run(
        [sys.executable, "-c", f"{hide} sys.exit(main(['ros2-sim', {str(robot4)!r}]))"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "[ros2]" in done.stderr
    assert done.stdout == ""
