"""How each sensor kind and the motors travel on ROS 2: topic, message type, both directions.

By convention a sensor is on the topic of its own name in the robot's namespace
(``/robot4/range``), as the standard message of its kind:

| kind | message | one message per |
|---|---|---|
| ``rangefinder``, ``sonar`` | ``sensor_msgs/msg/Range`` | element (frame ``NAME_i``) |
| ``light`` | ``sensor_msgs/msg/Illuminance`` | element (frame ``NAME_i``) |
| ``heading`` | ``sensor_msgs/msg/Imu`` (orientation only) | reading |
| ``odometry`` | ``nav_msgs/msg/Odometry`` (pose only) | reading |
| ``wheel_encoder`` | ``sensor_msgs/msg/JointState`` (position in ticks) | reading |
| ``bump`` | ``std_msgs/msg/UInt8MultiArray`` (1 pressed, 0 not) | reading |
| ``line`` | ``std_msgs/msg/Float64MultiArray`` (reflectance 0..1) | reading |

A plug-in sensor kind declares its own: a method ``ros2_mapping(self)`` on its config class
returning a :class:`SensorMapping` (or a list of them, the first the default). Message classes
are imported only when a mapping is used, so this module needs no ROS 2 installed.

>>> twist_from_powers(1.0, 1.0, wheel_base_m=0.2, max_speed_m_s=0.25)
(0.25, 0.0)
>>> powers_from_twist(0.25, 0.0, wheel_base_m=0.2, max_speed_m_s=0.25)
(1.0, 1.0)
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from subsume.schema.sensor import SensorConfig

__all__ = [
    "SensorMapping",
    "message_class",
    "powers_from_twist",
    "sensor_mappings",
    "twist_from_powers",
    "yaw_from_quaternion",
]


@dataclass(frozen=True)
class SensorMapping:
    """One way a sensor kind travels on ROS 2.

    ``fill(msg, value, cfg)`` writes a value into a fresh message (``header.stamp`` and
    ``header.frame_id`` are set by the caller); ``read(msg, cfg)`` gives the value back.
    With ``per_element`` the value is one element's and a reading is one message per
    element, told apart by ``header.frame_id`` (``NAME_0``, ``NAME_1``...).
    """

    message: str
    fill: Callable[[Any, Any, SensorConfig], None]
    read: Callable[[Any, SensorConfig], Any]
    per_element: bool = False


def message_class(name: str) -> Any:
    """The message class of ``pkg/msg/Type`` (``pkg/Type`` is taken too); ImportError,
    AttributeError or ValueError when there is none."""
    parts = name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"'{name}' is not a message type name (package/msg/Type)")
    return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])


def full_name(name: str) -> str:
    """``pkg/Type`` as ``pkg/msg/Type``."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


# Differential drive ------------------------------------------------------------------------


def twist_from_powers(
    left: float, right: float, *, wheel_base_m: float, max_speed_m_s: float
) -> tuple[float, float]:
    """Wheel powers in [-1, 1] as (linear m/s, angular rad/s): power 1 is ``max_speed_m_s``."""
    vl, vr = left * max_speed_m_s, right * max_speed_m_s
    return (vl + vr) / 2.0, (vr - vl) / wheel_base_m


def powers_from_twist(
    linear: float, angular: float, *, wheel_base_m: float, max_speed_m_s: float
) -> tuple[float, float]:
    """(linear m/s, angular rad/s) as wheel powers, each clamped to [-1, 1]."""
    half = angular * wheel_base_m / 2.0
    left = (linear - half) / max_speed_m_s
    right = (linear + half) / max_speed_m_s
    return _clamp(left), _clamp(right)


def _clamp(p: float) -> float:
    if not math.isfinite(p):
        return 0.0
    return -1.0 if p < -1.0 else 1.0 if p > 1.0 else p


# Orientation -------------------------------------------------------------------------------


def quaternion_from_yaw(msg: Any, yaw_rad: float) -> None:
    msg.x, msg.y = 0.0, 0.0
    msg.z, msg.w = math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0)


