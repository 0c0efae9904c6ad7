"""``home_on_beacon``: steer toward the beacon while it is in view."""

from __future__ import annotations

from collections.abc import Mapping

from pydantic import Field

import subsume

__all__ = ["HomeOnBeacon", "HomeOnBeaconParams"]


class HomeOnBeaconParams(subsume.StrictModel):
    dead_band_deg: float = Field(8.0, ge=0, le=90, description="straight ahead within this")
    left_move: str = "arc_left"
    ahead_move: str = "forward"
    right_move: str = "arc_right"


class HomeOnBeacon(subsume.Behaviour[HomeOnBeaconParams]):
    """Proposes an arc toward the beacon's bearing; releases when it is out of view."""

    INPUTS = ("beacon",)
    MOVE_FIELDS = ("left_move", "ahead_move", "right_move")

    @classmethod
    def check_inputs(
        cls, params: object, inputs: Mapping[str, subsume.SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        kind = inputs["beacon"].kind
        if kind != "beacon":
            return [(("inputs", "beacon"), f"needs a beacon sensor, not a {kind} signal")]
        return []

    async def run(self) -> None:
        p = self.params
        beacon = self.inputs.beacon
        while True:
            bearing = await beacon.next()
            if bearing is None:
                self.release()
            elif bearing > p.dead_band_deg:
                self.propose(p.left_move)
            elif bearing < -p.dead_band_deg:
                self.propose(p.right_move)
            else:
                self.propose(p.ahead_move)
