"""Slip recovery: notice that the robot is stuck and get it unstuck.

Seed, 2.3: the robot is stuck when its powered wheels drive forward and yet the passive
wheel does not turn. At regular intervals the encoder is polled; if it moved less than a
threshold while the wheels were driving, the behaviour becomes active. If the robot has
not been stuck in recent history it spins in place for a fixed time; if it has, the last
recovery was not enough and it arcs backwards away from the obstacle.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping

from pydantic import BaseModel, Field

from subsume.behaviour import Behaviour, Moment, SignalInfo, expect_kind
from subsume.config.base import StrictModel
from subsume.motor import MotorState
from subsume.registry import register


class SlipRecoveryParams(StrictModel):
    poll_interval_s: float = Field(0.5, gt=0, description="how often the encoder is checked")
    min_ticks: int = Field(
        4, ge=1, description="fewer ticks than this in one interval means not moving"
    )
    spin_s: float = Field(1.0, gt=0, description="how long the first recovery spins")
    spin_move: str = "spin_left"
    back_arc_s: float = Field(1.5, gt=0, description="how long a repeated recovery arcs back")
    back_arc_move: str = "back_arc_left"
    recent_s: float = Field(
        6.0, gt=0, description="stuck again within this long after a recovery: arc backwards"
    )


@register("slip_recovery")
class SlipRecovery(Behaviour):
    """Bound to the passive-wheel encoder and to the motor controller's own output."""

    Params = SlipRecoveryParams
    INPUTS = ("encoder", "drive")
    MOVE_FIELDS = ("spin_move", "back_arc_move")

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        return [
            *expect_kind("encoder", inputs, "wheel_encoder"),
            *expect_kind("drive", inputs, "motor"),
        ]

    async def run(self) -> None:
        p: SlipRecoveryParams = self.params  # type: ignore[assignment]
        encoder, drive = self.inputs.encoder, self.inputs.drive
        loop = asyncio.get_running_loop()
        last_stuck = -math.inf
        last_ticks = encoder.value
        while True:
            await asyncio.sleep(p.poll_interval_s)
            now = loop.time()
            ticks = encoder.value
            moved = abs(ticks - last_ticks)
            last_ticks = ticks
            state: MotorState = drive.value
            # The wheels must have been driving for the whole interval: right after a
            # spin the passive wheel has had no chance to turn yet.
            driving = state.driving and now - state.driving_since >= p.poll_interval_s
            if moved >= p.min_ticks or not driving or encoder.is_stale(now):
                continue
            repeat = now - last_stuck <= p.recent_s
            self.emit("stuck", repeat=repeat, ticks=moved)
            if repeat:
                self.propose(p.back_arc_move)
                await asyncio.sleep(p.back_arc_s)
            else:
                self.propose(p.spin_move)
                await asyncio.sleep(p.spin_s)
            self.release()
            last_stuck = loop.time()
            last_ticks = encoder.value

    @classmethod
    def explain(cls, params: BaseModel, moment: Moment) -> str:
        assert isinstance(params, SlipRecoveryParams)
        ticks = moment.inputs.get("encoder")
        prefix = "" if ticks is None else f"encoder {ticks} ticks; "
        stuck = [(t, data) for t, kind, data in moment.events if kind == "stuck"]
        if not stuck:
            return f"{prefix}not stuck so far (polls every {params.poll_interval_s:g} s)"
        t, data = stuck[-1]
        how = "arcing back (stuck again soon after)" if data.get("repeat") else "spinning"
        if moment.proposal is not None:
            return f"{prefix}stuck at {t:g} s ({data.get('ticks')} ticks): {how}"
        return f"{prefix}last stuck at {t:g} s; that recovery is over"
