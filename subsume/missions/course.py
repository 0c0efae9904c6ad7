"""The line follower's mission: go round a taped course, stay on the line, touch nothing.

The course is one of the arena's ``tape:`` lines (``tape``, an index). At every control
iteration the robot's true position is projected onto the tape's centre line; while it is
within ``track_m`` of it, the change of that projection along the tape is its progress (on
a closed tape, across the seam too); farther away nothing counts, and progress picks up
again from wherever the robot comes back, so a shortcut gains nothing.

Metrics: ``laps`` (whole laps of net progress, either way round), ``completed_lap``,
``first_lap_s``, ``progress_m`` (net progress, metres),
``on_line`` (share of iterations with the centre within ``on_line_m`` of the centre line),
``collisions`` (contacts with anything) and ``collided``.

>>> path = Polyline([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)])
>>> path.project(0.5, 0.2), path.project(1.1, 0.5)
((0.5, 0.2), (1.5, 0.1))
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field

from subsume.core.backend import BackendEvent
from subsume.errors import ConfigError
from subsume.missions.base import Metric, MetricValue, Mission, MissionConfig
from subsume.missions.explore import CONTACT_EVENTS

if TYPE_CHECKING:
    from subsume.schema.arena import ArenaConfig
    from subsume.schema.robot import RobotConfig

__all__ = ["CourseMission", "CourseMissionConfig", "Polyline"]


class CourseMissionConfig(MissionConfig):
    """Laps of a taped course, time on the line, collisions."""

    type: Literal["course"] = "course"
    tape: int = Field(0, ge=0, description="index of the arena's tape line that is the course")
    on_line_m: float = Field(
        0.05, gt=0, le=10, description="on the line: the robot's centre this near the tape's"
    )
    track_m: float = Field(
        0.5, gt=0, le=100, description="progress counts only this near the tape (detours)"
    )
    end_after_laps: int | None = Field(
        None, ge=1, description="the episode may end once this many laps are done"
    )

    def create(self, arena: ArenaConfig, robot: RobotConfig) -> Mission:
        if self.tape >= len(arena.tape):
            raise ConfigError(
                [
                    f"arena '{arena.name}': mission.tape: the course is tape {self.tape} but the"
                    f" arena has {len(arena.tape)} tape lines; add a tape: line or fix the index"
                ]
            )
        return CourseMission(self, Polyline(arena.tape[self.tape].points_m))


class Polyline:
    """A tape's centre line: where along it a point lies, and how far from it."""

    __slots__ = ("_segments", "closed", "length_m")

    def __init__(self, points: Sequence[tuple[float, float]]) -> None:
        self.closed = len(points) > 2 and tuple(points[0]) == tuple(points[-1])
        # (ax, ay, dx, dy, 1/len², length, arc length at a) per segment.
        self._segments: list[tuple[float, float, float, float, float, float, float]] = []
        along = 0.0
        for (ax, ay), (bx, by) in itertools.pairwise(points):
            dx, dy = bx - ax, by - ay
            length2 = dx * dx + dy * dy
            if length2 == 0.0:
                continue
            length = math.sqrt(length2)
            self._segments.append((ax, ay, dx, dy, 1.0 / length2, length, along))
            along += length
        self.length_m = along

    def project(self, x: float, y: float) -> tuple[float, float]:
        """``(arc length along the line, distance from it)`` of the nearest point to ``(x, y)``."""
        best_d2 = math.inf
        best_s = 0.0
        for ax, ay, dx, dy, inv2, length, along in self._segments:
            t = ((x - ax) * dx + (y - ay) * dy) * inv2
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            ex, ey = x - (ax + t * dx), y - (ay + t * dy)
            d2 = ex * ex + ey * ey
            if d2 < best_d2:
                best_d2, best_s = d2, along + t * length
        return (round(best_s, 9), round(math.sqrt(best_d2), 9))


class CourseMission(Mission):
    METRICS: ClassVar[dict[str, Metric]] = {
        "laps": Metric("count", "whole laps of net progress along the course"),
        "completed_lap": Metric("bool", "at least one lap completed"),
        "first_lap_s": Metric("seconds", "time to complete the first lap (None: none)"),
        "progress_m": Metric("number", "net progress along the course, metres"),
        "on_line": Metric("fraction", "share of iterations with the robot on the line"),
        "collisions": Metric("count", "contacts with anything"),
        "collided": Metric("bool", "touched anything at least once"),
    }
    needs_pose: ClassVar[bool] = True
    SUCCESS: ClassVar[str | None] = "completed_lap"

    def __init__(self, config: CourseMissionConfig, path: Polyline) -> None:
        self._config = config
        self._path = path
        self._along: float | None = None
        self.progress_m = 0.0
        self.iterations = 0
        self.on_line_iterations = 0
        self.collisions = 0
        self.first_lap_s: float | None = None
        # Without a number of laps to make, nothing ends the run: finished is never asked.
        self.can_finish = config.end_after_laps is not None

    @property
    def laps(self) -> int:
        length = self._path.length_m
        return 0 if length == 0.0 else math.floor(abs(self.progress_m) / length + 1e-9)

    def on_event(self, event: BackendEvent) -> None:
        if event.kind in CONTACT_EVENTS:
            self.collisions += 1

    def on_iteration(self, now: float, pose: tuple[float, float, float]) -> list[BackendEvent]:
        along, off = self._path.project(pose[0], pose[1])
        self.iterations += 1
        if off <= self._config.on_line_m:
            self.on_line_iterations += 1
        if off > self._config.track_m:
            # Off the track the anchor is dropped: a shortcut across the course gains nothing.
            self._along = None
            return []
        previous = self._along
        self._along = along
        if previous is None:
            return []
        step = along - previous
        if self._path.closed:
            step = math.remainder(step, self._path.length_m)
        laps_before = self.laps
        self.progress_m += step
        if self.laps > laps_before:
            if self.first_lap_s is None:
                self.first_lap_s = now
            return [BackendEvent(now, "lap", {"laps": self.laps})]
        return []

    def finished(self) -> bool:
        goal = self._config.end_after_laps
        return goal is not None and self.laps >= goal

    def metrics(self) -> dict[str, MetricValue]:
        return {
            "laps": self.laps,
            "completed_lap": self.laps > 0,
            "first_lap_s": None if self.first_lap_s is None else round(self.first_lap_s, 6),
            "progress_m": round(self.progress_m, 6),
            "on_line": round(self.on_line_iterations / max(1, self.iterations), 6),
            "collisions": self.collisions,
            "collided": self.collisions > 0,
        }

    def summary_line(self) -> str:
        first = "-" if self.first_lap_s is None else f"{self.first_lap_s:.1f} s"
        on_line = self.on_line_iterations / max(1, self.iterations)
        return (
            f"laps: {self.laps} (first at {first})   on the line: {on_line:.0%}"
            f"   collisions: {self.collisions}"
        )
