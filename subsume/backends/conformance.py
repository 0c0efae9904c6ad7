"""The backend conformance suite: checks every backend must pass (fake, sim, serial, yours).

Like Gymnasium's environment checker, each check raises :class:`ConformanceError` with one
sentence saying which promise the backend broke. Run them all with :func:`check_backend`::

    check_backend(lambda: MyBackend(...), robot_config)

A virtual-time backend is checked on a loop in virtual time; any other on an ordinary event
loop in real time (so keep ``seconds`` short).
"""

from __future__ import annotations

import asyncio
import itertools
from collections.abc import Awaitable, Callable
from typing import Any, Protocol, runtime_checkable

from subsume.backends.base import Backend
from subsume.core.clock import clock_of, new_loop
from subsume.core.runtime import make_bus
from subsume.core.session import Session
from subsume.core.signals import Signal
from subsume.errors import SubsumeError
from subsume.schema.robot import RobotConfig

__all__ = ["CHECKS", "ConformanceError", "CountsDeviceReports", "check_backend", "run_check"]

Factory = Callable[[], Backend]


class ConformanceError(SubsumeError):
    """A backend broke one of the promises of :class:`~subsume.backends.base.Backend`."""


def _fail(backend: Backend, message: str) -> ConformanceError:
    return ConformanceError(f"{type(backend).__name__}: {message}")


async def _open_for(backend: Backend, config: RobotConfig, seconds: float) -> dict[str, list[Any]]:
    """Open the backend, record every sensor update for ``seconds``, close it."""
    bus = make_bus(config)
    backend.attach(bus)
    loop = asyncio.get_running_loop()
    clock = clock_of(loop)
    if backend.virtual_time:
        clock.set_stepper(backend)  # type: ignore[arg-type]
    bus.bind(loop)
    seen: dict[str, list[Any]] = {name: [] for name in config.sensors}

    async def watch(sig: Signal[Any]) -> None:
        while True:
            value = await sig.next()
            seen[sig.name].append((sig.stamp, value))

    await backend.open()
    watchers = [loop.create_task(watch(bus[name])) for name in config.sensors]
    try:
        backend.set_motors(0.3, 0.3)
        await asyncio.sleep(seconds)
    finally:
        for w in watchers:
            w.cancel()
        await asyncio.gather(*watchers, return_exceptions=True)
        await backend.close()
        clock.set_stepper(None)
    return seen


@runtime_checkable
class CountsDeviceReports(Protocol):
    """A real-time backend that says how many reports its device made it act on."""

    def device_reports(self) -> tuple[int, float]:
        """Reports acted on since ``open()``, and the device's seconds from first to last."""
        ...


async def check_publishes_every_sensor_at_its_rate(
    make: Factory, config: RobotConfig, seconds: float
) -> None:
    backend = make()
    seen = await _open_for(backend, config, seconds)
    if backend.virtual_time or not isinstance(backend, CountsDeviceReports):
        slack = 1 if backend.virtual_time else max(2, int(0.3 * seconds * 50))
        for name, cfg in config.sensors.items():
            expected = cfg.rate_hz * seconds
            got = len(seen[name])
            if abs(got - expected) > slack + 0.05 * expected:
                raise _fail(
                    backend,
                    f"sensor '{name}' published {got} readings in {seconds} s, "
                    f"expected about {expected:g} at {cfg.rate_hz:g} Hz",
                )
        return
    # A device in real time makes fewer reports when the machine is busy (an emulated board
    # shares the CPU): judge by the reports it made, on its own clock, not by the wall clock.
    # A sensor publishes at its rate over the device time they span, at most once a report.
    reports, span_s = backend.device_reports()
    if reports < 2:
        raise _fail(backend, f"acted on {reports} device reports in {seconds} s")
    for name, cfg in config.sensors.items():
        expected = min(reports, cfg.rate_hz * span_s + 1)
        got = len(seen[name])
        if abs(got - expected) > 2 + 0.05 * expected or got > cfg.rate_hz * seconds + 2:
            raise _fail(
                backend,
                f"sensor '{name}' published {got} readings for {reports} device reports "
                f"over {span_s:.2f} s of the device's clock, expected about {expected:.0f} "
                f"at {cfg.rate_hz:g} Hz",
            )


