"""The serial backend's robot-file model: ``backend: {type: serial, port: ..., ...}``."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

from subsume.backends.base import Backend, BackendConfig, RunContext
from subsume.backends.serial.settings import LinkSettings

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = ["SerialBackendConfig"]


class SerialBackendConfig(LinkSettings, BackendConfig):
    """Run against real hardware over a serial port."""

    type: Literal["serial"] = "serial"

    virtual_time: ClassVar[bool] = False

    def signals(self) -> tuple[str, ...]:
        return ("link",)

    def create(self, robot: RobotConfig, context: RunContext) -> Backend:
        from subsume.backends.serial.backend import SerialBackend

        return SerialBackend.from_config(
            robot, port=context.option("port"), baud=context.option("baud"), settings=self
        )
