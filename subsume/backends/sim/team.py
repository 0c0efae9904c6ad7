"""Many robots in one simulated arena: one pymunk space, one physics step for every body.

:class:`TeamWorld` builds the arena's space once and adds one dynamic body per robot (its
own wheels, contacts, sensors and mission rule, as :class:`~subsume.backends.sim.world.World`
has for one robot). Each robot runs its own stack against its own :class:`MemberBackend`;
the team's :class:`TeamStepper` is the one stepper of the shared virtual-time loop
(:class:`TeamLoop`): when time jumps it steps the world once, for every body, then publishes
the readings each robot has due, from a heap of their next due times, so a jump costs
``log N`` per robot that has something due and nothing per robot that has not.

Robots see each other through the engine's own spatial queries: a robot's shape is in the
robot category and in a collision group of its own, and every ray a robot casts (range,
sonar) asks for the obstacles at least as tall as its mount, plus the robots when they are
(``placement.robot_height_m``), minus its own group. A touch between two robots is a
``robot_contact`` event for each (``robot``: the other), counted apart from the buckets.
"""

from __future__ import annotations

import copy
import heapq
import math
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np
import pymunk

from subsume.backends.base import BackendEvent, LivePose, SteppedBackend
from subsume.backends.sim._chipmunk import BodyAccess, fast_space_step
from subsume.backends.sim.arena import (
    COLLISION_BUCKET,
    COLLISION_LAMP,
    COLLISION_ROBOT,
    COLLISION_ROCK,
    COLLISION_WALL,
    ArenaSpace,
)
from subsume.backends.sim.backend import _Channel
from subsume.backends.sim.contacts import CONTACT_RELEASE_M, Contacts
from subsume.backends.sim.drive import Drive
from subsume.backends.sim.sensors import BodyState, SensorServices, derive_rng
from subsume.backends.sim.world import EventKind, WorldEvent
from subsume.core.signals import SignalBus
from subsume.core.vtime import Stepper, VirtualTimeLoop
from subsume.missions.base import Mission
from subsume.schema.arena import ArenaConfig
from subsume.schema.robot import BodyConfig, RobotConfig

__all__ = [
    "ROBOT_CONTACT",
    "MemberBackend",
    "RobotBody",
    "TeamLoop",
    "TeamStepper",
    "TeamWorld",
]

#: The event kind of a touch between two robots.
ROBOT_CONTACT = "robot_contact"
#: Chipmunk category of every robot shape (the arena's obstacles use the bits above it).
_ROBOT_CATEGORY = 1

Pose = tuple[float, float, float]
_NO_EVENTS: list[BackendEvent] = []


class _NoRobotSpace(ArenaSpace):
    """The arena's space without the one robot :class:`ArenaSpace` adds at the start: the
    team places its own (the start pose means nothing to a team)."""

    def _check_start_is_clear(self) -> None:
        pass

    def _add_robot(self, cfg: Any, heading: float) -> tuple[pymunk.Body, pymunk.Shape]:
        return (None, None)  # type: ignore[return-value]


class _MemberContacts(Contacts):
    """One robot's touches; the team's handlers dispatch to it by shape."""

    def __init__(
        self,
        built: ArenaSpace,
        body: pymunk.Body,
        shape: pymunk.Shape,
        radius_m: float,
        record: Callable[[EventKind, dict[str, Any]], None],
    ) -> None:
        # Not Contacts.__init__: it would register the space's handlers for this robot
        # alone; the team registers one handler per pair of kinds for every robot.
        self._robot = body
        self._robot_shape = shape
        self._shape_index = built.shape_index
        self._wall_names = built.wall_names
        self._gap_to = built.gap_to
        self._clear = radius_m + CONTACT_RELEASE_M
        self._record = record
        self.touching: set[pymunk.Shape] = set()
        self.bucket_touches = 0


class _MemberSensing(SensorServices):
    """One robot's sensor services, and the neighbours a plug-in sensor may ask for."""

    def __init__(self, robot: RobotBody, view: ArenaSpace, clock: Callable[[], float]) -> None:
        self.robot = robot  # first: a model may ask for neighbours as it is built
        super().__init__(
            view, robot.state, robot.config.sensors, robot.seed, clock, robot.contacts.angles
        )

    def neighbours(self, range_m: float) -> list[tuple[float, float]]:
        """``(distance_m, bearing_rad)`` of every other robot whose centre is within
        ``range_m`` of this one's, nearest first (bearing from the heading, + = left).

        A query of chipmunk's spatial index for the robot category, not a loop over robots.
        """
        robot = self.robot
        s = self.state
        x, y = s.x_m, s.y_m
        by_shape = robot.team._by_shape
        found: list[tuple[float, int, float]] = []
        for hit in robot.team.built.space.point_query((x, y), range_m, robot.query_filter):
            other = by_shape.get(hit.shape)
            if other is None:
                continue
            ox, oy = other.state.x_m, other.state.y_m
            d = math.hypot(ox - x, oy - y)
            if d <= range_m:
                bearing = math.remainder(math.atan2(oy - y, ox - x) - s.heading_rad, math.tau)
                found.append((d, other.index, bearing))
        found.sort()
        return [(d, b) for d, _, b in found]


