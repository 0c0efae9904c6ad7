"""The robot's drive: two DC motors, each through a wheel with limited traction.

Every physics step each wheel pushes the body, at the wheel, with its motor's force: its
share of ``max_force_n`` times the commanded power less the wheel's real speed over
``max_speed_m_s`` (a stalled motor pushes with the power's share of the stall force; a free
one settles at the commanded speed; a moving one with the power off brakes). Its grip also
stops the body sliding sideways, and push and grip together never exceed the wheel's share
of ``max_force_n`` (a friction circle). The robot's velocity is never set directly, so
against a rock the body stalls while the wheels are still commanded, which is the slip the
encoder must see, and it cannot tunnel through walls. The force is recomputed from the
body's real motion every step and is an external force, not a constraint: when the motors
stop, or turn the robot instead, nothing keeps pushing into an obstacle. (A tank-style
drive, a kinematic body pulling through force-limited joints, kept the solver's cached push
against a wedge for ever, motors off or not: a robot wedged between a wall and a rock could
not spin.)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from subsume.backends.sim._chipmunk import BodyAccess
from subsume.backends.sim.sensors import BodyState
from subsume.schema.robot import BodyConfig

__all__ = ["Drive"]


class Drive:
    """The commanded wheel powers, and the forces they put on the body each physics step."""

    __slots__ = (
        "_dt",
        "_get_angular_velocity",
        "_get_velocity",
        "_half_base",
        "_half_mass_per_dt",
        "_handle",
        "_inv_max_speed",
        "_left",
        "_right",
        "_set_force",
        "_set_torque",
        "_state",
        "_wheel_force",
        "_wheel_grip",
    )

    def __init__(
        self, body: BodyConfig, access: BodyAccess, state: BodyState, physics_dt_s: float
    ) -> None:
        self._handle: Any = access.handle
        self._get_velocity: Callable[[Any], Any] = access.get_velocity
        self._get_angular_velocity: Callable[[Any], float] = access.get_angular_velocity
        self._set_force: Callable[[Any, tuple[float, float]], None] = access.set_force
        self._set_torque: Callable[[Any, float], None] = access.set_torque
        self._state = state
        self._dt = physics_dt_s
        # Commanded powers, and the constants of the wheel forces.
        self._left = 0.0
        self._right = 0.0
        self._inv_max_speed = 1.0 / body.max_speed_m_s
        self._half_base = 0.5 * body.wheel_base_m
        self._wheel_force = 0.5 * body.max_force_n
        traction = body.max_force_n if body.traction_n is None else body.traction_n
        self._wheel_grip = 0.5 * traction
        self._half_mass_per_dt = 0.5 * body.mass_kg / physics_dt_s

    def set_wheels(self, left: float, right: float) -> None:
        """Command the motor powers, each clamped to [-1, 1]; NaN means 0."""
        # clamp_power written out (``x != x``: NaN): two calls of it cost about 0.4 us, as
        # much as the rest of a control iteration's motor path; tests/backends/sim checks both
        # give the same for every kind of value.
        self._left = 0.0 if left != left else 1.0 if left >= 1.0 else -1.0 if left <= -1.0 else left
        self._right = (
            0.0 if right != right else 1.0 if right >= 1.0 else -1.0 if right <= -1.0 else right
        )

    @property
    def wheels(self) -> tuple[float, float]:
        """The commanded ``(left, right)`` powers, as clamped."""
        return (self._left, self._right)

    def push(self, c: float, sn: float) -> None:
        """Set this step's wheel forces from the body's real motion (heading ``(c, sn)``), and
        turn each powered wheel's travel (``BodyState.left_wheel_m``, ``right_wheel_m``) on by
        what its surface covers in the step.

        Chipmunk clears a body's force after every step, so nothing is left over.
        """
        handle = self._handle
        vel = self._get_velocity(handle)
        vx = vel.x
        vy = vel.y
        forward = vx * c + vy * sn
        rim = self._get_angular_velocity(handle) * self._half_base
        stall = self._wheel_force
        grip = self._wheel_grip
        scale = self._inv_max_speed
        left = stall * (self._left - (forward - rim) * scale)
        right = stall * (self._right - (forward + rim) * scale)
        # Each wheel's grip stops its half of the sideways slide within the step...
        side = self._half_mass_per_dt * (vx * sn - vy * c)
        # ... and shares the wheel's traction with the push.
        left_side = right_side = side
        n = math.sqrt(left * left + side * side)
        if n > grip:
            left *= grip / n
            left_side = side * grip / n
        n = math.sqrt(right * right + side * side)
        if n > grip:
            right *= grip / n
            right_side = side * grip / n
        # The motor's force at its wheel's speed is what reaches the ground: gripping, the wheel
        # turns with the ground under it; slipping (the traction clipped the force), it spins
        # up until its motor's force falls to what the ground takes.
        s = self._state
        dt = self._dt
        s.left_wheel_m += (self._left - left / stall) / scale * dt
        s.right_wheel_m += (self._right - right / stall) / scale * dt
        along = left + right
        across = left_side + right_side
        self._set_force(handle, (along * c - across * sn, along * sn + across * c))
        self._set_torque(handle, (right - left) * self._half_base)
