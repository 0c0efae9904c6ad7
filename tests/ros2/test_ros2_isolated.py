"""The ROS 2 suite, run where it may run: inside a loopback-only network namespace."""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent


def _unshare_or_skip() -> None:
    if importlib.util.find_spec("rclpy") is None:
        pytest.skip("rclpy is not installed (the 'ros2' extra): no ROS 2 tests to run")
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            pytest.skip(
                f"'{tool}' is not here: the ROS 2 tests run only in a namespace of their own"
            )
    probe = subprocess.run(
        ["unshare", "--net", "sh", "-c", "ip link set lo up"], capture_output=True, timeout=30
    )
    if probe.returncode != 0:
        pytest.skip(
            "unshare --net is not permitted here (it needs root or user namespaces): the ROS 2"
            " tests run only inside a loopback-only network namespace, never outside one"
        )


def test_the_ros2_suite_passes_inside_a_loopback_only_network_namespace(tmp_path: Path) -> None:
    # About a minute: the inner suite starts real nodes and one run of robot4 against the
    # simulated ROS 2 robot (tests/ros2/inner).
    _unshare_or_skip()
    script = (
        "ip link set lo up"
        " && export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST SUBSUME_ROS2_ISOLATED=1"
        f' && exec "{sys.executable}" -m pytest "{HERE / "inner"}" -q -p no:cacheprovider'
    )
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "ros-log"))
    done = subprocess.run(
        ["unshare", "--net", "sh", "-c", script],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=REPO,
        env=env,
    )
    report = done.stdout[-4000:] + done.stderr[-2000:]
    assert done.returncode == 0, report
    summary = done.stdout.strip().splitlines()[-1]
    assert re.search(r"\d+ passed", summary), report
    assert not re.search(r"failed|error|skipped", summary), report
