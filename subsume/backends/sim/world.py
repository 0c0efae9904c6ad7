"""The simulated world: one arena, the robot's body and its sensors, stepped one step at a time.

A facade over the simulator's parts, each in its own module: :mod:`~subsume.backends.sim.arena`
builds the pymunk space for the seed, :mod:`~subsume.backends.sim.drive` pushes the body with
its wheels, :mod:`~subsume.backends.sim.contacts` turns collisions into touches and
:mod:`~subsume.backends.sim.sensors` serves the sensor models. The world steps them in a
fixed order and keeps the events they record. What the arena's mission adds to every step
(robot4's lamps: :class:`subsume.missions.lamps.LampRound`) comes from its config's
:meth:`~subsume.missions.base.MissionConfig.world_rule`; the world itself never ends a run.

>>> from subsume.schema.arena import ArenaConfig, Lamp
>>> from subsume.schema.robot import BodyConfig
>>> world = World(ArenaConfig(name="demo", lamps=[Lamp(position_m=(2.5, 2.5))]), BodyConfig(),
...               {}, seed=1)
>>> world.set_wheels(1.0, 1.0)
>>> world.step_until(2.0)
>>> round(world.pose[0], 1)
0.8
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from subsume.backends.sim._chipmunk import BodyAccess, fast_space_step
from subsume.backends.sim.arena import ArenaSpace
from subsume.backends.sim.contacts import Contacts
from subsume.backends.sim.drive import Drive
from subsume.backends.sim.sensors import BodyState, Reader, SensorServices, derive_rng
from subsume.schema.arena import ArenaConfig
from subsume.schema.placed import PlacedArena
from subsume.schema.robot import BodyConfig
from subsume.schema.sensor import SensorConfig, SimSensor

__all__ = ["EventKind", "SensorConfigs", "World", "WorldEvent", "derive_rng"]

EventKind = Literal[
    "bulb_reached",
    "bucket_contact",
    "wall_contact",
    "rock_contact",
    "lamp_contact",
    "robot_contact",
]
SensorConfigs = Mapping[str, SensorConfig]


@dataclass(frozen=True, slots=True)
class WorldEvent:
    """Something that happened in the arena, at simulated time ``time_s``."""

    time_s: float
    kind: EventKind
    data: dict[str, Any] = field(default_factory=dict)


class World:
    """The arena, the robot's body and its sensors, stepped one physics step at a time."""

    def __init__(
        self,
        arena: ArenaConfig,
        body: BodyConfig,
        sensors: SensorConfigs,
        seed: int,
        physics_dt_s: float = 0.01,
    ) -> None:
        if not physics_dt_s > 0:
            raise ValueError(f"physics_dt_s must be positive, not {physics_dt_s}")
        self.arena = arena
        self.body_config = body
        self._dt = physics_dt_s
        self._steps = 0
        #: The events not yet drained, oldest first: always this one list, so that a reader
        #: can hold it and test it for emptiness at no cost (read it; never modify it).
        self.pending: list[WorldEvent] = []
        #: How many events of each kind were recorded so far, drained or not.
        self.event_counts: Counter[str] = Counter()
        self._seed = seed

        self._built = built = ArenaSpace(arena, body, seed)
        self._space_step: Callable[[float], None] = self._first_space_step
        self._contacts = contacts = Contacts(built, self.record)
        self._touching = contacts.touching
        self._release_touches = contacts.release

        self._state = state = BodyState(arena.start.x_m, arena.start.y_m, built.start_heading)
        state.lit_lamp = arena.first_lamp

        access = BodyAccess(built.robot)
        self._body_handle: Any = access.handle
        self._get_position: Callable[[Any], Any] = access.get_position
        self._get_angle: Callable[[Any], float] = access.get_angle
        self.drive = drive = Drive(body, access, state, physics_dt_s)
        self._push = drive.push
        #: Command the motor powers, each clamped to [-1, 1]; NaN means 0 (the drive's own
        #: method, bound here: it is called at every control iteration).
        self.set_wheels: Callable[[float, float], None] = drive.set_wheels
        self._sensing = SensorServices(
            built, state, sensors, seed, lambda: self.time_s, contacts.angles
        )
        self._readers = self._sensing.readers
        # Last: the rule is given the whole world, as it stands before the first step.
        self._rule = arena.mission.world_rule(arena, self)

    # Time and control -----------------------------------------------------------------------

    @property
    def physics_dt_s(self) -> float:
        return self._dt

    @property
    def time_s(self) -> float:
        """Simulated time: steps times the step, so it never drifts by summing."""
        return self._steps * self._dt

    @property
    def wheels(self) -> tuple[float, float]:
        """The commanded ``(left, right)`` powers, as clamped."""
        return self.drive.wheels

    def step(self) -> None:
        """Advance one physics step: the wheels push, chipmunk steps (contacts record
        themselves), the body's state follows, touches end, then the mission's rule runs."""
        s = self._state
        self._push(s.cos_h, s.sin_h)
        self._steps += 1
        self._space_step(self._dt)

        position = self._get_position(self._body_handle)
        x = position.x
        y = position.y
        heading = self._get_angle(self._body_handle)
        ch = math.cos(heading)
        sh = math.sin(heading)
        # The passive wheel rolls along the heading halfway through the step: the bisector of
        # the old and new heading vectors points there.
        mx = s.cos_h + ch
        my = s.sin_h + sh
        norm = math.sqrt(mx * mx + my * my)
        if norm > 1e-9:
            s.travel_m += ((x - s.x_m) * mx + (y - s.y_m) * my) / norm
        s.x_m = x
        s.y_m = y
        s.heading_rad = heading
        s.cos_h = ch
        s.sin_h = sh
        if self._touching:
            self._release_touches(x, y)
        rule = self._rule
        if rule is not None:
            rule(x, y)

    def step_until(self, t_s: float) -> None:
        """Step while a whole step still fits before ``t_s`` (to half a step)."""
        half = 0.5 * self._dt
        step = self.step
        while self._steps * self._dt + half <= t_s:
            step()

    def _first_space_step(self, dt: float) -> None:
        # The first step goes through pymunk (it checks every body's mass once); later steps
        # call chipmunk directly (see _chipmunk). About 12% of a run.
        space = self._built.space
        space.step(dt)
        self._space_step = fast_space_step(space)

    # Observations ---------------------------------------------------------------------------

    def read_raw(self, sensor_name: str) -> tuple[int, ...]:
        """The raw readings the hardware would send: ADC counts, ``(tick_count,)``, or
        ``(left, right)`` switch states (0 or 1) for a bumper."""
        try:
            reader = self._readers[sensor_name]
        except KeyError:
            return self.reader(sensor_name)()  # raises the KeyError that names the sensors
        return reader()

    def reader(self, sensor_name: str) -> Reader:
        """The function behind :meth:`read_raw` for one sensor, for a caller that reads it
        often (the sim backend binds each sensor's once per run)."""
        try:
            return self._readers[sensor_name]
        except KeyError:
            known = ", ".join(sorted(self._readers)) or "none"
            raise KeyError(f"no sensor named '{sensor_name}' (sensors: {known})") from None

    def sensor_model(self, sensor_name: str) -> SimSensor:
        """The model behind a sensor, for its noise-free values (``intensities``, ``distances``)."""
        return self._sensing.models[sensor_name]

    @property
    def sensing(self) -> SensorServices:
        """What the sensor models read the world through (the ``SimWorld`` protocol)."""
        return self._sensing

    @property
    def state(self) -> BodyState:
        """The body's state after the latest step, updated in place (a live pose)."""
        return self._state

    @property
    def pose(self) -> tuple[float, float, float]:
        """``(x_m, y_m, heading_rad)``, the heading in [-pi, pi]."""
        s = self._state
        return (s.x_m, s.y_m, math.remainder(s.heading_rad, math.tau))

    @property
    def velocity(self) -> tuple[float, float]:
        """The body's actual ``(forward_m_s, angular_rad_s)``."""
        robot = self._built.robot
        vx, vy = robot.velocity
        s = self._state
        return (vx * s.cos_h + vy * s.sin_h, robot.angular_velocity)

    @property
    def travel_m(self) -> float:
        """Signed distance the body has really moved along its heading."""
        return self._state.travel_m

    @property
    def lit_lamp(self) -> int | None:
        return self._state.lit_lamp

    @property
    def lamp_positions_m(self) -> Sequence[tuple[float, float]]:
        """Each lamp's centre as placed for this seed."""
        return self._built.lamp_xy

    @property
    def lamps_reached(self) -> int:
        """``bulb_reached`` events so far (what a mission scores them as is its business)."""
        return self.event_counts["bulb_reached"]

    @property
    def bucket_touches(self) -> int:
        """``bucket_contact`` events so far."""
        return self.event_counts["bucket_contact"]

    def rng(self, name: str) -> np.random.Generator:
        """A seeded generator for ``name``: the same seed and name give the same stream."""
        return derive_rng(self._seed, name)

    @property
    def has_events(self) -> bool:
        """Whether anything happened since the previous drain (cheap to ask every iteration)."""
        return bool(self.pending)

    def drain_events(self) -> list[WorldEvent]:
        """The events since the previous drain, oldest first (a new list; ``pending`` empties)."""
        events = self.pending[:]
        self.pending.clear()
        return events

    def snapshot(self) -> dict[str, Any]:
        """The arena as placed for this seed, in plain JSON-ready types, for plots and traces."""
        return self.placed().to_json()

    def placed(self) -> PlacedArena:
        """The arena as placed for this seed (see :mod:`subsume.schema.placed`)."""
        return self._built.placed(self._state.lit_lamp)

    def record(self, kind: EventKind, data: dict[str, Any]) -> None:
        """Record an event at the current simulated time (the contacts', the mission rule's)."""
        self.event_counts[kind] += 1
        self.pending.append(WorldEvent(self.time_s, kind, data))
