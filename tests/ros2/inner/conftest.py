"""Inside the loopback-only namespace only (tests/conftest.py, ros2_isolated): refuse elsewhere."""

from __future__ import annotations

import os
import socket
import warnings

import pytest

_devices = sorted(name for _, name in socket.if_nameindex())
if os.environ.get("SUBSUME_ROS2_ISOLATED") != "1" or _devices != ["lo"]:
    pytest.exit(
        "the ROS 2 node tests run only inside a loopback-only network namespace: run"
        " tests/ros2/test_ros2_isolated.py, which makes one",
        returncode=2,
    )

with warnings.catch_warnings():
    # rclpy's type support imports lark, which imports sre_parse (deprecated since 3.11);
    # imported once here, it warns no more where the suite turns warnings into errors.
    warnings.simplefilter("ignore", DeprecationWarning)
    import rosidl_generator_py  # noqa: F401
