"""Mission scoring as an observer of the run: events as they happen, the pose each iteration."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from subsume.backends.base import BackendEvent, SteppedBackend
from subsume.core.observer import Observer, RunView
from subsume.missions.base import Mission

if TYPE_CHECKING:
    from subsume.motor import MotorState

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
