"""What a mission is: a config model that builds the object scoring one run.

A mission sees every event of the run (the world's contacts and bulbs, the behaviours' own
events) and, where it asks for it, the robot's true pose at every control iteration (through
:meth:`Mission.on_iteration`, or the optional fast path :meth:`Mission.pose_scorer`); it may
end the episode and it reports its figures as a flat mapping of named :class:`Metric` values,
which ``RunResult.metrics``, ``--json``, the run summary and ``batch`` statistics carry
without knowing what they mean. In a simulated arena its config may also add a rule that the
world applies after every physics step (:meth:`MissionConfig.world_rule`: robot4's lamps).

>>> m = NoMission()
>>> m.metrics()
{}
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Protocol

from subsume.config.base import StrictModel

if TYPE_CHECKING:
    from subsume.backends.base import BackendEvent, LivePose
    from subsume.config.arena import ArenaConfig
    from subsume.config.robot import RobotConfig

__all__ = [
    "Metric",
    "MetricValue",
    "Mission",
    "MissionConfig",
    "NoMission",
    "NoMissionConfig",
    "SimulatedWorld",
    "StayDetector",
    "WorldRule",
    "format_metric",
]

_NO_EVENTS: tuple[BackendEvent, ...] = ()

#: What a simulated world calls after every physics step, with the robot's centre ``(x, y)``.
WorldRule = Callable[[float, float], None]


class WorldState(Protocol):
    """The body's state as a world rule sees it: where it is, and which lamp is lit."""

    x_m: float
    y_m: float
    lit_lamp: int | None


class SimulatedWorld(Protocol):
    """What a mission's world rule may use of a simulated world
    (:class:`subsume.backends.sim.world.World`)."""

    @property
    def state(self) -> WorldState: ...
    @property
    def lamp_positions_m(self) -> Sequence[tuple[float, float]]:
        """Each lamp's centre as placed for this seed."""
        ...

    def rng(self, name: str) -> Any:
        """A seeded ``numpy.random.Generator`` for ``name``."""
        ...

    def record(self, kind: Any, data: dict[str, Any]) -> None:
        """Record an event of the world's at the current simulated time."""
        ...


MetricKind = Literal["count", "bool", "seconds", "fraction", "number"]
MetricValue = int | float | bool | None


@dataclass(frozen=True)
class Metric:
    """One figure a mission reports: its kind decides how a batch summarises it.

    ``bool``: the share of episodes where it is true, with a Wilson interval; ``count``,
    ``seconds``, ``fraction``, ``number``: mean and quantiles (None values are left out, and
    their count is reported).
    """

    kind: MetricKind
    description: str


class Mission(abc.ABC):
    """Scores one run. Subclasses set :attr:`METRICS` and fill in the hooks they need."""

    #: Every metric this mission reports, by name, in the order to show them.
    METRICS: ClassVar[Mapping[str, Metric]] = {}
    #: Whether :meth:`on_iteration` needs the robot's true pose (only simulated runs have it).
    needs_pose: ClassVar[bool] = False
    #: The ``bool`` metric that says whether an episode succeeded, for ``batch`` summaries
    #: (``successes``, ``success_rate``, ``success_ci95``); None: no such notion.
    SUCCESS: ClassVar[str | None] = None
    #: Extra keys of a ``batch --json`` combination, each a statistic of one metric:
    #: ``{key: (metric, statistic)}`` (statistics: see :class:`subsume.batch.summary.MetricStats`).
    #: For names that scripts relied on before metrics were generic.
    SUMMARY_ALIASES: ClassVar[Mapping[str, tuple[str, str]]] = {}
    #: False when :meth:`finished` cannot say yes in this run (say, no goal was set): the
    #: runtime then does not ask it at every iteration. Set it per instance where that depends
    #: on the config. A mission that does not override :meth:`finished` is never asked.
    can_finish: bool = True

    def on_event(self, event: BackendEvent) -> None:
        """Called for every event of the run, in order."""
        return None

    def on_iteration(self, now: float, pose: tuple[float, float, float]) -> list[BackendEvent]:
        """Called after every control iteration with the true pose; returns new events."""
        return []

    def pose_scorer(self, pose: LivePose) -> Callable[[float], Sequence[BackendEvent]] | None:
        """Optional fast path for :meth:`on_iteration`, for backends with a live pose.

        Asked when the run starts and again after a reload (``--watch``), so it keeps its
        state on the mission, not in the function (simulated runs:
        ``SteppedBackend.live_pose``). The function it returns is then called after every
        control iteration with the time, *instead of* :meth:`on_iteration`, and must do what
        that would with ``(pose.x_m, pose.y_m, heading)``, reading the live ``pose`` itself:
        it saves the pose tuple and a few calls per iteration. None (the default):
        :meth:`on_iteration` is called.
        """
        return None

    def finished(self) -> bool:
        """True when the episode may end (say, enough bulbs reached)."""
        return False

    @abc.abstractmethod
    def metrics(self) -> dict[str, MetricValue]:
        """The figures so far, by name (a key for every entry of :attr:`METRICS`)."""

    def summary_line(self) -> str | None:
        """One line for the human run summary; None: every metric as ``name value``."""
        return None