class RobotBody:
    """One robot in the shared world: its body, drive, contacts, sensors and events."""

    def __init__(
        self,
        team: TeamWorld,
        index: int,
        name: str,
        config: RobotConfig,
        pose: Pose,
        seed: int,
    ) -> None:
        self.team = team
        self.index = index
        self.name = name
        self.config = config
        self.seed = seed
        built = team.built
        cfg = config.body
        x, y, heading = pose
        moment = pymunk.moment_for_circle(cfg.mass_kg, 0.0, cfg.radius_m)
        self.body = body = pymunk.Body(cfg.mass_kg, moment)
        body.position = (x, y)
        body.angle = heading
        self.shape = shape = pymunk.Circle(body, cfg.radius_m)
        shape.friction = cfg.friction
        shape.elasticity = 0.0
        shape.collision_type = COLLISION_ROBOT
        # A group of its own: its rays never hit its own body, and it collides with the rest.
        shape.filter = pymunk.ShapeFilter(group=index + 1, categories=_ROBOT_CATEGORY)
        built.space.add(body, shape)
        radius = cfg.radius_m
        #: The events not yet drained (the backend reads it every iteration).
        self.pending: list[WorldEvent] = []
        self.event_counts: Counter[str] = Counter()
        self.state = state = BodyState(x, y, heading)
        # How far a point is from this body's surface, for the others' touches to end: from
        # the state each step leaves (pymunk's position makes a vector per call).
        built.gap_to[shape] = lambda px, py: math.hypot(px - state.x_m, py - state.y_m) - radius
        state.lit_lamp = team.arena.first_lamp
        access = BodyAccess(body)
        self._handle: Any = access.handle
        self._get_position: Callable[[Any], Any] = access.get_position
        self._get_angle: Callable[[Any], float] = access.get_angle
        self.drive = drive = Drive(cfg, access, state, team.physics_dt_s)
        self.push = drive.push
        self.set_wheels: Callable[[float, float], None] = drive.set_wheels
        self.contacts = contacts = _MemberContacts(built, body, shape, radius, self.record)
        self._touching = contacts.touching
        self._release = contacts.release
        # The arena as this robot's sensors see it: its own body and radius, and rays that
        # see the other robots when they are tall enough.
        view = copy.copy(built)
        view.body_config = cfg
        view.robot, view.robot_shape = body, shape
        view.tall_filter = self._filter  # type: ignore[method-assign]
        self._team_filter = built.tall_filter
        #: What asks the spatial index for the other robots (never this one).
        self.query_filter = pymunk.ShapeFilter(group=index + 1, mask=_ROBOT_CATEGORY)
        self.sensing = _MemberSensing(self, view, lambda: team.time_s)
        self.readers = self.sensing.readers
        self._rule = team.arena.mission.world_rule(team.arena, self)

    def _filter(self, min_height_m: float) -> pymunk.ShapeFilter | None:
        static = self._team_filter(min_height_m)
        mask = 0 if static is None else static.mask
        if self.team.robot_height_m >= min_height_m:
            mask |= _ROBOT_CATEGORY
        return pymunk.ShapeFilter(group=self.index + 1, mask=mask) if mask else None

    def after_step(self) -> None:
        """The body's state after a physics step (as :meth:`World.step` does for one robot)."""
        s = self.state
        position = self._get_position(self._handle)
        x = position.x
        y = position.y
        heading = self._get_angle(self._handle)
        ch = math.cos(heading)
        sh = math.sin(heading)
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
            self._release(x, y)
        rule = self._rule
        if rule is not None:
            rule(x, y)

    # The SimulatedWorld protocol (what a mission's world rule uses).

    @property
    def lamp_positions_m(self) -> Sequence[tuple[float, float]]:
        return self.team.built.lamp_xy

    def rng(self, name: str) -> np.random.Generator:
        return derive_rng(self.seed, name)

    def record(self, kind: Any, data: dict[str, Any]) -> None:
        self.event_counts[kind] += 1
        self.pending.append(WorldEvent(self.team.time_s, kind, data))

    @property
    def pose(self) -> Pose:
        s = self.state
        return (s.x_m, s.y_m, math.remainder(s.heading_rad, math.tau))

    def touch_robot(self, other: RobotBody) -> bool:
        """A contact with ``other`` began: True when it is a new touch for this robot."""
        if other.shape in self._touching:
            return False
        self._touching.add(other.shape)
        self.record(ROBOT_CONTACT, {"robot": other.name})
        return True


