"""The firmata backend's robot-file model: ``{type: firmata, port: ..., ...}``.

The pins are the robot file's ``hardware:`` section (the generated firmware's wiring): a board
wired that way runs StandardFirmata unchanged. These are the link's settings only. See
``docs/hardware.md`` (StandardFirmata).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field

from subsume.backends.base import Backend, BackendConfig, RunContext

if TYPE_CHECKING:
    from subsume.schema.backend import PinRow
    from subsume.schema.robot import RobotConfig

__all__ = ["DEFAULT_BAUD", "MAX_SAMPLING_MS", "FirmataBackendConfig"]

#: StandardFirmata's own speed (``Firmata.begin(57600)``).
DEFAULT_BAUD = 57600
#: The longest sampling interval chosen from the robot's rates: analog reads at 100 Hz or more.
MAX_SAMPLING_MS = 10


class FirmataBackendConfig(BackendConfig):
    """Run on any board flashed with StandardFirmata, over its serial port."""

    type: Literal["firmata"] = "firmata"
    port: str | None = Field(None, description="the board's serial device, e.g. /dev/ttyACM0")
    baud: int = Field(
        DEFAULT_BAUD, gt=0, le=10_000_000, description="the sketch's speed (StandardFirmata: 57600)"
    )
    sampling_interval_ms: int | None = Field(
        None,
        ge=1,
        le=1000,
        description=(
            "how often the board reports its analog inputs, ms; null: from the robot's fastest"
            " sensor or control rate, and at most 10 ms (100 Hz)"
        ),
    )
    start_timeout_s: float = Field(
        5.0,
        gt=0,
        le=60,
        description="give up when the board has not described itself by then (an Uno resets)",
    )
    stale_after_s: float = Field(
        0.5,
        gt=0,
        le=60,
        description="no analog report for this long: the board is taken as gone and the run ends",
    )

    virtual_time: ClassVar[bool] = False

    def signals(self) -> tuple[str, ...]:
        return ("link",)

    def sampling_ms(self, robot: RobotConfig) -> int:
        """The sampling interval for ``robot``: the file's, else from its rates (<= 10 ms)."""
        if self.sampling_interval_ms is not None:
            return self.sampling_interval_ms
        fastest = max([robot.motor.rate_hz, *(s.rate_hz for s in robot.sensors.values())])
        return max(1, min(MAX_SAMPLING_MS, math.floor(1000.0 / fastest)))

    def create(self, robot: RobotConfig, context: RunContext) -> Backend:
        from subsume.backends.firmata.backend import FirmataBackend
        from subsume.errors import UsageError

        port = context.option("port") or self.port
        if not port:
            raise UsageError("no port given for the Firmata board: use --port PATH")
        baud = context.option("baud") or self.baud
        if baud <= 0:
            raise UsageError(f"--baud must be a positive number, not {baud}")
        return FirmataBackend(robot, port, baud=baud, settings=self, robot_file=context.robot_file)

    def pin_report(self, robot: RobotConfig, context: RunContext) -> list[PinRow]:
        """The pins ``robot`` asks for against the board: the one on ``--port`` when given
        (asked for its capabilities), else StandardFirmata on the ``hardware:`` board."""
        from subsume.backends.firmata.pins import Wiring, pin_rows, standard_firmata

        wiring = Wiring.of(robot)
        port = context.option("port")
        if port:
            from subsume.backends.firmata.backend import query_board

            caps = query_board(port, context.option("baud") or self.baud, self.start_timeout_s)
        else:
            caps = standard_firmata(wiring.board)
        return pin_rows(wiring.needs, caps)
