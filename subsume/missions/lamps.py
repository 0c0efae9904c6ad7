"""robot4's mission: reach the lit bulb (and the next), never touch a bucket, do not get trapped.

The mission owns the lamps' schedule too: in a simulated arena its world rule
(:class:`LampRound`) finds the robot reaching the lit bulb at every physics step, records
``bulb_reached`` and lights the next lamp (:class:`LampSchedule`, the arena's ``next_lamp``).
In an arena with another mission the first lamp stays lit and nothing is reached.

Metrics: ``bulbs_reached``, ``reached_bulb``, ``first_bulb_s``, ``bucket_contacts``,
``touched_bucket``, ``stuck_events`` (the slip recovery layer's ``stuck`` events),
``trapped_events`` and ``trapped``: the robot stayed within ``trapped_radius_m`` of one point
for ``trapped_after_s`` or more (each such span is also a ``trapped`` run event).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field

from subsume.core.backend import BackendEvent
from subsume.missions.base import (
    Metric,
    MetricValue,
    Mission,
    MissionConfig,
    SimulatedWorld,
    StayDetector,
    WorldRule,
)

if TYPE_CHECKING:
    import numpy as np

    from subsume.core.backend import LivePose
    from subsume.schema.arena import ArenaConfig
    from subsume.schema.robot import RobotConfig

__all__ = ["LampRound", "LampSchedule", "LampsMission", "LampsMissionConfig"]

#: The seeded stream the ``random`` schedule draws from; named when it was the world's own,
#: and kept, so that a seed lights the same lamps as it always has.
SCHEDULE_STREAM = "world"


class LampsMissionConfig(MissionConfig):
    """Bulbs reached and buckets touched; ``end_after_bulbs`` comes from the arena."""

    type: Literal["lamps"] = "lamps"
    trapped_radius_m: float = Field(
        0.35, gt=0, le=100, description="trapped: staying within this distance of one point"
    )
    trapped_after_s: float = Field(60.0, gt=0, le=1e6, description="... for this long")

    def create(self, arena: ArenaConfig, robot: RobotConfig) -> Mission:
        return LampsMission(self, arena.end_after_bulbs)

    def world_rule(self, arena: ArenaConfig, world: SimulatedWorld) -> WorldRule:
        return LampRound(arena, world).after_step


class LampSchedule:
    """Which lamp lights after the lit one is reached.

    ``sequential`` takes the next index; ``random`` any other lamp; ``nearest`` and
    ``farthest`` measure from the lamp just reached and choose among the lamps not yet lit in
    this round, so that every lamp gets its turn before one repeats. The lamp just reached is
    never chosen again unless it is the only one.

    >>> import numpy as np
    >>> schedule = LampSchedule("sequential", [(0, 0), (1, 0), (2, 0)], 0, np.random.default_rng())
    >>> [schedule.after(i) for i in (0, 1, 2)]
    [1, 2, 0]
    """

    def __init__(
        self,
        policy: Literal["sequential", "random", "nearest", "farthest"],
        positions_m: Sequence[tuple[float, float]],
        first: int,
        rng: np.random.Generator,
    ) -> None:
        self._policy = policy
        self._positions = list(positions_m)
        self._rng = rng
        self._lit_this_round = {first}

    def after(self, current: int) -> int:
        count = len(self._positions)
        if count == 1:
            return current
        if self._policy == "sequential":
            return (current + 1) % count
        others = [i for i in range(count) if i != current]
        if self._policy == "random":
            return others[int(self._rng.integers(len(others)))]
        fresh = [i for i in others if i not in self._lit_this_round]
        if not fresh:
            self._lit_this_round = {current}
            fresh = others
        cx, cy = self._positions[current]

        def distance(i: int) -> float:
            x, y = self._positions[i]
            return math.hypot(x - cx, y - cy)

        pick = min if self._policy == "nearest" else max
        chosen = pick(fresh, key=distance)
        self._lit_this_round.add(chosen)
        return chosen


class LampRound:
    """The lamps of one simulated world: reaching the lit bulb lights the next.

    A bulb is reached when the robot's centre comes within the arena's ``reach_radius_m``, and
    counts only on entering, not while the robot stays inside; each reach is a
    ``bulb_reached`` event (``lamp``, ``next``, ``count``) and lights the schedule's next.
    """

    __slots__ = ("_armed", "_lamp_xy", "_reach2", "_record", "_schedule", "_state", "reached")

    def __init__(self, arena: ArenaConfig, world: SimulatedWorld) -> None:
        self._lamp_xy = list(world.lamp_positions_m)
        self._state = world.state
        self._record = world.record
        self._reach2 = arena.reach_radius_m**2
        self._schedule = LampSchedule(
            arena.next_lamp, self._lamp_xy, arena.first_lamp, world.rng(SCHEDULE_STREAM)
        )
        #: Lit bulbs reached so far.
        self.reached = 0
        lit = self._state.lit_lamp
        self._armed = lit is None or not self._inside(lit)

    def after_step(self, x: float, y: float) -> None:
        """The world rule: called after each physics step with the robot's centre."""
        lit = self._state.lit_lamp
        if lit is not None:
            lx, ly = self._lamp_xy[lit]
            dx = lx - x
            dy = ly - y
            if dx * dx + dy * dy <= self._reach2:
                if self._armed:
                    self._reach(lit)
            elif not self._armed:
                self._armed = True

    def _inside(self, lamp: int) -> bool:
        lx, ly = self._lamp_xy[lamp]
        s = self._state
        return (lx - s.x_m) ** 2 + (ly - s.y_m) ** 2 <= self._reach2

    def _reach(self, lamp: int) -> None:
        self.reached += 1
        nxt = self._schedule.after(lamp)
        self._state.lit_lamp = nxt
        self._armed = not self._inside(nxt)
        self._record("bulb_reached", {"lamp": lamp, "next": nxt, "count": self.reached})