class MissionConfig(StrictModel):
    """Base of every mission's arena-file model (``mission: {type: ..., ...}``)."""

    type: str

    @abc.abstractmethod
    def create(self, arena: ArenaConfig, robot: RobotConfig) -> Mission:
        """The mission object for one run of ``robot`` in ``arena``."""

    def world_rule(self, arena: ArenaConfig, world: SimulatedWorld) -> WorldRule | None:
        """What a simulated ``world`` of ``arena`` does after every physics step for this
        mission, once its contacts are resolved; None (the default): nothing.

        Asked once per world, as it is built (every world of the arena asks, with or without
        a run around it: the serial emulator's and the firmware backend's too). Called at the
        physics rate, so it must be cheap; what it records is drained with the contacts.
        """
        return None


class NoMission(Mission):
    """Scores nothing: a run reports only the framework's own figures."""

    def metrics(self) -> dict[str, MetricValue]:
        return {}


class NoMissionConfig(MissionConfig):
    """``mission: {type: none}``: nothing is scored."""

    type: Literal["none"] = "none"

    def create(self, arena: ArenaConfig, robot: RobotConfig) -> Mission:
        return NoMission()


class StayDetector:
    """Finds the spans in which the robot stays within ``radius_m`` of one point for
    ``after_s`` or more ("trapped", "stalled").

    The point is where the span began; the robot leaving that disc starts a new span from
    where it is. One event per span, when it reaches ``after_s``.
    """

    __slots__ = ("_after", "_anchor", "_fired", "_r2", "count")

    def __init__(self, radius_m: float, after_s: float) -> None:
        self._r2 = radius_m * radius_m
        self._after = after_s
        self._anchor: tuple[float, float, float] | None = None
        self._fired = False
        self.count = 0

    def update(self, now: float, x: float, y: float) -> tuple[float, float, float] | None:
        """Feed one position; returns ``(since_s, x, y)`` of a span that just reached the limit."""
        anchor = self._anchor
        if anchor is None:
            self._anchor = (now, x, y)
            return None
        since, ax, ay = anchor
        dx, dy = x - ax, y - ay
        if dx * dx + dy * dy > self._r2:
            self._anchor = (now, x, y)
            self._fired = False
            return None
        if self._fired:
            return None
        if now - since >= self._after:
            self._fired = True
            self.count += 1
            return anchor
        return None

    def scorer(
        self,
        pose: LivePose,
        report: Callable[[float, tuple[float, float, float]], Sequence[BackendEvent]],
    ) -> Callable[[float], Sequence[BackendEvent]]:
        """:meth:`update` on a live pose, as a mission's :meth:`Mission.pose_scorer`: one call
        per iteration. ``report(now, span)`` makes the events of a span that reaches the limit.

        The same spans as :meth:`update` fed ``(now, pose.x_m, pose.y_m)``, on the same state.
        """
        r2, after = self._r2, self._after

        def score(now: float) -> Sequence[BackendEvent]:
            x = pose.x_m
            y = pose.y_m
            anchor = self._anchor
            if anchor is None:
                self._anchor = (now, x, y)
                return _NO_EVENTS
            since, ax, ay = anchor
            dx, dy = x - ax, y - ay
            if dx * dx + dy * dy > r2:
                self._anchor = (now, x, y)
                self._fired = False
                return _NO_EVENTS
            if self._fired or now - since < after:
                return _NO_EVENTS
            self._fired = True
            self.count += 1
            return report(now, anchor)

        return score


def format_metric(name: str, value: object) -> str:
    """One metric as the human summaries show it: ``bulbs reached 3``, ``trapped no``.

    >>> format_metric("coverage", 0.43751), format_metric("first_bulb_s", None)
    ('coverage 0.438', 'first bulb s -')
    """
    if isinstance(value, bool):
        shown = "yes" if value else "no"
    elif value is None:
        shown = "-"
    elif isinstance(value, float):
        shown = f"{value:.3g}"
    else:
        shown = str(value)
    return f"{name.replace('_', ' ')} {shown}"


def finite_or_none(value: float | None) -> float | None:
    """A figure as JSON can carry it: None for a missing or non-finite value."""
    return None if value is None or not math.isfinite(value) else value