async def check_readings_have_the_declared_shape(
    make: Factory, config: RobotConfig, seconds: float
) -> None:
    backend = make()
    seen = await _open_for(backend, config, seconds)
    for name, cfg in config.sensors.items():
        for _, value in seen[name]:
            want = cfg.check_value(value)
            if want is not None:
                raise _fail(backend, f"sensor '{name}' published {value!r}, expected {want}")


async def check_timestamps_increase(make: Factory, config: RobotConfig, seconds: float) -> None:
    backend = make()
    seen = await _open_for(backend, config, seconds)
    for name, readings in seen.items():
        stamps = [s for s, _ in readings]
        if any(b <= a for a, b in itertools.pairwise(stamps)):
            raise _fail(backend, f"sensor '{name}' timestamps do not strictly increase")


async def check_close_stops_the_motors_and_is_idempotent(
    make: Factory, config: RobotConfig, seconds: float
) -> None:
    backend = make()
    await _open_for(backend, config, min(seconds, 0.5))
    if backend.last_motors != (0.0, 0.0):
        raise _fail(backend, f"motors left at {backend.last_motors} after close()")
    await backend.close()
    backend.stop_motors()
    if backend.last_motors != (0.0, 0.0):
        raise _fail(backend, "a second close() or stop_motors() changed the motors")


async def check_set_motors_is_applied(make: Factory, config: RobotConfig, seconds: float) -> None:
    backend = make()
    backend.attach(make_bus(config))
    clock = clock_of()
    if backend.virtual_time and clock.virtual:
        clock.set_stepper(backend)  # type: ignore[arg-type]
    try:
        await backend.open()
        backend.set_motors(0.5, -0.25)
        if backend.last_motors != (0.5, -0.25):
            raise _fail(backend, f"set_motors(0.5, -0.25) left last_motors {backend.last_motors}")
        await asyncio.sleep(min(seconds, 0.2))
    finally:
        await backend.close()
        clock.set_stepper(None)


async def check_a_runtime_episode_ends_with_the_motors_stopped(
    make: Factory, config: RobotConfig, seconds: float
) -> None:
    backend = make()
    result = await Session(config, backend=backend, seed=1, duration_s=seconds).run()
    if backend.last_motors != (0.0, 0.0):
        raise _fail(backend, f"motors at {backend.last_motors} after a run")
    want = round(seconds * config.motor.rate_hz)
    if result.iterations != want:
        raise _fail(backend, f"{result.iterations} control iterations in {seconds} s, not {want}")


CHECKS: dict[str, Callable[[Factory, RobotConfig, float], Awaitable[None]]] = {
    "publishes_every_sensor_at_its_rate": check_publishes_every_sensor_at_its_rate,
    "readings_have_the_declared_shape": check_readings_have_the_declared_shape,
    "timestamps_increase": check_timestamps_increase,
    "close_stops_the_motors_and_is_idempotent": check_close_stops_the_motors_and_is_idempotent,
    "set_motors_is_applied": check_set_motors_is_applied,
    "a_runtime_episode_ends_with_the_motors_stopped": (
        check_a_runtime_episode_ends_with_the_motors_stopped
    ),
}


def run_check(name: str, make: Factory, config: RobotConfig, *, seconds: float = 2.0) -> None:
    """Run one check on a loop that suits the backend."""
    virtual = make().virtual_time
    loop = new_loop(virtual=virtual)
    try:
        loop.run_until_complete(CHECKS[name](make, config, seconds))
    finally:
        loop.close()


def check_backend(make: Factory, config: RobotConfig, *, seconds: float = 2.0) -> None:
    """Run every check; the first broken promise raises :class:`ConformanceError`."""
    for name in CHECKS:
        run_check(name, make, config, seconds=seconds)
