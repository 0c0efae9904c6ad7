"""A robot's topics on ROS 2: each sensor's topic and mapping, the command topics, the
namespace; a robot file's mistake in its ros2 settings is one located line (exit 2).

Names here are relative to the namespace: ``range`` is ``/robot4/range`` for robot4.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from subsume.backends.ros2.mapping import SensorMapping, full_name, message_class, sensor_mappings
from subsume.errors import ConfigError, UsageError
from subsume.suggest import did_you_mean

if TYPE_CHECKING:
    from subsume.backends.ros2.config import Ros2BackendConfig
    from subsume.schema.backend import RunContext
    from subsume.schema.robot import RobotConfig
    from subsume.schema.sensor import SensorConfig

__all__ = ["RobotTopics", "SensorTopic", "check_namespace", "robot_topics"]


@dataclass(frozen=True)
class SensorTopic:
    """One sensor on ROS 2."""

    name: str
    topic: str
    mapping: SensorMapping
    cfg: SensorConfig
    elements: int


@dataclass(frozen=True)
class RobotTopics:
    """Everything a node of this robot publishes or subscribes to, but for its reports."""

    namespace: str
    sensors: tuple[SensorTopic, ...]
    settings: Ros2BackendConfig


def check_namespace(namespace: str) -> str:
    """``robot4`` or ``/robot4`` as ``/robot4``; a name ROS 2 refuses is a usage error."""
    ns = "/" + namespace.strip("/")
    parts = ns[1:].split("/")
    ok = all(p and (p[0].isalpha() or p[0] == "_") and p.replace("_", "a").isalnum() for p in parts)
    if not ok:
        raise UsageError(
            f"'{namespace}' is not a ROS 2 namespace: use letters, digits and underscores,"
            " each part starting with a letter (robot4, lab/robot4)"
        )
    return ns


def settings_problems(
    robot: RobotConfig, settings: Ros2BackendConfig
) -> tuple[list[tuple[tuple[str | int, ...], str]], list[SensorTopic]]:
    """The ros2 settings' mistakes (field path, sentence) and the sensors' topics."""
    base = settings.settings_path(robot)
    problems: list[tuple[tuple[str | int, ...], str]] = []
    for name in settings.sensors:
        if name not in robot.sensors:
            known = ", ".join(robot.sensors) or "none"
            problems.append(
                (
                    (*base, "sensors", name),
                    f"the robot has no sensor '{name}' (its sensors: {known})"
                    + did_you_mean(name, list(robot.sensors)),
                )
            )
    sensors: list[SensorTopic] = []
    for name, cfg in robot.sensors.items():
        offered = sensor_mappings(cfg)
        override = settings.sensors.get(name)
        if not offered:
            problems.append(
                (
                    ("sensors", name),
                    f"sensor kind '{cfg.kind}' has no ROS 2 mapping; its config class can"
                    " declare one (ros2_mapping, docs/ros2.md)",
                )
            )
            continue
        mapping = offered[0]
        if override is not None and override.message is not None:
            wanted = full_name(override.message)
            found = next((m for m in offered if m.message == wanted), None)
            choices = ", ".join(m.message for m in offered)
            if found is None:
                try:
                    message_class(wanted)
                    what = f"a {cfg.kind} cannot travel as '{override.message}'"
                except (ImportError, AttributeError, ValueError):
                    what = f"unknown message type '{override.message}'"
                problems.append(
                    ((*base, "sensors", name, "message"), f"{what}: use one of {choices}")
                )
                continue
            mapping = found
        topic = override.topic if override is not None and override.topic else name
        sensors.append(SensorTopic(name, topic, mapping, cfg, cfg.elements()))
    return problems, sensors


def robot_topics(
    robot: RobotConfig, settings: Ros2BackendConfig, context: RunContext | None = None
) -> RobotTopics:
    """The robot's topics; ConfigError (located in the robot file) for a sensor the robot
    does not have or a message type its kind cannot travel as."""
    import rclpy  # noqa: F401  # a missing 'ros2' extra says so here, before anything runs

    problems, sensors = settings_problems(robot, settings)
    if problems:
        raise _located(context, problems)
    _import_messages(sensors, settings)
    namespace = (context.option("namespace") if context else None) or settings.namespace
    return RobotTopics(check_namespace(namespace or robot.robot), tuple(sensors), settings)


#: The message packages of the ``ros2`` extra (and rclpy's own rosgraph_msgs): a missing one
#: is the extra's to install (subsume.cli.OPTIONAL_MODULES says so in one line).
EXTRA_PACKAGES = frozenset(
    {"std_msgs", "sensor_msgs", "geometry_msgs", "nav_msgs", "diagnostic_msgs", "rosgraph_msgs"}
)


def _import_messages(sensors: list[SensorTopic], settings: Ros2BackendConfig) -> None:
    """Every message type a run uses, imported before anything starts: a package missing is
    one line, not a traceback from a node half made."""
    wanted = [s.mapping.message for s in sensors]
    wanted += ["std_msgs/msg/String", "diagnostic_msgs/msg/DiagnosticArray"]
    wanted += ["rosgraph_msgs/msg/Clock"]
    wanted += ["std_msgs/msg/Float64"] if settings.command == "wheels" else []
    wanted += ["geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped"]
    for name in wanted:
        try:
            message_class(name)
        except ImportError as exc:
            if (exc.name or "").split(".")[0] in EXTRA_PACKAGES:
                raise
            raise UsageError(
                f"message type '{name}' is not installed (no module '{exc.name}'): install"
                " the ROS 2 package that provides it"
            ) from None


def _located(
    context: RunContext | None, problems: list[tuple[tuple[str | int, ...], str]]
) -> ConfigError:
    path = context.robot_file if context is not None else None
    if path is not None:
        from subsume.schema.loader import read_document

        try:
            doc: Any = read_document(path)
        except ConfigError:
            doc = None
        if doc is not None:
            return ConfigError([doc.problem(loc, msg) for loc, msg in problems])
    return ConfigError([".".join(str(p) for p in loc) + f": {msg}" for loc, msg in problems])
