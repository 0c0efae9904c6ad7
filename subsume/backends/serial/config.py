"""The serial backend's robot-file model: ``backend: {type: serial, port: ..., ...}``."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field, model_validator

from subsume.backends.base import Backend, BackendConfig, RunContext

if TYPE_CHECKING:
    from subsume.config.robot import RobotConfig

__all__ = ["SerialBackendConfig"]


class SerialBackendConfig(BackendConfig):
    """Run against real hardware over a serial port."""

    type: Literal["serial"] = "serial"
    port: str | None = Field(None, description="serial device, e.g. /dev/ttyACM0")
    baud: int = Field(115200, gt=0, le=10_000_000)
    report_period_ms: int = Field(20, ge=5, le=1000, description="SENSORS period asked of firmware")
    motor_timeout_ms: int = Field(250, ge=20, le=5000, description="firmware stops motors after")
    stale_after_periods: int = Field(
        3, ge=1, le=1000, description="link stale after this many missed"
    )
    hello_timeout_s: float = Field(2.0, gt=0, le=60, description="give up waiting for HELLO after")
    reconnect_backoff_s: tuple[float, float] = Field(
        (0.1, 2.0), description="first and longest wait between reconnection attempts"
    )

    virtual_time: ClassVar[bool] = False

    @model_validator(mode="after")
    def _backoff_is_sane(self) -> SerialBackendConfig:
        first, longest = self.reconnect_backoff_s
        if not (0.01 <= first <= longest <= 600):
            raise ValueError(
                "reconnect_backoff_s needs 0.01 <= first <= longest <= 600 seconds,"
                f" not ({first:g}, {longest:g})"
            )
        return self

    def signals(self) -> tuple[str, ...]:
        return ("link",)

    def create(self, robot: RobotConfig, context: RunContext) -> Backend:
        from subsume.backends.serial.backend import SerialBackend

        return SerialBackend.from_config(
            robot, port=context.option("port"), baud=context.option("baud"), settings=self
        )
