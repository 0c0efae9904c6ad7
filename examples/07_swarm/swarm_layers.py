"""The swarm's own plug-ins: a range-and-bearing sensor, and Mataric's dispersion and
aggregation layers built on it.

``neighbours`` (a sensor kind) reports the other robots within ``range_m``: how many, and
the distance and bearing of the nearest and of their centroid. In a team world it asks the
physics engine's spatial index (``world.neighbours``); a robot alone sees nobody.
``disperse`` turns away from a neighbour nearer than ``too_close_m``; ``aggregate`` steers
toward the centroid of the neighbours in view when they are farther than ``too_far_m``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

from pydantic import Field

import subsume

__all__ = ["Aggregate", "Disperse", "NeighboursConfig"]

#: Raw readings: count, nearest distance (mm), nearest bearing (cdeg), centroid distance
#: (mm), centroid bearing (cdeg); the distances are NONE when nobody is in range.
NONE = 65535


class NeighboursConfig(subsume.SensorConfig):
    """A range-and-bearing receiver, as on swarm robots (an IR ring), seeing other robots."""

    kind: Literal["neighbours"]
    range_m: float = Field(1.0, gt=0, le=20, description="farthest neighbour heard, metres")

    def initial_value(self) -> tuple[float, ...]:
        return (0.0, math.inf, 0.0, math.inf, 0.0)

    def converter(self, body: Any) -> Any:
        def convert(raw: tuple[int, ...]) -> tuple[float, ...]:
            count, near, near_b, mid, mid_b = raw
            return (
                float(count),
                math.inf if near == NONE else near / 1000.0,
                math.radians(near_b / 100.0),
                math.inf if mid == NONE else mid / 1000.0,
                math.radians(mid_b / 100.0),
            )

        return convert

    def check_value(self, value: Any) -> str | None:
        return None if isinstance(value, tuple) and len(value) == 5 else "five numbers"

    def sim_model(self, name: str, world: Any) -> NeighboursModel:
        return NeighboursModel(self, world)


class NeighboursModel:
    def __init__(self, cfg: NeighboursConfig, world: Any) -> None:
        self._range = cfg.range_m
        self._query = getattr(world, "neighbours", None)  # a one-robot world has none

    def read(self) -> tuple[int, ...]:
        found = self._query(self._range) if self._query is not None else []
        if not found:
            return (0, NONE, 0, NONE, 0)
        near_d, near_b = found[0]
        sx = sum(d * math.cos(b) for d, b in found) / len(found)
        sy = sum(d * math.sin(b) for d, b in found) / len(found)
        return (
            len(found),
            min(NONE - 1, round(near_d * 1000)),
            round(math.degrees(near_b) * 100),
            min(NONE - 1, round(math.hypot(sx, sy) * 1000)),
            round(math.degrees(math.atan2(sy, sx)) * 100),
        )


subsume.SENSOR_KINDS.register("neighbours")(NeighboursConfig)


class DisperseParams(subsume.StrictModel):
    too_close_m: float = Field(0.45, gt=0, description="a neighbour nearer than this: move off")
    spin_left_move: str = "spin_left"
    spin_right_move: str = "spin_right"
    away_move: str = "forward"


@subsume.register("disperse")
class Disperse(subsume.Behaviour[DisperseParams]):
    """Mataric's dispersion: turn the back to the nearest neighbour, then drive off."""

    Params = DisperseParams
    INPUTS = ("neighbours",)
    MOVE_FIELDS = ("spin_left_move", "spin_right_move", "away_move")

    @classmethod
    def check_inputs(
        cls, params: object, inputs: Mapping[str, subsume.SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        if inputs["neighbours"].kind != "neighbours":
            return [(("inputs", "neighbours"), "needs a neighbours sensor")]
        return []

    async def run(self) -> None:
        p = self.params
        while True:
            _, near, bearing, _, _ = await self.inputs.neighbours.next()
            if near >= p.too_close_m:
                self.release()
            elif abs(bearing) < math.radians(120):  # not yet facing away
                self.propose(p.spin_right_move if bearing > 0 else p.spin_left_move)
            else:
                self.propose(p.away_move)


class AggregateParams(subsume.StrictModel):
    too_far_m: float = Field(0.7, gt=0, description="the centroid farther than this: close in")
    dead_band_deg: float = Field(20.0, ge=0, le=180, description="straight ahead within this")
    left_move: str = "arc_left"
    ahead_move: str = "forward"
    right_move: str = "arc_right"


@subsume.register("aggregate")
class Aggregate(subsume.Behaviour[AggregateParams]):
    """Mataric's aggregation: head for the centroid of the neighbours in view."""

    Params = AggregateParams
    INPUTS = ("neighbours",)
    MOVE_FIELDS = ("left_move", "ahead_move", "right_move")

    @classmethod
    def check_inputs(
        cls, params: object, inputs: Mapping[str, subsume.SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        if inputs["neighbours"].kind != "neighbours":
            return [(("inputs", "neighbours"), "needs a neighbours sensor")]
        return []

    async def run(self) -> None:
        p = self.params
        band = math.radians(p.dead_band_deg)
        while True:
            count, _, _, mid, bearing = await self.inputs.neighbours.next()
            if count == 0 or mid <= p.too_far_m:
                self.release()
            elif bearing > band:
                self.propose(p.left_move)
            elif bearing < -band:
                self.propose(p.right_move)
            else:
                self.propose(p.ahead_move)
