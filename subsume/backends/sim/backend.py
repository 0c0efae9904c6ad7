"""The simulated backend: the pymunk world behind the :class:`~subsume.backends.base.Backend`
interface, stepped inline as virtual time advances.

Sensor models produce raw readings as the hardware would (ADC counts, encoder ticks); the
same per-sensor calibration as on the serial backend turns them into the units behaviours
use, so a stack runs unchanged on both.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from typing import Any, ClassVar

from subsume.backends.base import BackendEvent, LivePose, SteppedBackend
from subsume.backends.sim.world import World, WorldEvent
from subsume.core.signals import Signal, SignalBus
from subsume.missions.base import Mission
from subsume.schema.arena import ArenaConfig
from subsume.schema.robot import RobotConfig

__all__ = ["SimBackend"]

_NO_EVENTS: list[BackendEvent] = []


class _Channel:
    """One sensor: how to read it, calibrate it, and when it is next due."""

    __slots__ = ("convert", "count", "due", "name", "period_s", "publish", "read", "signal")

    def __init__(
        self, signal: Signal[Any], period_s: float, convert: Callable[[tuple[int, ...]], Any]
    ) -> None:
        self.name = signal.name
        self.signal = signal
        # Bound once: the channel loop runs at every jump of virtual time.
        self.publish = signal.publish
        self.period_s = period_s
        self.convert = convert
        self.read: Callable[[], tuple[int, ...]] = _unopened
        self.count = 0
        self.due = 0.0


def _unopened() -> tuple[int, ...]:
    raise RuntimeError("the simulated backend is not open")


def _no_world(*_: float) -> None:
    """What stepping and driving do before the world is built: nothing."""


class SimBackend(SteppedBackend):
    """robot4 (or any robot file) in a simulated arena, in virtual time."""

    kind: ClassVar[str] = "sim"
    virtual_time: ClassVar[bool] = True

    def __init__(
        self,
        config: RobotConfig,
        arena: ArenaConfig,
        *,
        seed: int = 0,
        physics_dt_s: float = 0.01,
    ) -> None:
        super().__init__()
        self.config = config
        self.arena = arena
        self.seed = seed
        self.physics_dt_s = physics_dt_s
        self.world: World | None = None
        self._channels: list[_Channel] = []
        self._t0 = 0.0
        self._open = False
        self._soonest = math.inf
        self._step_until: Callable[[float], None] = _no_world
        self._set_wheels: Callable[[float, float], None] = _no_world
        self._pending: list[WorldEvent] = []
        self._snapshot: dict[str, Any] | None = None
        #: The arena file's path, for the trace header (None when built from a model).
        self.arena_file: str | None = None

    def attach(self, bus: SignalBus) -> None:
        super().attach(bus)
        self._channels = []
        for name, cfg in self.config.sensors.items():
            convert = cfg.converter(self.config.body)
            self._channels.append(_Channel(bus[name], 1.0 / cfg.rate_hz, convert))

    def check(self) -> None:
        """Build the world once, so that a robot that does not fit the arena fails early.

        Raises ValueError with a sentence (e.g. the start overlaps a bucket for this body).
        """
        self._snapshot = self._build_world().snapshot()

    def _build_world(self) -> World:
        return World(
            self.arena,
            self.config.body,
            self.config.sensors,
            seed=self.seed,
            physics_dt_s=self.physics_dt_s,
        )

    async def open(self) -> None:
        self.world = world = self._build_world()
        self._snapshot = world.snapshot()
        self._t0 = asyncio.get_running_loop().time()
        for ch in self._channels:
            ch.read = world.reader(ch.name)
            ch.count = 0
            ch.due = self._t0
        # Bound once per world: each is used at every control iteration or jump of time.
        self._step_until = world.step_until
        self._set_wheels = world.set_wheels
        self._pending = world.pending
        self._soonest = self._t0
        self._open = True
        self.advance_to(self._t0)

    def next_event_time(self) -> float:
        return self._soonest

    def advance_to(self, t: float) -> None:
        if not self._open:
            return
        self._step_until(t - self._t0)
        limit = t + 1e-9
        soonest = math.inf
        for ch in self._channels:
            due = ch.due
            if due <= limit:
                ch.publish(ch.convert(ch.read()), t)
                count = ch.count = ch.count + 1
                due = ch.due = self._t0 + count * ch.period_s
            if due < soonest:
                soonest = due
        self._soonest = soonest

    def set_motors(self, left: float, right: float) -> None:
        self.last_motors = (left, right)
        self._set_wheels(left, right)

    async def close(self) -> None:
        self.stop_motors()
        self._open = False
        self._soonest = math.inf

    def mission(self) -> Mission | None:
        return self.arena.mission.create(self.arena, self.config)

    def drain_events(self) -> list[BackendEvent]:
        # The world's live list of pending events: asked at every control iteration, it is
        # empty at almost all of them.
        if not self._pending or self.world is None:
            return _NO_EVENTS
        t0 = self._t0
        return [BackendEvent(t0 + e.time_s, e.kind, e.data) for e in self.world.drain_events()]

    def pose(self) -> tuple[float, float, float] | None:
        return self.world.pose if self.world is not None else None

    def live_pose(self) -> LivePose | None:
        return self.world.state if self.world is not None else None

    def summary(self) -> dict[str, Any]:
        if self.world is None:
            return {}
        return {"distance_m": round(self.world.travel_m, 4), "arena": self.arena.name}

    def header(self) -> dict[str, Any]:
        snapshot = self._snapshot or self._build_world().snapshot()
        out = {"type": self.kind, "physics_dt_s": self.physics_dt_s, "arena": snapshot}
        if self.arena_file is not None:
            out["arena_file"] = self.arena_file
        return out
