"""Beside a planner (Nav2): its velocity command as a sensor, and a layer that passes it on.

A planner's controller publishes ``geometry_msgs/Twist`` (Nav2: ``cmd_vel``, or
``cmd_vel_nav`` before its velocity smoother). With subsume between it and the base, the
planner's command is one more sensor of the robot, of kind ``velocity_command``: its value
is ``(linear m/s, angular rad/s)``. A low layer of type ``follow_velocity`` proposes the
wheel powers of that command while it is fresh; the layers above it (bump escape, proximity
avoidance, slip recovery) override it when they must, and subsume's own ``cmd_vel`` goes to
the base. See docs/ros2.md, "Beside Nav2".

>>> VelocityCommandConfig(kind="velocity_command").check_value((0.1, -0.5))
>>> VelocityCommandConfig(kind="velocity_command").initial_value()
(0.0, 0.0)
"""

from __future__ import annotations

import asyncio
import math
from typing import Any, Literal

from pydantic import Field

from subsume.backends.ros2.mapping import SensorMapping, powers_from_twist
from subsume.core.behaviour import Behaviour, Moment
from subsume.core.registry import register
from subsume.errors import UsageError
from subsume.schema.base import StrictModel
from subsume.schema.sensor import SensorConfig, SensorView, SimSensor, SimWorld

__all__ = ["FollowVelocity", "FollowVelocityParams", "VelocityCommandConfig"]


def _fill_twist(msg: Any, value: Any, cfg: SensorConfig) -> None:
    twist = getattr(msg, "twist", msg)  # TwistStamped holds its Twist in .twist
    twist.linear.x, twist.angular.z = float(value[0]), float(value[1])


def _read_twist(msg: Any, cfg: SensorConfig) -> tuple[float, float]:
    twist = getattr(msg, "twist", msg)
    return float(twist.linear.x), float(twist.angular.z)


class VelocityCommandConfig(SensorConfig):
    """Another node's velocity command (a planner's ``cmd_vel``): ``(linear, angular)``.

    It has no simulator model: it comes from ROS 2 only (``--backend ros2``).
    """

    kind: Literal["velocity_command"]

    def initial_value(self) -> tuple[float, float]:
        return (0.0, 0.0)

    def check_value(self, value: Any) -> str | None:
        if (
            isinstance(value, tuple)
            and len(value) == 2
            and all(isinstance(v, float) and math.isfinite(v) for v in value)
        ):
            return None
        return "a (linear m/s, angular rad/s) pair of finite floats"

    def ros2_mapping(self) -> list[SensorMapping]:
        """``geometry_msgs/Twist`` (Nav2's own), or ``TwistStamped`` (Jazzy's option)."""
        return [
            SensorMapping("geometry_msgs/msg/Twist", _fill_twist, _read_twist),
            SensorMapping("geometry_msgs/msg/TwistStamped", _fill_twist, _read_twist),
        ]

    def view(self, body_radius_m: float) -> SensorView:
        return SensorView(poses=(), unit="m/s, rad/s")

    def sim_model(self, name: str, world: SimWorld) -> SimSensor:
        raise UsageError(
            f"sensor '{name}' is a velocity_command, which comes from another ROS 2 node"
            " only: run the robot with --backend ros2"
        )


class FollowVelocityParams(StrictModel):
    wheel_base_m: float = Field(gt=0, description="the body's wheel base (body.wheel_base_m)")
    max_speed_m_s: float = Field(
        gt=0, description="the body's top speed, power 1 (body.max_speed_m_s)"
    )


@register("follow_velocity")
class FollowVelocity(Behaviour[FollowVelocityParams]):
    """Proposes the wheel powers of its ``command`` input (a ``velocity_command`` sensor)
    at every reading, and releases when no reading came for the sensor's staleness limit:
    the planner stopped talking, the layers below (or a stop) take over."""

    Params = FollowVelocityParams
    INPUTS = ("command",)

    @classmethod
    def explain(cls, params: FollowVelocityParams, moment: Moment) -> str:
        return "passes the planner's velocity command on while it is fresh"

    async def run(self) -> None:
        p = self.params
        command = self.inputs.command
        while True:
            # asyncio.wait, not wait_for: the reading's future is every waiter's, never cancel it.
            reading = command.next()
            done, _ = await asyncio.wait((reading,), timeout=command.stale_after_s)
            if not done:
                self.release()
                continue
            linear, angular = reading.result()
            self.propose(
                powers_from_twist(
                    linear, angular, wheel_base_m=p.wheel_base_m, max_speed_m_s=p.max_speed_m_s
                )
            )