class LampsMission(Mission):
    METRICS: ClassVar[dict[str, Metric]] = {
        "bulbs_reached": Metric("count", "lit bulbs reached"),
        "reached_bulb": Metric("bool", "at least one bulb reached"),
        "first_bulb_s": Metric("seconds", "time to the first bulb (None: none reached)"),
        "bucket_contacts": Metric("count", "touches of a bucket"),
        "touched_bucket": Metric("bool", "a bucket was touched"),
        "stuck_events": Metric("count", "times the slip recovery layer found the robot stuck"),
        "trapped_events": Metric("count", "spans trapped in one small disc"),
        "trapped": Metric("bool", "trapped at least once"),
    }
    needs_pose: ClassVar[bool] = True
    SUCCESS: ClassVar[str | None] = "reached_bulb"
    #: ``batch --json`` keys from before metrics were generic (docs/batch.md).
    SUMMARY_ALIASES: ClassVar[dict[str, tuple[str, str]]] = {
        "median_first_bulb_s": ("first_bulb_s", "p50"),
        "bucket_contact_episodes": ("touched_bucket", "true"),
        "bucket_contact_rate": ("touched_bucket", "rate"),
        "bucket_contact_ci95": ("touched_bucket", "ci95"),
        "mean_bulbs": ("bulbs_reached", "mean"),
        "mean_stuck_events": ("stuck_events", "mean"),
    }

    def __init__(self, config: LampsMissionConfig, end_after_bulbs: int | None) -> None:
        self._end_after = end_after_bulbs
        self._trap = StayDetector(config.trapped_radius_m, config.trapped_after_s)
        self._config = config
        self.bulbs = 0
        self.buckets = 0
        self.stuck = 0
        self.first_bulb_s: float | None = None
        # Without a number of bulbs to reach, nothing ends the run: finished is never asked.
        self.can_finish = end_after_bulbs is not None

    def on_event(self, event: BackendEvent) -> None:
        kind = event.kind
        if kind == "bulb_reached":
            self.bulbs += 1
            if self.first_bulb_s is None:
                self.first_bulb_s = event.time_s
        elif kind == "bucket_contact":
            self.buckets += 1
        elif kind == "stuck":
            self.stuck += 1

    def on_iteration(self, now: float, pose: tuple[float, float, float]) -> list[BackendEvent]:
        span = self._trap.update(now, pose[0], pose[1])
        return [] if span is None else self._trapped(now, span)

    def pose_scorer(self, pose: LivePose) -> Callable[[float], Sequence[BackendEvent]]:
        # on_iteration without the pose tuple: one call per iteration instead of five.
        return self._trap.scorer(pose, self._trapped)

    def _trapped(self, now: float, span: tuple[float, float, float]) -> list[BackendEvent]:
        since, x, y = span
        return [
            BackendEvent(
                now,
                "trapped",
                {
                    "since_s": round(since, 6),
                    "around_m": [round(x, 4), round(y, 4)],
                    "radius_m": self._config.trapped_radius_m,
                },
            )
        ]

    def finished(self) -> bool:
        return self._end_after is not None and self.bulbs >= self._end_after

    def metrics(self) -> dict[str, MetricValue]:
        return {
            "bulbs_reached": self.bulbs,
            "reached_bulb": self.bulbs > 0,
            "first_bulb_s": None if self.first_bulb_s is None else round(self.first_bulb_s, 6),
            "bucket_contacts": self.buckets,
            "touched_bucket": self.buckets > 0,
            "stuck_events": self.stuck,
            "trapped_events": self._trap.count,
            "trapped": self._trap.count > 0,
        }

    def summary_line(self) -> str:
        first = "-" if self.first_bulb_s is None else f"{self.first_bulb_s:.1f} s"
        return (
            f"bulbs reached: {self.bulbs} (first at {first})   bucket contacts: {self.buckets}"
            f"   stuck events: {self.stuck}   trapped: {self._trap.count}"
        )
