"""The interface every backend implements: the sim world, the serial link, the fake."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, ClassVar

from subsume.signals import SignalBus

__all__ = ["Backend", "BackendEvent"]


@dataclass(frozen=True, slots=True)
class BackendEvent:
    """Something that happened in the world or on the link (a bulb reached, a contact)."""

    time_s: float
    kind: str
    data: dict[str, Any] = field(default_factory=dict)


class Backend(abc.ABC):
    """Where sensor readings come from and motor powers go.

    Lifecycle: :meth:`attach` (the backend learns the signal bus and may add its own
    signals), then ``async with backend:`` (:meth:`open` / :meth:`close`). While open it
    publishes every sensor signal at that sensor's rate and applies :meth:`set_motors`.
    :meth:`stop_motors` must be safe to call at any time, including after an error.

    A backend with ``virtual_time = True`` also implements ``next_event_time`` and
    ``advance_to`` (see :class:`subsume.vtime.Stepper`) and runs on the virtual-time loop.
    """

    #: The backend type name used in robot files.
    kind: ClassVar[str]
    #: True when the backend advances a world of its own as virtual time moves.
    virtual_time: ClassVar[bool] = False

    def __init__(self) -> None:
        self.bus: SignalBus | None = None
        #: The last (left, right) powers applied, for tests and the conformance suite.
        self.last_motors: tuple[float, float] = (0.0, 0.0)

    def attach(self, bus: SignalBus) -> None:
        """Learn the signal bus (with the robot's sensor signals); add backend signals."""
        self.bus = bus

    @abc.abstractmethod
    async def open(self) -> None:
        """Connect or build the world and publish a first reading of every sensor."""

    @abc.abstractmethod
    def set_motors(self, left: float, right: float) -> None:
        """Apply motor powers in [-1, 1]."""

    def stop_motors(self) -> None:
        """Stop both motors now (best effort, never raises)."""
        self.set_motors(0.0, 0.0)

    @abc.abstractmethod
    async def close(self) -> None:
        """Stop the motors and release everything; safe to call twice."""

    def finished(self) -> bool:
        """True when the world says the episode is over (e.g. enough bulbs reached)."""
        return False

    def drain_events(self) -> list[BackendEvent]:
        """Events since the last call."""
        return []

    def pose(self) -> tuple[float, float, float] | None:
        """The robot's true pose (x_m, y_m, heading_rad) where the backend knows it."""
        return None

    def summary(self) -> dict[str, Any]:
        """Figures for the end-of-run summary (world scores, link counters)."""
        return {}

    def header(self) -> dict[str, Any]:
        """What the trace header should record about this backend (e.g. arena geometry)."""
        return {"type": self.kind}

    async def __aenter__(self) -> Backend:
        await self.open()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.close()
