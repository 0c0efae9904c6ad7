"""The interface every backend implements: where readings come from and powers go.

A backend is a plug-in: its robot-file model is a :class:`~subsume.schema.backend.BackendConfig`
subclass registered under its ``type``, whose ``create`` builds the :class:`Backend` for a
run. Backends that advance a world of their own in virtual time are stepped backends
(:class:`SteppedBackend`). Backend authors import these names from
:mod:`subsume.backends.base`.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from types import TracebackType
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from subsume.core.signals import SignalBus

if TYPE_CHECKING:
    import asyncio
    from collections.abc import Sequence

    from subsume.core.mission import Mission
    from subsume.core.observer import Observer

__all__ = ["Backend", "BackendEvent", "LivePose", "SteppedBackend"]


@dataclass(frozen=True, slots=True)
class BackendEvent:
    """Something that happened in the world or on the link (a bulb reached, a contact)."""

    time_s: float
    kind: str
    data: dict[str, Any] = field(default_factory=dict)


class LivePose(Protocol):
    """An object that always holds the robot's true pose, updated in place as the world steps.

    ``heading_rad`` is not wrapped to [-pi, pi] (:meth:`SteppedBackend.pose` wraps it). For a
    reader that looks at the pose every control iteration and wants no call per look (see
    :meth:`subsume.missions.base.Mission.pose_scorer`).
    """

    @property
    def x_m(self) -> float: ...
    @property
    def y_m(self) -> float: ...
    @property
    def heading_rad(self) -> float: ...


class Backend(abc.ABC):
    """Where sensor readings come from and motor powers go.

    Lifecycle: :meth:`attach` (the backend learns the signal bus and may add its own
    signals), then ``async with backend:`` (:meth:`open` / :meth:`close`). While open it
    publishes every sensor signal at that sensor's rate and applies :meth:`set_motors`.
    :meth:`stop_motors` must be safe to call at any time, including after an error.

    A backend with ``virtual_time = True`` also implements ``next_event_time`` and
    ``advance_to`` (see :class:`subsume.core.vtime.Stepper`) and runs on the virtual-time loop.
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

    def drain_events(self) -> list[BackendEvent]:
        """Events since the last call."""
        return []

    def summary(self) -> dict[str, Any]:
        """Figures for the end-of-run summary (link counters, distance travelled)."""
        return {}

    def header(self) -> dict[str, Any]:
        """What the trace header should record about this backend (e.g. arena geometry)."""
        return {"type": self.kind}

    def observers(self) -> Sequence[Observer]:
        """Observers the backend adds to its run (ROS 2 publishes the winner through one)."""
        return ()

    def new_loop(self) -> asyncio.AbstractEventLoop | None:
        """A loop of the backend's own for ``Session.run_sync`` (ROS 2 on ``/clock``), or
        None for the usual one."""
        return None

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


class SteppedBackend(Backend):
    """A backend with a world of its own, stepped inline as virtual time advances.

    Besides :class:`Backend` it implements ``next_event_time`` and ``advance_to`` (see
    :class:`subsume.core.vtime.Stepper`), knows the robot's true pose, and may carry a mission that
    scores the run.
    """

    virtual_time: ClassVar[bool] = True

    @abc.abstractmethod
    def next_event_time(self) -> float:
        """The virtual time of the next reading due (``math.inf``: none)."""

    @abc.abstractmethod
    def advance_to(self, t: float) -> None:
        """Advance the world to ``t`` and publish every reading due by then."""

    def pose(self) -> tuple[float, float, float] | None:
        """The robot's true pose (x_m, y_m, heading_rad)."""
        return None

    def live_pose(self) -> LivePose | None:
        """The pose as a live object, for per-iteration readers (None: ask :meth:`pose`).

        Optional: the default says there is none, and missions then get :meth:`pose`. Asked
        after :meth:`open`, when the control loop starts (and after a reload).
        """
        return None

    def finished(self) -> bool:
        """True when the world says the episode is over.

        Only a backend that overrides it is asked (at every control iteration): one whose
        world never ends an episode leaves it as it is.
        """
        return False

    def mission(self) -> Mission | None:
        """What scores this run (from the arena), or None."""
        return None
