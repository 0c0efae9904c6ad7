"""What a mission is: a config model that builds the object scoring one run.

A mission sees every event of the run (the world's contacts and bulbs, the behaviours' own
events) and, where it asks for it, the robot's true pose at every control iteration (through
:meth:`Mission.on_iteration`, or the optional fast path :meth:`Mission.pose_scorer`); it may
end the episode and it reports its figures as a flat mapping of named :class:`Metric` values,
which ``RunResult.metrics``, ``--json``, the run summary and ``batch`` statistics carry
without knowing what they mean. In a simulated arena its config may also add a rule that the
world applies after every physics step (:meth:`MissionConfig.world_rule`: robot4's lamps).

>>> m = NoMission()
>>> m.metrics()
{}
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Literal

from subsume.core.mission import Metric, MetricValue, Mission
from subsume.schema.mission import MissionConfig, SimulatedWorld, WorldRule

if TYPE_CHECKING:
    from subsume.core.backend import BackendEvent, LivePose
    from subsume.schema.arena import ArenaConfig
    from subsume.schema.robot import RobotConfig

__all__ = [
    "Metric",
    "MetricValue",
    "Mission",
    "MissionConfig",
    "NoMission",
    "NoMissionConfig",
    "SimulatedWorld",
    "StayDetector",
    "WorldRule",
    "format_metric",
]

_NO_EVENTS: tuple[BackendEvent, ...] = ()


class NoMission(Mission):
    """Scores nothing: a run reports only the framework's own figures."""

    def metrics(self) -> dict[str, MetricValue]:
        return {}


class NoMissionConfig(MissionConfig):
    """``mission: {type: none}``: nothing is scored."""

    type: Literal["none"] = "none"

    def create(self, arena: ArenaConfig, robot: RobotConfig) -> Mission:
        return NoMission()


class StayDetector:
    """Finds the spans in which the robot stays within ``radius_m`` of one point for
    ``after_s`` or more ("trapped", "stalled").

    The point is where the span began; the robot leaving that disc starts a new span from
    where it is. One event per span, when it reaches ``after_s``.
    """

    __slots__ = ("_after", "_anchor", "_fired", "_r2", "count")

    def __init__(self, radius_m: float, after_s: float) -> None:
        self._r2 = radius_m * radius_m
        self._after = after_s
        self._anchor: tuple[float, float, float] | None = None
        self._fired = False
        self.count = 0

    def update(self, now: float, x: float, y: float) -> tuple[float, float, float] | None:
        """Feed one position; returns ``(since_s, x, y)`` of a span that just reached the limit."""
        anchor = self._anchor
        if anchor is None:
            self._anchor = (now, x, y)
            return None
        since, ax, ay = anchor
        dx, dy = x - ax, y - ay
        if dx * dx + dy * dy > self._r2:
            self._anchor = (now, x, y)
            self._fired = False
            return None
        if self._fired:
            return None
        if now - since >= self._after:
            self._fired = True
            self.count += 1
            return anchor
        return None

    def scorer(
        self,
        pose: LivePose,
        report: Callable[[float, tuple[float, float, float]], Sequence[BackendEvent]],
    ) -> Callable[[float], Sequence[BackendEvent]]:
        """:meth:`update` on a live pose, as a mission's :meth:`Mission.pose_scorer`: one call
        per iteration. ``report(now, span)`` makes the events of a span that reaches the limit.

        The same spans as :meth:`update` fed ``(now, pose.x_m, pose.y_m)``, on the same state.
        """
        r2, after = self._r2, self._after

        def score(now: float) -> Sequence[BackendEvent]:
            x = pose.x_m
            y = pose.y_m
            anchor = self._anchor
            if anchor is None:
                self._anchor = (now, x, y)
                return _NO_EVENTS
            since, ax, ay = anchor
            dx, dy = x - ax, y - ay
            if dx * dx + dy * dy > r2:
                self._anchor = (now, x, y)
                self._fired = False
                return _NO_EVENTS
            if self._fired or now - since < after:
                return _NO_EVENTS
            self._fired = True
            self.count += 1
            return report(now, anchor)

        return score


def format_metric(name: str, value: object) -> str:
    """One metric as the human summaries show it: ``bulbs reached 3``, ``trapped no``.

    >>> format_metric("coverage", 0.43751), format_metric("first_bulb_s", None)
    ('coverage 0.438', 'first bulb s -')
    """
    if isinstance(value, bool):
        shown = "yes" if value else "no"
    elif value is None:
        shown = "-"
    elif isinstance(value, float):
        shown = f"{value:.3g}"
    else:
        shown = str(value)
    return f"{name.replace('_', ' ')} {shown}"


def finite_or_none(value: float | None) -> float | None:
    """A figure as JSON can carry it: None for a missing or non-finite value."""
    return None if value is None or not math.isfinite(value) else value
