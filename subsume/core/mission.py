"""What a mission is to the run: the object that scores it, and the observer that feeds it.

A mission sees every event of the run (the world's contacts and bulbs, the behaviours' own
events) and, where it asks for it, the robot's true pose at every control iteration; it may
end the episode and reports its figures as a flat mapping of named :class:`Metric` values.
The built-in missions and the arena file's ``mission:`` models are in :mod:`subsume.missions`.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Literal

from subsume.core.backend import BackendEvent, LivePose, SteppedBackend
from subsume.core.observer import Observer, RunView

if TYPE_CHECKING:
    from subsume.core.motor import MotorState

__all__ = ["Metric", "MetricKind", "MetricValue", "Mission", "MissionObserver"]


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


__all__ = ["MissionObserver", "pose_scorer"]


def pose_scorer(
    stepped: SteppedBackend | None, mission: Mission
) -> Callable[[float], Sequence[BackendEvent]] | None:
    """The per-iteration call of a mission that scores where the robot went (simulation only):
    the mission's own fast path on the backend's live pose where both have one."""
    if stepped is None or not mission.needs_pose:
        return None
    live = stepped.live_pose()
    if live is not None:
        fast = mission.pose_scorer(live)
        if fast is not None:
            return fast
    pose_of = stepped.pose
    on_iteration = mission.on_iteration

    def score(now: float) -> list[BackendEvent]:
        pose = pose_of()
        return [] if pose is None else on_iteration(now, pose)

    return score


class MissionObserver(Observer):
    """Feeds ``mission`` every event and, in simulation, the robot's pose every iteration;
    the events it scores (a bulb reached...) go back into the run."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self._run: RunView | None = None
        self._score: Callable[[float], Sequence[BackendEvent]] | None = None

    def start(self, run: RunView) -> None:
        self._run = run
        self._score = pose_scorer(run.stepped, self.mission)

    def iteration(self, now: float, state: MotorState) -> None:
        score = self._score
        if score is not None:
            events = score(now)
            if events:
                record = self._run.record_event  # type: ignore[union-attr]
                for ev in events:
                    record(ev)

    def event(self, event: BackendEvent) -> None:
        self.mission.on_event(event)
        if event.kind == "reload" and self._run is not None:
            # The mission's fast path is asked again after a reload (see Mission.pose_scorer).
            self._score = pose_scorer(self._run.stepped, self.mission)
