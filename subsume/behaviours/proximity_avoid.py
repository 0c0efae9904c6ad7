"""Bucket avoidance: spin in place away from whichever rangefinder sees something near.

Seed, 2.4: readings from the two high-mounted rangefinders are thresholded; the
behaviour becomes active if either indicates the nearness of a bucket and suggests that
the robot spin in place, orienting it away from the obstacle.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping

from pydantic import BaseModel, Field, model_validator

from subsume.core.behaviour import (
    DISTANCES,
    Behaviour,
    Moment,
    SignalInfo,
    expect_indices,
    expect_unit,
)
from subsume.core.registry import register
from subsume.schema.base import StrictModel
from subsume.text import plural


class ProximityAvoidParams(StrictModel):
    threshold_m: float = Field(0.35, gt=0, description="nearer than this is a bucket ahead")
    clear_m: float = Field(
        0.40, gt=0, description="both readings beyond this again: give control back"
    )
    left_sensors: list[int] = Field(
        default_factory=lambda: [0], description="indices of the sensors on the left side"
    )
    right_sensors: list[int] = Field(
        default_factory=lambda: [1], description="indices of the sensors on the right side"
    )
    turn_past_s: float = Field(
        0.3, ge=0, description="keep spinning this long after the readings clear, seconds"
    )
    spin_left_move: str = "spin_left"
    spin_right_move: str = "spin_right"

    @model_validator(mode="after")
    def _hysteresis(self) -> ProximityAvoidParams:
        if self.clear_m < self.threshold_m:
            raise ValueError("clear_m must be at least threshold_m")
        return self


@register("proximity_avoid")
class ProximityAvoid(Behaviour[ProximityAvoidParams]):
    """The top layer of robot4: it never lets the robot drive into a bucket."""

    Params = ProximityAvoidParams
    INPUTS = ("range",)
    MOVE_FIELDS = ("spin_left_move", "spin_right_move")

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        problems = expect_unit("range", inputs, "m", DISTANCES)
        if problems:
            return problems
        indices = [
            (("params", field, j), index)
            for field in ("left_sensors", "right_sensors")
            for j, index in enumerate(getattr(params, field, []))
        ]
        return expect_indices("range", inputs, indices, "rangefinders")

    @classmethod
    def explain(cls, params: ProximityAvoidParams, moment: Moment) -> str:
        readings = moment.inputs.get("range")
        if not isinstance(readings, list | tuple):
            return ""
        left = min(float(readings[j]) for j in params.left_sensors)
        right = min(float(readings[j]) for j in params.right_sensors)
        threshold, clear = params.threshold_m, params.clear_m
        seen = f"range left {left:.3f} m, right {right:.3f} m"
        if moment.proposal is None:
            return f"{seen}: both at least threshold_m {threshold:g} m, nothing near"
        if min(left, right) < threshold:
            side = "left" if left <= right else "right"
            return f"{seen}: {side} under threshold_m {threshold:g} m, spinning away"
        if min(left, right) < clear:
            return f"{seen}: turning until both clear clear_m {clear:g} m"
        return f"{seen}: clear, turning a little past ({params.turn_past_s:g} s)"

    def setup(self) -> None:
        p = self.params
        self._left = tuple(p.left_sensors)
        self._right = tuple(p.right_sensors)
        self._threshold, self._clear = p.threshold_m, p.clear_m
        self._away_from_left, self._away_from_right = p.spin_right_move, p.spin_left_move

    def decide(self, readings: tuple[float, ...]) -> str | None:
        """The spin for these readings, or None when nothing is near (with hysteresis)."""
        turning = self.proposal
        limit = self._clear if turning is not None else self._threshold
        lo, ro = self._left, self._right
        left = readings[lo[0]] if len(lo) == 1 else min([readings[i] for i in lo])
        right = readings[ro[0]] if len(ro) == 1 else min([readings[i] for i in ro])
        if left >= limit and right >= limit:
            return None
        if turning is not None:
            return turning  # type: ignore[return-value]  # keep turning the same way
        # Turn away from the nearer side.
        return self._away_from_left if left <= right else self._away_from_right

    async def run(self) -> None:
        p = self.params
        rng = self.inputs.range
        count = len(rng.value)
        bad = [i for i in (*p.left_sensors, *p.right_sensors) if not 0 <= i < count]
        if bad:
            raise ValueError(
                f"sensor index {bad[0]} is out of range for {plural(count, 'rangefinder')}"
            )
        loop = asyncio.get_running_loop()
        clear_since = math.inf
        while True:
            move = self.decide(await rng.next())
            if move is None:
                if self.proposal is None:
                    continue
                # The beams clear before the body does: turn a little further, so the
                # robot's shoulders clear the bucket too.
                now = loop.time()
                clear_since = min(clear_since, now)
                if now - clear_since >= p.turn_past_s - 1e-9:
                    self.release()
                    clear_since = math.inf
            else:
                clear_since = math.inf
                if move != self.proposal:
                    self.propose(move)
