"""Observers: what watches a run, called by the run without its knowing who they are.

The trace writer, mission scoring, the live view, the Rerun stream, the progress bar and
the run's own counters are all observers in one list. The run calls :meth:`Observer.start`
once it has opened the backend (the header's moment), :meth:`Observer.iteration` after every
control iteration, :meth:`Observer.event` for every event in order, and :meth:`Observer.end`
with the result on every way out. Override only what you need: the run calls only the
methods a class overrides, so an observer costs nothing where it does nothing.

>>> class CountWins(Observer):
...     def __init__(self) -> None:
...         self.wins = 0
...     def iteration(self, now: float, state: MotorState) -> None:
...         self.wins += state.winner is not None
>>> # Session("robots/robot4.yaml", observers=[CountWins()]).run_sync()
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

from subsume.core.result import MAX_KEPT_EVENTS, RECENT_EVENTS

if TYPE_CHECKING:
    from subsume.core.arbiter import Arbiter
    from subsume.core.backend import Backend, BackendEvent, SteppedBackend
    from subsume.core.behaviour import Behaviour
    from subsume.core.motor import MotorState
    from subsume.core.result import RunResult
    from subsume.core.signals import SignalBus
    from subsume.schema.robot import RobotConfig

__all__ = ["Callback", "Counters", "Observer", "RunView", "hooks"]


class RunView(Protocol):
    """What an observer may read of the run it watches."""

    config: RobotConfig
    seed: int
    backend: Backend
    #: The backend when it steps a world in virtual time (the simulator), else None.
    stepped: SteppedBackend | None
    bus: SignalBus
    #: The layers now running (a hot reload may change them).
    behaviours: list[Behaviour]
    arbiter: Arbiter
    #: The duration the run was asked for (None: until stopped).
    duration_s: float | None
    #: Extra header fields (``robot_file``, ``arena_file``, ...).
    header: dict[str, Any]

    @property
    def wins(self) -> dict[str, int]:
        """Control iterations each behaviour won so far (``none``: nobody proposed)."""
        ...

    @property
    def event_counts(self) -> dict[str, int]:
        """Every event kind so far and how often it happened."""
        ...

    @property
    def recent_events(self) -> deque[BackendEvent]:
        """The latest events."""
        ...

    def time(self) -> float:
        """The run's clock, seconds (virtual time in simulation)."""
        ...

    def record_event(self, event: BackendEvent) -> None:
        """Add an event to the run: every observer hears of it, in order."""
        ...


class Observer:
    """Watches a run; every method does nothing unless overridden."""

    def start(self, run: RunView) -> None:
        """The run is about to start: the backend is open, the clock about to run."""

    def iteration(self, now: float, state: MotorState) -> None:
        """A control iteration ran at ``now`` and sent ``state`` (winner, move, powers)."""

    def event(self, event: BackendEvent) -> None:
        """Something happened (a contact, a failure, a reload...), in the run's order."""

    def end(self, result: RunResult) -> None:
        """The run ended (however it did); ``result`` is what it did."""


def hooks(observers: Iterable[Observer], name: str) -> tuple[Callable[..., None], ...]:
    """The bound ``name`` methods of the observers that override it, in order."""
    base = getattr(Observer, name)
    return tuple(getattr(o, name) for o in observers if getattr(type(o), name, base) is not base)


class Counters(Observer):
    """Who won how often, and the events: the first :data:`MAX_KEPT_EVENTS`, the latest
    :data:`RECENT_EVENTS`, a count of every kind and when each kind was first seen."""

    def __init__(self, names: Sequence[str]) -> None:
        self.wins: dict[str, int] = {name: 0 for name in names}
        self.wins["none"] = 0
        self.events: list[BackendEvent] = []
        self.recent_events: deque[BackendEvent] = deque(maxlen=RECENT_EVENTS)
        self.event_counts: dict[str, int] = {}
        self.first_event_s: dict[str, float] = {}

    def iteration(self, now: float, state: MotorState) -> None:
        self.wins[state.winner or "none"] += 1

    def event(self, event: BackendEvent) -> None:
        kind = event.kind
        count = self.event_counts.get(kind, 0)
        if count == 0:
            self.first_event_s[kind] = event.time_s
        self.event_counts[kind] = count + 1
        if len(self.events) < MAX_KEPT_EVENTS:
            self.events.append(event)
        self.recent_events.append(event)


class Callback(Observer):
    """An ``on_iteration(run, state)`` function as an observer."""

    def __init__(self, on_iteration: Callable[[Any, MotorState], None]) -> None:
        self.on_iteration = on_iteration
        self._run: RunView | None = None

    def start(self, run: RunView) -> None:
        self._run = run

    def iteration(self, now: float, state: MotorState) -> None:
        self.on_iteration(self._run, state)
