"""The gpio backend on a real Raspberry Pi: gpiozero's default pin factory (lgpio on a
current Raspberry Pi OS), the ordinary event loop and the wall clock.

Each sensor is read at its own rate by a task of its own; the readings are the raw ones the
sensor kinds convert (see :mod:`subsume.backends.gpio.devices`). A device that stops
answering (a pin driver gone, the SPI bus unplugged) stops both motors and ends the run with
the reason. Motors stop on every way out: :meth:`GpioBackend.close` and ``stop_motors``
never raise.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import TYPE_CHECKING, Any, ClassVar

from subsume.backends.base import Backend, BackendEvent
from subsume.backends.gpio.devices import RobotDevices, device_errors, quiet
from subsume.errors import BackendError

if TYPE_CHECKING:
    from subsume.backends.gpio.config import GpioBackendConfig
    from subsume.schema.robot import RobotConfig

__all__ = ["GpioBackend", "default_factory"]

log = logging.getLogger(__name__)


def default_factory() -> Any:
    """gpiozero's own choice of pin driver on this machine; a BackendError when there is
    none (not a Pi, or no pin library installed)."""
    from gpiozero import Device  # type: ignore[import-untyped]
    from gpiozero.exc import BadPinFactory  # type: ignore[import-untyped]

    try:
        with quiet():
            Device.ensure_pin_factory()
    except (BadPinFactory, *device_errors()) as exc:
        raise BackendError(
            f"no GPIO pins here ({exc}): run it on a Raspberry Pi, or try it on gpiozero's"
            " mock pins with --mock-pins"
        ) from None
    return Device.pin_factory


class GpioBackend(Backend):
    """A robot wired to a Raspberry Pi's header, driven through gpiozero."""

    kind: ClassVar[str] = "gpio"

    def __init__(
        self, config: RobotConfig, settings: GpioBackendConfig, *, factory: Any = None
    ) -> None:
        super().__init__()
        self.config = config
        self.settings = settings
        self._factory = factory
        self.devices: RobotDevices | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._events: list[BackendEvent] = []
        #: Why the pins stopped answering (None while they do).
        self.lost: str | None = None

    async def open(self) -> None:
        factory = self._factory if self._factory is not None else default_factory()
        try:
            self.devices = RobotDevices(self.settings, self.config, factory)
        except device_errors() as exc:
            raise BackendError(f"the GPIO pins could not be set up: {exc}") from None
        loop = asyncio.get_running_loop()
        assert self.bus is not None
        for name, cfg in self.config.sensors.items():
            read = self.devices.readers[name]
            convert = cfg.converter(self.config.body)
            publish = self.bus[name].publish
            publish(convert(read()), loop.time())
            task = loop.create_task(self._poll(name, read, convert, publish, 1.0 / cfg.rate_hz))
            self._tasks.append(task)

    async def _poll(self, name: str, read: Any, convert: Any, publish: Any, period: float) -> None:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        k = 0
        while True:
            k += 1
            await asyncio.sleep(max(0.0, t0 + k * period - loop.time()))
            try:
                raw = read()
            except device_errors() as exc:
                self._vanished(loop.time(), f"sensor '{name}': {type(exc).__name__}: {exc}")
                return
            publish(convert(raw), loop.time())

    def _vanished(self, t: float, what: str) -> None:
        if self.lost is None:
            self.lost = f"the GPIO device stopped answering ({what})"
            self._events.append(BackendEvent(t, "gpio_lost", {"reason": self.lost}))
            log.error("%s; motors stopped", self.lost)
        self.stop_motors()

    def set_motors(self, left: float, right: float) -> None:
        if self.lost is not None:
            raise BackendError(f"{self.lost}: the motors are stopped")
        if self.devices is None:
            return
        try:
            self.devices.set_motors(left, right)
        except device_errors() as exc:
            self._vanished(asyncio.get_running_loop().time(), f"{type(exc).__name__}: {exc}")
            raise BackendError(f"{self.lost}: the motors are stopped") from None
        self.last_motors = (left, right)

    def stop_motors(self) -> None:
        self.last_motors = (0.0, 0.0)
        if self.devices is not None:
            self.devices.stop_motors()

    async def close(self) -> None:
        self.stop_motors()
        tasks, self._tasks = self._tasks, []
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(BaseException):
                await t
        devices, self.devices = self.devices, None
        if devices is not None:
            devices.close()

    def drain_events(self) -> list[BackendEvent]:
        out, self._events = self._events, []
        return out

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"pins": "gpio", "board": self.settings.board}
        if self.lost is not None:
            out["lost"] = self.lost
        return out

    def header(self) -> dict[str, Any]:
        return {"type": self.kind, "pins": "gpio", "board": self.settings.board}
