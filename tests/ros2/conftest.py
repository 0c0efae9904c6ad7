"""ROS 2 tests: the ones that start nodes (tests/ros2/inner) are collected only inside a
network namespace of their own with nothing but loopback, which test_ros2_isolated.py makes
(DDS discovery multicasts: no ROS 2 node may run in the machine's own namespace)."""

from __future__ import annotations

import os
import socket

ISOLATED_ENV = "SUBSUME_ROS2_ISOLATED"


def isolated() -> bool:
    """True inside a namespace made for these tests: the variable set and only ``lo``.

    The devices are asked of the kernel for this process's own network namespace
    (``if_nameindex``); /sys/class/net shows the namespace sysfs was mounted in.
    """
    try:
        devices = sorted(name for _, name in socket.if_nameindex())
    except OSError:
        return False
    return os.environ.get(ISOLATED_ENV) == "1" and devices == ["lo"]


collect_ignore = [] if isolated() else ["inner"]
