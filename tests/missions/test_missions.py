"""Missions score runs from their events and poses; the runtime only carries the figures."""

from __future__ import annotations

import pytest
from conftest import REPO

import subsume
from subsume.backends.base import BackendEvent
from subsume.core.files import load_arena, load_robot
from subsume.missions.base import StayDetector
from subsume.missions.explore import ExploreMissionConfig, Room
from subsume.missions.lamps import LampsMissionConfig

ARENA = load_arena(REPO / "sims" / "arena.yaml")
ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")


def test_a_stay_is_reported_once_when_it_reaches_its_length() -> None:
    stay = StayDetector(radius_m=0.35, after_s=60.0)
    fired = [t for t in range(0, 200) if stay.update(float(t), 0.1 * (t % 3), 0.0)]
    assert fired == [60]
    assert stay.count == 1


def test_leaving_the_disc_starts_a_new_span() -> None:
    stay = StayDetector(radius_m=0.35, after_s=10.0)
    spans = [t for t in range(40) if stay.update(float(t), 0.0 if t < 15 else 1.0, 0.0)]
    assert spans == [10, 25]


def test_the_lamps_mission_counts_bulbs_buckets_stuck_and_the_first_bulb() -> None:
    mission = LampsMissionConfig().create(ARENA, ROBOT4)
    for event in [
        BackendEvent(3.0, "stuck", {}),
        BackendEvent(12.5, "bulb_reached", {"lamp": 0}),
        BackendEvent(20.0, "bucket_contact", {"bucket": 1}),
        BackendEvent(31.0, "bulb_reached", {"lamp": 1}),
        BackendEvent(32.0, "wall_contact", {"wall": "north"}),
    ]:
        mission.on_event(event)
    m = mission.metrics()
    assert (m["bulbs_reached"], m["first_bulb_s"], m["bucket_contacts"], m["stuck_events"]) == (
        2,
        12.5,
        1,
        1,
    )
    assert (m["reached_bulb"], m["touched_bucket"], m["trapped"]) == (True, True, False)
    assert set(m) == set(mission.METRICS)


def test_the_lamps_mission_reports_trapped_as_an_event_and_a_metric() -> None:
    mission = LampsMissionConfig(trapped_radius_m=0.35, trapped_after_s=60.0).create(ARENA, ROBOT4)
    events = []
    for k in range(1, 1400):
        t = 0.05 * k
        events += mission.on_iteration(t, (1.0 + 0.2 * (k % 2), 1.0, 0.0))
    assert [e.kind for e in events] == ["trapped"]
    assert events[0].time_s == pytest.approx(60.0, abs=0.06)
    assert mission.metrics()["trapped"] is True


def test_end_after_bulbs_ends_the_run_through_the_mission() -> None:
    arena = ARENA.model_copy(update={"end_after_bulbs": 1})
    mission = LampsMissionConfig().create(arena, ROBOT4)
    assert not mission.finished()
    mission.on_event(BackendEvent(1.0, "bulb_reached", {}))
    assert mission.finished()


def test_the_explore_mission_counts_rooms_cells_and_collisions() -> None:
    cfg = ExploreMissionConfig(
        rooms=[
            Room(name="W", from_m=(0, 0), to_m=(1, 1)),
            Room(name="E", from_m=(1, 0), to_m=(2, 1)),
        ],
        cell_m=0.5,
    )
    arena = ARENA.model_copy(update={"size_m": (2.0, 1.0)})
    mission = cfg.create(arena, ROBOT4)
    for i, x in enumerate((0.1, 0.3, 0.6, 0.9)):
        mission.on_iteration(float(i), (x, 0.2, 0.0))
    mission.on_event(BackendEvent(1.0, "rock_contact", {"rock": 0}))
    m = mission.metrics()
    assert (m["rooms_visited"], m["all_rooms"], m["coverage"], m["collisions"]) == (
        1,
        False,
        0.25,
        1,
    )


def test_a_simulated_run_carries_the_arena_s_mission_metrics() -> None:
    result = subsume.run(REPO / "robots" / "robot4.yaml", seed=0, duration_s=60.0)
    assert set(result.metrics) == set(
        subsume.MISSIONS.resolve("lamps")().create(ARENA, ROBOT4).METRICS
    )
    out = result.to_json()
    # robot4's keys of before, kept at the top level for scripts.
    for key in ("bulbs_reached", "bucket_contacts", "stuck_events"):
        assert out[key] == out["metrics"][key]


def test_the_maze_scores_the_wall_follower_s_exploration() -> None:
    result = subsume.run(REPO / "robots" / "wallfollower.yaml", seed=1, duration_s=120.0)
    assert result.metric_kinds["all_rooms"] == "bool"
    assert result.metrics["rooms_visited"] >= 2
    assert 0.1 < result.metrics["coverage"] <= 1.0


def test_a_run_without_a_mission_has_no_metrics() -> None:
    robot = ROBOT4.model_copy(update={"backend": subsume.BACKENDS.resolve("fake")()})
    result = subsume.run(robot, duration_s=1.0)
    assert result.metrics == {}
