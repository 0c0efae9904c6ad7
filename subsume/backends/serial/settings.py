"""The serial link's settings: port, speed, report period, timeouts and reconnect backoff.

:class:`~subsume.backends.serial.config.SerialBackendConfig` is these settings as a robot
file's ``backend:`` section; the backend itself takes only these, so it never imports the
plug-in that creates it, and the firmware backend hands its own link the same model.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from subsume.backends.serial.protocol import DEFAULT_BAUD
from subsume.schema.base import StrictModel

__all__ = ["LinkSettings"]


class LinkSettings(StrictModel):
    """How the host opens and watches the serial link."""

    port: str | None = Field(None, description="serial device, e.g. /dev/ttyACM0")
    baud: int = Field(DEFAULT_BAUD, gt=0, le=10_000_000)
    report_period_ms: int = Field(20, ge=5, le=1000, description="SENSORS period asked of firmware")
    motor_timeout_ms: int = Field(250, ge=20, le=5000, description="firmware stops motors after")
    stale_after_periods: int = Field(
        3, ge=1, le=1000, description="link stale after this many missed"
    )
    hello_timeout_s: float = Field(2.0, gt=0, le=60, description="give up waiting for HELLO after")
    reconnect_backoff_s: tuple[float, float] = Field(
        (0.1, 2.0), description="first and longest wait between reconnection attempts"
    )

    @model_validator(mode="after")
    def _backoff_is_sane(self) -> LinkSettings:
        first, longest = self.reconnect_backoff_s
        if not (0.01 <= first <= longest <= 600):
            raise ValueError(
                "reconnect_backoff_s needs 0.01 <= first <= longest <= 600 seconds,"
                f" not ({first:g}, {longest:g})"
            )
        return self
