"""The ROS 2 backend's robot-file model: ``backend: {type: ros2, ...}`` (or an entry of
``backends:``, for ``run --backend ros2``). Every field has a default, so a robot runs on ROS 2
with none of them set; rclpy is imported only when a run starts."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field

from subsume.backends.base import Backend, BackendConfig, RunContext
from subsume.schema.base import StrictModel

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = ["Ros2BackendConfig", "Ros2Sensor"]


class Ros2Sensor(StrictModel):
    """One sensor's topic and message, where they differ from its kind's convention."""

    topic: str | None = Field(None, description="topic, relative to the namespace (default: NAME)")
    message: str | None = Field(
        None, description="message type (pkg/msg/Type), one its kind can travel as"
    )


class Ros2BackendConfig(BackendConfig):
    """Run as a ROS 2 node: sensors from topics, motor commands to a topic (docs/ros2.md)."""

    type: Literal["ros2"] = "ros2"
    namespace: str | None = Field(
        None, description="the robot's namespace (default: the robot's name; --namespace wins)"
    )
    node_name: str = Field("subsume", description="the node's name in the namespace")
    use_sim_time: bool = Field(
        False, description="run on /clock (a simulator's time) instead of the wall clock"
    )
    clock_topic: str = Field(
        "/clock",
        description="the topic of the time with use_sim_time (ros2-sim publishes its time"
        " there too); relative, as 'clock', it is the namespace's own",
    )
    command: Literal["twist", "twist_stamped", "wheels"] = Field(
        "twist",
        description="twist: geometry_msgs/Twist on command_topic; twist_stamped: TwistStamped;"
        " wheels: a std_msgs/Float64 power in [-1, 1] per wheel on wheel_topics",
    )
    command_topic: str = Field("cmd_vel", description="topic of twist and twist_stamped commands")
    wheel_topics: tuple[str, str] = Field(
        ("left_wheel", "right_wheel"), description="topics of the wheels' powers (command: wheels)"
    )
    sensors: dict[str, Ros2Sensor] = Field(
        default_factory=dict, description="sensor name -> its topic and message, if not NAME"
    )
    start_timeout_s: float = Field(
        10.0, gt=0, le=600, description="wall seconds to wait for /clock and each first reading"
    )

    virtual_time: ClassVar[bool] = False

    def create(self, robot: RobotConfig, context: RunContext) -> Backend:
        from subsume.backends.ros2.topics import robot_topics

        topics = robot_topics(robot, self, context)  # a mistake is refused before rclpy loads
        from subsume.backends.ros2.backend import Ros2Backend

        return Ros2Backend(robot, self, topics)

    def problems(self, robot: RobotConfig) -> list[tuple[tuple[str | int, ...], str]]:
        from subsume.backends.ros2.topics import settings_problems

        return settings_problems(robot, self)[0]

    def settings_path(self, robot: RobotConfig) -> tuple[str | int, ...]:
        """Where these settings are in the robot file: ``backend`` or ``backends.K``."""
        if robot.backend is self:
            return ("backend",)
        for k, other in enumerate(robot.backends):
            if other is self:
                return ("backends", k)
        return ("backend",)
