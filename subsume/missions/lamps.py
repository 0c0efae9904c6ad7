"""robot4's mission: reach the lit bulb (and the next), never touch a bucket, do not get trapped.

Metrics: ``bulbs_reached``, ``reached_bulb``, ``first_bulb_s``, ``bucket_contacts``,
``touched_bucket``, ``stuck_events`` (the slip recovery layer's ``stuck`` events),
``trapped_events`` and ``trapped``: the robot stayed within ``trapped_radius_m`` of one point
for ``trapped_after_s`` or more (each such span is also a ``trapped`` run event).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field

from subsume.backends.base import BackendEvent
from subsume.missions.base import Metric, MetricValue, Mission, MissionConfig, StayDetector

if TYPE_CHECKING:
    from subsume.backends.base import LivePose
    from subsume.config.arena import ArenaConfig
    from subsume.config.robot import RobotConfig

__all__ = ["LampsMission", "LampsMissionConfig"]


class LampsMissionConfig(MissionConfig):
    """Bulbs reached and buckets touched; ``end_after_bulbs`` comes from the arena."""

    type: Literal["lamps"] = "lamps"
    trapped_radius_m: float = Field(
        0.35, gt=0, le=100, description="trapped: staying within this distance of one point"
    )
    trapped_after_s: float = Field(60.0, gt=0, le=1e6, description="... for this long")

    def create(self, arena: ArenaConfig, robot: RobotConfig) -> Mission:
        return LampsMission(self, arena.end_after_bulbs)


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