def yaw_from_quaternion(q: Any) -> float:
    """The yaw of a quaternion, radians in [-pi, pi]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


# The built-in kinds ------------------------------------------------------------------------


def _bounds(cfg: SensorConfig) -> tuple[float, float]:
    cal = getattr(cfg, "calibration", cfg)
    return float(getattr(cal, "min_m", 0.0)), float(getattr(cal, "max_m", math.inf))


def _fill_range(msg: Any, value: Any, cfg: SensorConfig) -> None:
    # INFRARED for a Sharp-like rangefinder, ULTRASOUND for a sonar (sensor_msgs/Range).
    msg.radiation_type = 0 if cfg.kind == "sonar" else 1
    msg.field_of_view = math.radians(float(getattr(cfg, "cone_deg", 5.0)))
    msg.min_range, msg.max_range = _bounds(cfg)
    msg.range = float(value)


def _read_range(msg: Any, cfg: SensorConfig) -> float:
    # Range is float32: 0.8 arrives as 0.80000001, outside the sensor's own bounds.
    lo, hi = _bounds(cfg)
    return min(max(float(msg.range), lo), hi)


def _fill_illuminance(msg: Any, value: Any, cfg: SensorConfig) -> None:
    msg.illuminance = float(value)
    msg.variance = 0.0


def _read_illuminance(msg: Any, cfg: SensorConfig) -> float:
    return float(msg.illuminance)


def _fill_imu(msg: Any, value: Any, cfg: SensorConfig) -> None:
    quaternion_from_yaw(msg.orientation, math.radians(float(value)))
    # -1 in a covariance's first cell: "not provided" (sensor_msgs/Imu).
    msg.angular_velocity_covariance[0] = -1.0
    msg.linear_acceleration_covariance[0] = -1.0


def _read_imu(msg: Any, cfg: SensorConfig) -> float:
    deg = math.degrees(yaw_from_quaternion(msg.orientation))
    return (deg + 180.0) % 360.0 - 180.0


def _fill_odometry(msg: Any, value: Any, cfg: SensorConfig) -> None:
    x, y, heading = value
    msg.child_frame_id = "base_link"
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
    quaternion_from_yaw(msg.pose.pose.orientation, float(heading))


def _read_odometry(msg: Any, cfg: SensorConfig) -> tuple[float, float, float]:
    p = msg.pose.pose
    return (float(p.position.x), float(p.position.y), yaw_from_quaternion(p.orientation))


def _fill_joint_state(msg: Any, value: Any, cfg: SensorConfig) -> None:
    msg.name = [cfg.kind]
    msg.position = [float(value)]


def _read_joint_state(msg: Any, cfg: SensorConfig) -> int:
    return round(float(msg.position[0]))


def _fill_switches(msg: Any, value: Any, cfg: SensorConfig) -> None:
    msg.data = [1 if v else 0 for v in value]


def _read_switches(msg: Any, cfg: SensorConfig) -> tuple[bool, ...]:
    return tuple(bool(v) for v in msg.data)


def _fill_floats(msg: Any, value: Any, cfg: SensorConfig) -> None:
    msg.data = [float(v) for v in value]


def _read_floats(msg: Any, cfg: SensorConfig) -> tuple[float, ...]:
    return tuple(float(v) for v in msg.data)


_RANGE = SensorMapping("sensor_msgs/msg/Range", _fill_range, _read_range, per_element=True)
_ROW = SensorMapping("std_msgs/msg/Float64MultiArray", _fill_floats, _read_floats)

#: The built-in kinds' mappings, the default first.
BUILT_IN: dict[str, tuple[SensorMapping, ...]] = {
    "rangefinder": (_RANGE, _ROW),
    "sonar": (_RANGE, _ROW),
    "light": (
        SensorMapping(
            "sensor_msgs/msg/Illuminance", _fill_illuminance, _read_illuminance, per_element=True
        ),
        _ROW,
    ),
    "heading": (SensorMapping("sensor_msgs/msg/Imu", _fill_imu, _read_imu),),
    "odometry": (SensorMapping("nav_msgs/msg/Odometry", _fill_odometry, _read_odometry),),
    "wheel_encoder": (
        SensorMapping("sensor_msgs/msg/JointState", _fill_joint_state, _read_joint_state),
    ),
    "bump": (SensorMapping("std_msgs/msg/UInt8MultiArray", _fill_switches, _read_switches),),
    "line": (_ROW,),
}


def sensor_mappings(cfg: SensorConfig) -> tuple[SensorMapping, ...]:
    """Every mapping a sensor's kind offers, the default first (empty: it has none)."""
    own = getattr(cfg, "ros2_mapping", None)
    if callable(own):
        declared = own()
        if isinstance(declared, SensorMapping):
            return (declared,)
        if isinstance(declared, Sequence):
            return tuple(m for m in declared if isinstance(m, SensorMapping))
    return BUILT_IN.get(cfg.kind, ())
