"""The firmware backend's settings: the physics step, the UART poll and the link's timing.

:class:`~subsume.backends.firmware.config.FirmwareBackendConfig` is these settings plus the
firmware and arena files, as a robot file's ``backend:`` section; the backend takes only
these, so it never imports the plug-in that creates it.
"""

from __future__ import annotations

from pydantic import Field

from subsume.schema.base import StrictModel

__all__ = ["BoardSettings"]


class BoardSettings(StrictModel):
    """How the emulated board runs and how the host talks to it."""

    physics_dt_s: float = Field(0.01, ge=0.0001, le=0.05, description="physics step, seconds")
    poll_ms: float = Field(
        1.0,
        ge=0.1,
        le=20,
        description=(
            "the host reads the emulated UART this often, milliseconds (a USB serial"
            " adapter's latency: full-speed USB polls every 1 ms)"
        ),
    )
    report_period_ms: int = Field(20, ge=5, le=1000, description="SENSORS period asked of firmware")
    motor_timeout_ms: int = Field(250, ge=20, le=5000, description="firmware stops motors after")