class TeamWorld:
    """The arena and every robot's body, stepped one physics step at a time for all."""

    def __init__(
        self,
        arena: ArenaConfig,
        seed: int,
        *,
        physics_dt_s: float = 0.01,
        first_body: BodyConfig | None = None,
    ) -> None:
        self.arena = arena
        self.physics_dt_s = physics_dt_s
        self.robot_height_m = arena.placement.robot_height_m
        self.built = built = _NoRobotSpace(arena, first_body or BodyConfig(), seed)
        self._space_step: Callable[[float], None] = self._first_space_step
        self._steps = 0
        self.robots: list[RobotBody] = []
        self._by_shape: dict[pymunk.Shape, RobotBody] = {}
        #: Touches between two robots that began, each pair counted once.
        self.robot_contacts = 0
        space = built.space
        # One handler per pair of kinds for every robot: chipmunk keeps one per pair.
        for kind, method in (
            (COLLISION_BUCKET, Contacts._on_bucket),
            (COLLISION_WALL, Contacts._on_wall),
            (COLLISION_ROCK, Contacts._on_rock),
            (COLLISION_LAMP, Contacts._on_lamp),
        ):
            space.on_collision(COLLISION_ROBOT, kind, begin=self._dispatch(method))
        space.on_collision(COLLISION_ROBOT, COLLISION_ROBOT, begin=self._on_robots)

    def add_robot(self, name: str, config: RobotConfig, pose: Pose, seed: int) -> RobotBody:
        """Put robot ``name`` at ``pose`` (the placement has checked it is clear)."""
        robot = RobotBody(self, len(self.robots), name, config, pose, seed)
        self.robots.append(robot)
        self._by_shape[robot.shape] = robot
        return robot

    def _dispatch(
        self, method: Callable[[Contacts, pymunk.Arbiter, pymunk.Space, Any], None]
    ) -> Callable[[pymunk.Arbiter, pymunk.Space, Any], None]:
        by_shape = self._by_shape

        def begin(arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
            a, b = arbiter.shapes
            robot = by_shape.get(a) or by_shape[b]
            method(robot.contacts, arbiter, space, data)

        return begin

    def _on_robots(self, arbiter: pymunk.Arbiter, _space: pymunk.Space, _data: Any) -> None:
        a, b = (self._by_shape[s] for s in arbiter.shapes)
        first, second = (a, b) if a.index < b.index else (b, a)
        new = first.touch_robot(second)
        new = second.touch_robot(first) or new
        if new:
            self.robot_contacts += 1

    @property
    def time_s(self) -> float:
        return self._steps * self.physics_dt_s

    def step(self) -> None:
        """One physics step for every body: the wheels push, chipmunk steps, states follow."""
        robots = self.robots
        for r in robots:
            s = r.state
            r.push(s.cos_h, s.sin_h)
        self._steps += 1
        self._space_step(self.physics_dt_s)
        for r in robots:
            r.after_step()

    def step_until(self, t_s: float) -> None:
        """Step while a whole step still fits before ``t_s`` (to half a step)."""
        dt = self.physics_dt_s
        half = 0.5 * dt
        step = self.step
        while self._steps * dt + half <= t_s:
            step()

    def _first_space_step(self, dt: float) -> None:
        space = self.built.space
        space.step(dt)
        self._space_step = fast_space_step(space)

    def placed_json(self, lit_lamp: int | None) -> dict[str, Any]:
        return self.built.placed(lit_lamp).to_json()


class MemberBackend(SteppedBackend):
    """One robot of a team: the backend its own session runs on. The team's stepper
    advances the shared world; this publishes the robot's own readings."""

    kind: ClassVar[str] = "sim"
    virtual_time: ClassVar[bool] = True

    def __init__(self, stepper: TeamStepper, robot: RobotBody) -> None:
        super().__init__()
        self.stepper = stepper
        self.robot = robot
        self.config = robot.config
        self._channels: list[_Channel] = []
        self._soonest = math.inf
        self._open = False
        self.arena_file: str | None = None

    def attach(self, bus: SignalBus) -> None:
        super().attach(bus)
        self._channels = []
        for name, cfg in self.config.sensors.items():
            convert = cfg.converter(self.config.body)
            self._channels.append(_Channel(bus[name], 1.0 / cfg.rate_hz, convert))

    async def open(self) -> None:
        t0 = self.stepper.t0
        for ch in self._channels:
            ch.read = self.robot.readers[ch.name]
            ch.count = 0
            ch.due = t0
        self._open = True
        self.publish_due(self.stepper.now)
        self.stepper.schedule(self)

    def publish_due(self, t: float) -> float:
        """Publish every reading due by ``t`` (the world is already stepped to ``t``); the
        time the next one is due."""
        limit = t + 1e-9
        soonest = math.inf
        t0 = self.stepper.t0
        for ch in self._channels:
            due = ch.due
            if due <= limit:
                ch.publish(ch.convert(ch.read()), t)
                count = ch.count = ch.count + 1
                due = ch.due = t0 + count * ch.period_s
            if due < soonest:
                soonest = due
        self._soonest = soonest
        return soonest

    @property
    def is_open(self) -> bool:
        return self._open

    def next_event_time(self) -> float:
        return self._soonest

    def advance_to(self, t: float) -> None:
        self.stepper.advance_to(t)

    def set_motors(self, left: float, right: float) -> None:
        self.last_motors = (left, right)
        self.robot.set_wheels(left, right)

    async def close(self) -> None:
        self.stop_motors()
        self._open = False
        self._soonest = math.inf

    def mission(self) -> Mission | None:
        return self.stepper.world.arena.mission.create(self.stepper.world.arena, self.config)

    def drain_events(self) -> list[BackendEvent]:
        pending = self.robot.pending
        if not pending:
            return _NO_EVENTS
        t0 = self.stepper.t0
        events = [BackendEvent(t0 + e.time_s, e.kind, e.data) for e in pending]
        pending.clear()
        return events

    def pose(self) -> Pose | None:
        return self.robot.pose

    def live_pose(self) -> LivePose | None:
        return self.robot.state

    def summary(self) -> dict[str, Any]:
        return {
            "distance_m": round(self.robot.state.travel_m, 4),
            "arena": self.stepper.world.arena.name,
        }

    def header(self) -> dict[str, Any]:
        world = self.stepper.world
        placed = world.placed_json(world.arena.first_lamp)
        x, y, heading = self.stepper.start_poses[self.robot.index]
        placed["start"] = {"x_m": x, "y_m": y, "heading_rad": heading}
        out: dict[str, Any] = {
            "type": self.kind,
            "physics_dt_s": world.physics_dt_s,
            "arena": placed,
        }
        if self.arena_file is not None:
            out["arena_file"] = self.arena_file
        return out


class TeamStepper(Stepper):
    """The loop's one stepper for a team: the world once per jump, then the readings of the
    robots that have some due, soonest first and, at one time, in placement order.

    The robots due at one time are one list (a team of one robot file is due all at once):
    a jump costs a step along it per robot, not a heap's ``log N``."""

    def __init__(self, world: TeamWorld) -> None:
        self.world = world
        self.t0 = 0.0
        self.now = 0.0
        self.members: list[MemberBackend] = []
        self.start_poses: list[Pose] = [r.pose for r in world.robots]
        #: Each due time's robots (their indices), and the due times, soonest first.
        self._due: dict[float, list[int]] = {}
        self._times: list[float] = []

    def member(self, robot: RobotBody) -> MemberBackend:
        backend = MemberBackend(self, robot)
        self.members.append(backend)
        return backend

    def schedule(self, member: MemberBackend) -> None:
        self._add(member.next_event_time(), member.robot.index)

    def _add(self, due: float, index: int) -> None:
        robots = self._due.get(due)
        if robots is None:
            self._due[due] = [index]
            heapq.heappush(self._times, due)
        else:
            robots.append(index)

    def next_event_time(self) -> float:
        times = self._times
        return times[0] if times else math.inf

    def advance_to(self, t: float) -> None:
        self.world.step_until(t - self.t0)
        self.now = t
        times, due, add = self._times, self._due, self._add
        limit = t + 1e-9
        members = self.members
        pop = heapq.heappop
        while times and times[0] <= limit:
            robots = due.pop(pop(times))
            robots.sort()  # in placement order (added in it, but for robots from two times)
            for index in robots:
                member = members[index]
                if not member.is_open:
                    continue  # its run ended: its body stays, an obstacle with its motors off
                add(member.publish_due(t), index)


class TeamLoop(VirtualTimeLoop):
    """The virtual-time loop of a team: its stepper is the team's, whatever each robot's
    run asks (every run installs its own backend as the stepper, and removes it at its end:
    here the team's stays for all of them)."""

    def __init__(self, stepper: TeamStepper, *, pace: float | None = None) -> None:
        super().__init__(pace=pace)
        super().set_stepper(stepper)

    def set_stepper(self, stepper: Stepper | None) -> None:
        pass
