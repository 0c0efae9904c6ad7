"""Obstacle detour: leave the line round an obstacle the sonar hears, and come back onto it.

Inputs: ``range`` (a ``sonar`` or ``rangefinder`` sensor looking ahead), ``line`` (a ``line``
sensor) and ``odometry`` (an ``odometry`` sensor, for the heading). An echo nearer than
``threshold_m`` starts a detour, in three steps:

1. spin to the ``away`` side until every reading is beyond ``clear_m``, and ``turn_past_s``
   more;
2. arc back the other way round the obstacle (``arc_power``), at most until the heading is
   ``return_deg`` past the heading the detour began with, then drive straight on; an echo
   nearer than ``threshold_m`` again goes back to step 1;
3. once the line sensors see the line (after ``rejoin_after_s`` of step 2), spin back to the
   ``away`` side until the heading is within ``align_deg`` of the starting one, so the robot
   leaves the detour along the line, in the direction it came, and release.

A detour that has not found the line after ``give_up_s`` releases too.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, Field, model_validator

from subsume.core.behaviour import DISTANCES, Behaviour, SignalInfo, expect_kind, expect_unit
from subsume.core.registry import register
from subsume.core.signals import Signal
from subsume.schema.base import StrictModel


class ObstacleDetourParams(StrictModel):
    threshold_m: float = Field(0.25, gt=0, description="an echo nearer than this: detour")
    clear_m: float = Field(0.40, gt=0, description="spin away until every echo is beyond this")
    turn_past_s: float = Field(
        0.3, ge=0, description="keep spinning this long after the echo clears, seconds"
    )
    away: Literal["left", "right"] = Field(
        "right", description="the way to turn off the line; the detour goes round the other way"
    )
    spin_power: float = Field(0.5, gt=0, le=1, description="power of each wheel while spinning")
    arc_power: tuple[float, float] = Field(
        (0.25, 0.6), description="(inner, outer) wheel powers going round the obstacle"
    )
    return_deg: float = Field(
        45.0, ge=0, le=180, description="arc until heading this far past the starting one"
    )
    forward_power: float = Field(0.5, gt=0, le=1, description="power driving back to the line")
    rejoin_after_s: float = Field(
        1.0, ge=0, description="ignore the line this long into the arc (it may still be under)"
    )
    line_below: float = Field(
        0.5, gt=0, le=1, description="a line reading below this is over the line"
    )
    align_deg: float = Field(
        10.0, gt=0, le=90, description="back on the line: turn until this near the start heading"
    )
    give_up_s: float = Field(12.0, gt=0, description="release a detour that finds no line")

    @model_validator(mode="after")
    def _hysteresis(self) -> ObstacleDetourParams:
        if self.clear_m < self.threshold_m:
            raise ValueError("clear_m must be at least threshold_m")
        return self


@register("obstacle_detour")
class ObstacleDetour(Behaviour[ObstacleDetourParams]):
    """Takes control from an echo ahead until the robot is back on the line."""

    INPUTS = ("range", "line", "odometry")

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        return [
            *expect_unit("range", inputs, "m", DISTANCES),
            *expect_kind("line", inputs, "line"),
            *expect_kind("odometry", inputs, "odometry"),
        ]

    def setup(self) -> None:
        p = self.params
        #: +1 when turning away to the left, -1 to the right.
        self._away = 1.0 if p.away == "left" else -1.0

    def spin(self, side: float) -> tuple[float, float]:
        """A spin in place toward ``side`` (+ = left)."""
        s = self.params.spin_power
        return (-s, s) if side > 0 else (s, -s)

    def arc_back(self) -> tuple[float, float]:
        """An arc toward the side opposite ``away``: round the obstacle."""
        inner, outer = self.params.arc_power
        return (inner, outer) if self._away < 0 else (outer, inner)

    def turned_deg(self, start_rad: float) -> float:
        """How far the heading has turned since ``start_rad``, + toward the arc's side."""
        heading = self.inputs.odometry.value[2]
        return -self._away * math.degrees(math.remainder(heading - start_rad, math.tau))

    async def run(self) -> None:
        p = self.params
        sonar: Signal[Any] = self.inputs.range
        while True:
            readings = await sonar.next()
            if min(readings) >= p.threshold_m:
                continue
            self.emit("obstacle", distance_m=round(min(readings), 3))
            await self.detour()
            self.release()

    async def detour(self) -> None:
        p = self.params
        sonar: Signal[Any] = self.inputs.range
        line: Signal[Any] = self.inputs.line
        loop = asyncio.get_running_loop()
        start_heading = self.inputs.odometry.value[2]
        began = loop.time()
        await self.turn_away()
        arc_began = loop.time()
        self.propose(self.arc_back())
        while loop.time() - began < p.give_up_s:
            await line.next()
            if min(sonar.value) < p.threshold_m:
                await self.turn_away()
                arc_began = loop.time()
                self.propose(self.arc_back())
                continue
            if loop.time() - arc_began >= p.rejoin_after_s and min(line.value) < p.line_below:
                await self.align(start_heading)
                return
            if self.turned_deg(start_heading) >= p.return_deg:
                f = p.forward_power
                self.propose((f, f))

    async def turn_away(self) -> None:
        p = self.params
        sonar: Signal[Any] = self.inputs.range
        self.propose(self.spin(self._away))
        while min(sonar.value) < p.clear_m:
            await sonar.next()
        await asyncio.sleep(p.turn_past_s)

    async def align(self, start_heading: float) -> None:
        """Spin back toward ``away`` until the heading is near the one the detour began with."""
        p = self.params
        odometry: Signal[Any] = self.inputs.odometry
        if self.turned_deg(start_heading) <= p.align_deg:
            return
        self.propose(self.spin(self._away))
        while self.turned_deg(start_heading) > p.align_deg:
            await odometry.next()
