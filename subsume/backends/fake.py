"""A scripted backend for tests: sensor values are functions of time, motors are logged.

>>> from subsume.core.signals import Signal, SignalBus
>>> bus = SignalBus(); _ = bus.add(Signal("light", (0.0,), period_s=0.1))
>>> fake = FakeBackend({"light": lambda t: (t,)})
>>> fake.attach(bus)
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from subsume.backends.base import Backend, BackendConfig, BackendEvent, RunContext, SteppedBackend
from subsume.core.signals import Signal, SignalBus

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = ["FakeBackend", "FakeBackendConfig"]

Script = Callable[[float], Any]
_NO_EVENTS: list[BackendEvent] = []


class FakeBackendConfig(BackendConfig):
    """A scripted backend for tests: every sensor keeps its initial value."""

    type: Literal["fake"] = "fake"
    virtual_time: ClassVar[bool] = True

    def create(self, robot: RobotConfig, context: RunContext) -> Backend:
        return FakeBackend()


class _Group:
    """Signals in a row of the bus with the same period: published together, in order."""

    __slots__ = ("count", "members", "next_at", "period_s", "t0")

    def __init__(
        self,
        period_s: float,
        t0: float,
        members: list[tuple[Callable[[Any, float], None], Script | None, Signal[Any]]],
    ) -> None:
        self.period_s = period_s
        self.t0 = t0
        self.next_at = t0
        self.count = 0
        self.members = members


class FakeBackend(SteppedBackend):
    """Publishes each sensor signal at its own rate with values from a script.

    ``script`` maps a signal name to a function of time; signals without a script keep
    publishing their initial value. ``events`` maps times to events to report.
    Every :meth:`set_motors` call is logged in :attr:`motor_log` as ``(time, left, right)``.
    """

    kind: ClassVar[str] = "fake"
    virtual_time: ClassVar[bool] = True

    def __init__(
        self,
        script: Mapping[str, Script] | None = None,
        *,
        sensors: Iterable[str] | None = None,
        events: Iterable[BackendEvent] = (),
    ) -> None:
        super().__init__()
        self.script = dict(script or {})
        self._names = None if sensors is None else list(sensors)
        self._signals: list[Signal[Any]] = []
        self._groups: list[_Group] = []
        self._t0 = 0.0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._pending_events = sorted(events, key=lambda e: e.time_s)
        self._events: list[BackendEvent] = []
        self.motor_log: list[tuple[float, float, float]] = []
        self.opened = False
        self.closed = False

    def attach(self, bus: SignalBus) -> None:
        super().attach(bus)
        names = self._names if self._names is not None else [n for n in bus if n != "motor"]
        self._signals = [bus[n] for n in names if math.isfinite(bus[n].period_s)]

    async def open(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._t0 = self._loop.time()
        # Signals in a row with the same period are due together: one check per group, in
        # the bus's order (the order they are published in, and so their readers wake in).
        self._groups = []
        for sig in self._signals:
            member = (sig.publish, self.script.get(sig.name), sig)
            if self._groups and self._groups[-1].period_s == sig.period_s:
                self._groups[-1].members.append(member)
            else:
                self._groups.append(_Group(sig.period_s, self._t0, [member]))
        self._soonest = self._t0
        self.opened = True
        self.advance_to(self._t0)

    def next_event_time(self) -> float:
        if not self.opened or self.closed:
            return math.inf
        return self._soonest

    def advance_to(self, t: float) -> None:
        # Once per instant of a run: one pass over the groups, no min() over another list.
        due = t + 1e-12
        soonest = math.inf
        for group in self._groups:
            at = group.next_at
            if at <= due:
                for publish, fn, sig in group.members:
                    publish(fn(t) if fn is not None else sig.value, t)
                group.count = c = group.count + 1
                group.next_at = at = group.t0 + c * group.period_s
            if at < soonest:
                soonest = at
        self._soonest = soonest
        if self._pending_events:
            while self._pending_events and self._pending_events[0].time_s <= t:
                self._events.append(self._pending_events.pop(0))

    def set_motors(self, left: float, right: float) -> None:
        now = self._loop.time() if self._loop is not None else 0.0
        self.last_motors = (left, right)
        self.motor_log.append((now, left, right))

    async def close(self) -> None:
        if not self.closed:
            self.stop_motors()
            self.closed = True

    def drain_events(self) -> list[BackendEvent]:
        if not self._events:
            return _NO_EVENTS
        out, self._events = self._events, []
        return out
