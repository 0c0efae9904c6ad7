"""The runtime's per-iteration calls into missions and stepped backends: the optional fast
paths give the same run as the general ones, and only what can end a run is asked."""

from __future__ import annotations

import math
import random
from typing import ClassVar

from conftest import REPO

from subsume.backends.base import BackendEvent
from subsume.backends.sim.backend import SimBackend
from subsume.core.files import load_arena, load_robot
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.missions.base import MetricValue, Mission, StayDetector
from subsume.missions.lamps import LampsMission, LampsMissionConfig

ARENA = load_arena(REPO / "sims" / "arena.yaml")
ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")


def run(mission: Mission | None, duration_s: float, backend: SimBackend | None = None) -> RunResult:
    backend = backend or SimBackend(ROBOT4, ARENA, seed=3)
    result: RunResult = run_virtual(
        Session(ROBOT4, backend=backend, seed=3, mission=mission, duration_s=duration_s).run()
    )
    return result


class Pose:
    """A live pose, as ``SteppedBackend.live_pose`` gives one."""

    def __init__(self) -> None:
        self.x_m = self.y_m = self.heading_rad = 0.0


def test_the_live_pose_scorer_finds_the_spans_that_update_finds() -> None:
    by_update, by_scorer = StayDetector(0.3, 2.0), StayDetector(0.3, 2.0)
    pose = Pose()
    score = by_scorer.scorer(pose, lambda now, span: [BackendEvent(now, "stay", {"span": span})])
    rng = random.Random(5)
    expected, got = [], []
    for k in range(2000):
        now = 0.05 * k
        pose.x_m += rng.gauss(0.0, 0.03)
        pose.y_m += rng.gauss(0.0, 0.03)
        span = by_update.update(now, pose.x_m, pose.y_m)
        if span is not None:
            expected.append((now, span))
        got += [(e.time_s, e.data["span"]) for e in score(now)]
    assert len(expected) >= 3  # the walk both stays and leaves
    assert got == expected and by_scorer.count == by_update.count


class LampsWithoutFastPath(LampsMission):
    def pose_scorer(self, pose: object) -> None:  # type: ignore[override]
        return None


def test_the_lamps_mission_scores_a_run_the_same_through_either_path() -> None:
    cfg = LampsMissionConfig(trapped_radius_m=0.5, trapped_after_s=3.0)
    fast = run(LampsMission(cfg, None), 40.0)
    general = run(LampsWithoutFastPath(cfg, None), 40.0)
    assert fast.metrics["trapped_events"] > 0
    assert fast.metrics == general.metrics
    trapped = [(e.time_s, e.data) for e in fast.events if e.kind == "trapped"]
    assert trapped == [(e.time_s, e.data) for e in general.events if e.kind == "trapped"]


class CountingMission(Mission):
    """A stranger's mission: only the documented hooks, no fast path."""

    needs_pose: ClassVar[bool] = True

    def __init__(self, end_after: int) -> None:
        self.poses: list[tuple[float, float, float]] = []
        self._end_after = end_after

    def on_iteration(self, now: float, pose: tuple[float, float, float]) -> list[BackendEvent]:
        self.poses.append(pose)
        return []

    def finished(self) -> bool:
        return len(self.poses) >= self._end_after

    def metrics(self) -> dict[str, MetricValue]:
        return {"poses": len(self.poses)}


def test_a_mission_without_the_fast_path_gets_every_pose_and_ends_the_run() -> None:
    mission = CountingMission(end_after=50)
    result = run(mission, 60.0)
    assert result.stopped_by == "finished" and result.iterations == 50
    assert len(mission.poses) == 50
    assert all(-math.pi <= h <= math.pi for _, _, h in mission.poses)


class NeverFinishing(CountingMission):
    can_finish = False

    def finished(self) -> bool:
        raise AssertionError("a mission that cannot finish was asked")


def test_a_mission_that_cannot_finish_is_not_asked() -> None:
    result = run(NeverFinishing(end_after=0), 2.0)
    assert result.stopped_by == "duration" and result.iterations == 40


class FinishingWorld(SimBackend):
    """A stepped backend whose world ends the episode after a number of questions."""

    def __init__(self, after: int) -> None:
        super().__init__(ROBOT4, ARENA, seed=3)
        self.asked = 0
        self._after = after

    def finished(self) -> bool:
        self.asked += 1
        return self.asked >= self._after


def test_a_stepped_backend_that_can_finish_is_asked_every_iteration() -> None:
    backend = FinishingWorld(after=30)
    result = run(None, 60.0, backend)
    assert result.stopped_by == "finished" and result.iterations == 30 == backend.asked
