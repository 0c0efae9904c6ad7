"""How a mission is fed: every event, and in simulation the pose after every iteration."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import SimpleNamespace
from typing import Any

from subsume.core.backend import BackendEvent, LivePose, SteppedBackend
from subsume.core.mission import MetricValue, Mission, MissionObserver, pose_scorer
from subsume.core.motor import MotorState

STATE = MotorState(1, 0.0, 0.0, "stop", None, False, False)


class Pose:
    x_m, y_m, heading_rad = 1.0, 2.0, 0.5


class World(SteppedBackend):
    kind = "world"

    def __init__(self, *, live: bool, pose: tuple[float, float, float] | None) -> None:
        super().__init__()
        self.live, self._pose = live, pose

    async def open(self) -> None:
        pass

    def set_motors(self, left: float, right: float) -> None:
        pass

    async def close(self) -> None:
        pass

    def next_event_time(self) -> float:
        return 1.0

    def advance_to(self, t: float) -> None:
        pass

    def pose(self) -> tuple[float, float, float] | None:
        return self._pose

    def live_pose(self) -> LivePose | None:
        return Pose() if self.live else None


class Bulbs(Mission):
    """Reaches a bulb at every iteration it is told a pose; records what it is told."""

    def __init__(self, *, needs_pose: bool = True, fast: bool = False) -> None:
        self.needs_pose = needs_pose  # type: ignore[misc]
        self.fast = fast
        self.seen: list[Any] = []

    def on_event(self, event: BackendEvent) -> None:
        self.seen.append(event.kind)

    def on_iteration(self, now: float, pose: tuple[float, float, float]) -> list[BackendEvent]:
        self.seen.append(("pose", now, pose))
        return [BackendEvent(now, "bulb")]

    def pose_scorer(self, pose: LivePose) -> Callable[[float], Sequence[BackendEvent]] | None:
        if not self.fast:
            return None

        def fast(now: float) -> list[BackendEvent]:
            self.seen.append(("live", now, pose.x_m))
            return [BackendEvent(now, "bulb"), BackendEvent(now, "bulb")]

        return fast

    def metrics(self) -> dict[str, MetricValue]:
        return {}


def test_without_a_world_or_a_mission_that_needs_the_pose_nothing_is_scored() -> None:
    world = World(live=True, pose=(0.0, 0.0, 0.0))
    assert pose_scorer(None, Bulbs()) is None
    assert pose_scorer(world, Bulbs(needs_pose=False)) is None


def test_the_pose_is_asked_of_the_world_after_each_iteration() -> None:
    mission = Bulbs()
    score = pose_scorer(World(live=True, pose=(1.0, 2.0, 0.5)), mission)
    assert score is not None
    assert [e.kind for e in score(0.05)] == ["bulb"]
    assert mission.seen == [("pose", 0.05, (1.0, 2.0, 0.5))]
    # A world that has no pose yet scores nothing.
    unplaced = pose_scorer(World(live=False, pose=None), mission)
    assert unplaced is not None and unplaced(0.1) == []


def test_a_mission_s_fast_path_reads_the_live_pose_instead() -> None:
    mission = Bulbs(fast=True)
    score = pose_scorer(World(live=True, pose=(9.0, 9.0, 9.0)), mission)
    assert score is not None and len(score(0.05)) == 2
    assert mission.seen == [("live", 0.05, 1.0)]
    # Without a live pose, the fast path cannot be had: the plain one is used.
    slow = pose_scorer(World(live=False, pose=(9.0, 9.0, 9.0)), mission)
    assert slow is not None and len(slow(0.1)) == 1


def test_the_observer_feeds_every_event_and_records_what_the_mission_scores() -> None:
    mission = Bulbs()
    recorded: list[BackendEvent] = []
    world = World(live=False, pose=(1.0, 2.0, 0.5))
    run = SimpleNamespace(stepped=world, record_event=recorded.append)
    observer = MissionObserver(mission)
    observer.start(run)  # type: ignore[arg-type]
    observer.iteration(0.05, STATE)
    assert [(e.time_s, e.kind) for e in recorded] == [(0.05, "bulb")]
    observer.event(BackendEvent(0.06, "contact"))
    assert mission.seen[-1] == "contact"
    # After a reload the scorer is asked for again (the backend may now have a live pose).
    world.live, mission.fast = True, True
    observer.event(BackendEvent(0.1, "reload"))
    observer.iteration(0.15, STATE)
    assert mission.seen[-1] == ("live", 0.15, 1.0) and len(recorded) == 3


def test_the_observer_of_a_mission_that_scores_no_pose_records_nothing() -> None:
    recorded: list[BackendEvent] = []
    observer = MissionObserver(Bulbs(needs_pose=False))
    observer.start(SimpleNamespace(stepped=None, record_event=recorded.append))  # type: ignore[arg-type]
    observer.iteration(0.05, STATE)
    observer.event(BackendEvent(0.1, "reload"))
    observer.iteration(0.1, STATE)
    assert recorded == []


def test_a_mission_scores_nothing_and_never_ends_unless_it_says_otherwise() -> None:
    class Quiet(Mission):
        def metrics(self) -> dict[str, MetricValue]:
            return {}

    quiet = Quiet()
    assert (quiet.needs_pose, quiet.SUCCESS, quiet.can_finish, dict(quiet.METRICS)) == (
        False,
        None,
        True,
        {},
    )
    assert quiet.on_iteration(1.0, (0.0, 0.0, 0.0)) == [] and quiet.on_event(STATE) is None  # type: ignore[arg-type]
    assert (quiet.finished(), quiet.summary_line(), quiet.pose_scorer(Pose())) == (
        False,
        None,
        None,
    )
