"""Bucket avoidance: spin in place away from whichever rangefinder sees something near.

Seed, 2.4: readings from the two high-mounted rangefinders are thresholded; the
behaviour becomes active if either indicates the nearness of a bucket and suggests that
the robot spin in place, orienting it away from the obstacle.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from subsume.behaviour import Behaviour
from subsume.config.base import StrictModel
from subsume.registry import register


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
    spin_left_move: str = "spin_left"
    spin_right_move: str = "spin_right"

    @model_validator(mode="after")
    def _hysteresis(self) -> ProximityAvoidParams:
        if self.clear_m < self.threshold_m:
            raise ValueError("clear_m must be at least threshold_m")
        return self


@register("proximity_avoid")
class ProximityAvoid(Behaviour):
    """The top layer of robot4: it never lets the robot drive into a bucket."""

    Params = ProximityAvoidParams
    INPUTS = ("range",)
    MOVE_FIELDS = ("spin_left_move", "spin_right_move")

    def decide(self, readings: tuple[float, ...]) -> str | None:
        """The spin for these readings, or None when nothing is near (with hysteresis)."""
        p: ProximityAvoidParams = self.params  # type: ignore[assignment]
        limit = p.clear_m if self.proposal is not None else p.threshold_m
        left = min(readings[i] for i in p.left_sensors)
        right = min(readings[i] for i in p.right_sensors)
        if left >= limit and right >= limit:
            return None
        if self.proposal is not None:
            return self.proposal  # type: ignore[return-value]  # keep turning the same way
        # Turn away from the nearer side.
        return p.spin_right_move if left <= right else p.spin_left_move

    async def run(self) -> None:
        p: ProximityAvoidParams = self.params  # type: ignore[assignment]
        rng = self.inputs.range
        count = len(rng.value)
        bad = [i for i in (*p.left_sensors, *p.right_sensors) if not 0 <= i < count]
        if bad:
            raise ValueError(f"sensor index {bad[0]} is out of range for {count} rangefinders")
        while True:
            move = self.decide(await rng.next())
            if move is None:
                if self.proposal is not None:
                    self.release()
            elif move != self.proposal:
                self.propose(move)
