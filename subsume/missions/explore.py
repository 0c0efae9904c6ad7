"""The wall follower's mission: visit every room, cover the floor, do not stall.

The arena names its rooms (rectangles); the floor is cut into ``cell_m`` squares. Metrics:
``rooms_visited``, ``all_rooms``, ``coverage`` (share of cells the robot's centre entered),
``stalls`` (spans of ``stall_after_s`` within ``stall_radius_m`` of one point) and
``collisions`` (contacts with anything).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field, model_validator

from subsume.core.backend import BackendEvent
from subsume.missions.base import Metric, MetricValue, Mission, MissionConfig, StayDetector
from subsume.schema.base import StrictModel

if TYPE_CHECKING:
    from subsume.schema.arena import ArenaConfig
    from subsume.schema.robot import RobotConfig

__all__ = ["ExploreMission", "ExploreMissionConfig", "Room"]

#: The kinds of contact event the simulator records.
CONTACT_EVENTS = frozenset({"bucket_contact", "wall_contact", "rock_contact", "lamp_contact"})


class Room(StrictModel):
    """A named rectangle of the floor, from one corner to the opposite one."""

    name: str
    from_m: tuple[float, float]
    to_m: tuple[float, float]

    @model_validator(mode="after")
    def _has_area(self) -> Room:
        if self.from_m[0] == self.to_m[0] or self.from_m[1] == self.to_m[1]:
            raise ValueError("a room needs two corners that differ in x and in y")
        return self

    def contains(self, x: float, y: float) -> bool:
        (x0, y0), (x1, y1) = self.from_m, self.to_m
        return min(x0, x1) <= x < max(x0, x1) and min(y0, y1) <= y < max(y0, y1)


class ExploreMissionConfig(MissionConfig):
    """Rooms to visit and the floor to cover."""

    type: Literal["explore"] = "explore"
    rooms: list[Room] = Field(default_factory=list, description="the rooms to visit")
    # At least 5 cm: a 100 m arena is then 2000 x 2000 cells, not more.
    cell_m: float = Field(0.25, ge=0.05, le=10, description="side of a floor cell for coverage")
    stall_radius_m: float = Field(0.15, gt=0, le=100, description="stalled: within this of...")
    stall_after_s: float = Field(10.0, gt=0, le=1e6, description="... one point for this long")

    def create(self, arena: ArenaConfig, robot: RobotConfig) -> Mission:
        return ExploreMission(self, arena.size_m)


class ExploreMission(Mission):
    METRICS: ClassVar[dict[str, Metric]] = {
        "rooms_visited": Metric("count", "rooms the robot's centre entered"),
        "all_rooms": Metric("bool", "every room visited"),
        "coverage": Metric("fraction", "share of floor cells entered"),
        "stalls": Metric("count", "spans stalled in one place"),
        "collisions": Metric("count", "contacts with anything"),
    }
    needs_pose: ClassVar[bool] = True
    SUCCESS: ClassVar[str | None] = "all_rooms"

    def __init__(self, config: ExploreMissionConfig, size_m: tuple[float, float]) -> None:
        self._rooms = config.rooms
        self._cell = config.cell_m
        self._cells_total = max(1, round(size_m[0] / self._cell) * round(size_m[1] / self._cell))
        self._stall = StayDetector(config.stall_radius_m, config.stall_after_s)
        self.cells: set[tuple[int, int]] = set()
        self.visited: set[str] = set()
        self.collisions = 0

    def on_event(self, event: BackendEvent) -> None:
        if event.kind in CONTACT_EVENTS:
            self.collisions += 1

    def on_iteration(self, now: float, pose: tuple[float, float, float]) -> list[BackendEvent]:
        x, y, _ = pose
        cell = self._cell
        self.cells.add((int(x // cell), int(y // cell)))
        for room in self._rooms:
            if room.name not in self.visited and room.contains(x, y):
                self.visited.add(room.name)
        if self._stall.update(now, x, y) is not None:
            return [BackendEvent(now, "stalled", {"around_m": [round(x, 4), round(y, 4)]})]
        return []

    def metrics(self) -> dict[str, MetricValue]:
        return {
            "rooms_visited": len(self.visited),
            "all_rooms": len(self.visited) == len(self._rooms),
            "coverage": round(len(self.cells) / self._cells_total, 6),
            "stalls": self._stall.count,
            "collisions": self.collisions,
        }
