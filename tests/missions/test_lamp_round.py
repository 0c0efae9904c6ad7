"""robot4's lamps are the lamps mission's: its world rule reaches the lit bulb and lights the
next, by the arena's schedule; the run ends through the mission alone."""

from __future__ import annotations

from typing import Any

import pytest
from conftest import REPO

from subsume.backends.base import BackendEvent
from subsume.backends.sim.backend import SimBackend
from subsume.backends.sim.world import World, derive_rng
from subsume.core.files import load_robot
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.missions.explore import ExploreMissionConfig
from subsume.missions.lamps import LampSchedule, LampsMissionConfig
from subsume.schema.arena import ArenaConfig, Lamp, Pose
from subsume.schema.robot import BodyConfig

BODY = BodyConfig()
ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")


def arena(**fields: Any) -> ArenaConfig:
    """A bare 3 m arena, the robot heading east from (0.5, 1.5), overridden by ``fields``."""
    base: dict[str, Any] = {
        "name": "test",
        "size_m": (3.0, 3.0),
        "lamps": [Lamp(position_m=(2.7, 2.7))],
        "start": Pose(x_m=0.5, y_m=1.5, heading_deg=0.0),
    }
    base.update(fields)
    return ArenaConfig(**base)


def drive(w: World, power: float, until_s: float) -> None:
    w.set_wheels(power, power)
    w.step_until(until_s)


def test_reaching_the_lit_lamp_records_bulb_reached_and_lights_the_next() -> None:
    w = World(arena(lamps=[Lamp(position_m=(2.0, 1.5)), Lamp(position_m=(0.5, 2.6))]), BODY, {}, 1)
    assert w.lit_lamp == 0
    drive(w, 1.0, 8.0)
    assert (w.lamps_reached, w.lit_lamp) == (1, 1)
    [event] = [e for e in w.drain_events() if e.kind == "bulb_reached"]
    assert event.data == {"lamp": 0, "next": 1, "count": 1}
    # The robot's centre is within reach_radius_m when it crosses x = 2.0 - 0.25.
    assert event.time_s == pytest.approx((2.0 - 0.25 - 0.5) / 0.25, abs=0.05)


def test_an_unlit_lamp_is_not_reached() -> None:
    w = World(arena(lamps=[Lamp(position_m=(2.7, 2.7)), Lamp(position_m=(2.0, 1.5))]), BODY, {}, 1)
    drive(w, 1.0, 8.0)
    assert (w.lamps_reached, w.lit_lamp) == (0, 0)


def test_a_single_lamp_counts_again_only_after_the_robot_has_left_it() -> None:
    w = World(arena(lamps=[Lamp(position_m=(2.0, 1.5))]), BODY, {}, 1)
    drive(w, 1.0, 8.0)
    assert (w.lamps_reached, w.lit_lamp) == (1, 0)
    drive(w, -1.0, 12.0)
    drive(w, 1.0, 20.0)
    assert w.lamps_reached == 2


def test_the_world_s_bulbs_end_the_run_through_the_mission_once_it_has_its_goal() -> None:
    cfg = arena(lamps=[Lamp(position_m=(2.0, 1.5))], end_after_bulbs=2)
    mission = LampsMissionConfig().create(cfg, ROBOT4)
    w = World(cfg, BODY, {}, 1)
    for power, until_s in [(1.0, 8.0), (-1.0, 12.0)]:
        drive(w, power, until_s)
        for e in w.drain_events():
            mission.on_event(BackendEvent(e.time_s, e.kind, e.data))
    assert (mission.bulbs, mission.finished()) == (1, False)
    drive(w, 1.0, 20.0)
    for e in w.drain_events():
        mission.on_event(BackendEvent(e.time_s, e.kind, e.data))
    assert (mission.bulbs, mission.finished()) == (2, True)


def test_a_simulated_run_stops_as_finished_at_the_iteration_that_reaches_the_goal() -> None:
    cfg = arena(lamps=[Lamp(position_m=(2.0, 1.5))], end_after_bulbs=1)
    backend = SimBackend(ROBOT4, cfg, seed=2)
    result = run_virtual(Session(ROBOT4, backend=backend, seed=2, duration_s=120.0).run())
    reached = [e for e in result.events if e.kind == "bulb_reached"]
    assert result.stopped_by == "finished" and len(reached) == 1
    assert 0.0 <= result.sim_time_s - reached[0].time_s <= 0.05 + 1e-9


def test_in_an_arena_with_another_mission_the_first_lamp_stays_lit_and_is_never_reached() -> None:
    cfg = arena(
        lamps=[Lamp(position_m=(2.0, 1.5)), Lamp(position_m=(0.5, 2.6))],
        mission=ExploreMissionConfig(),
    )
    w = World(cfg, BODY, {}, 1)
    drive(w, 1.0, 8.0)
    assert (w.lamps_reached, w.lit_lamp) == (0, 0)
    assert w.state.x_m > 2.0 - 0.25  # it did drive through the first lamp's radius
    assert not [e for e in w.drain_events() if e.kind == "bulb_reached"]


def test_the_sequential_schedule_takes_the_next_index_and_wraps() -> None:
    schedule = LampSchedule("sequential", [(0, 0), (1, 0), (2, 0)], 0, derive_rng(1, "world"))
    assert [schedule.after(i) for i in (0, 1, 2)] == [1, 2, 0]


def test_the_random_schedule_never_picks_the_lamp_just_reached() -> None:
    positions = [(float(i), 0.0) for i in range(4)]
    schedule = LampSchedule("random", positions, 0, derive_rng(1, "world"))
    current, seen = 0, set()
    for _ in range(200):
        nxt = schedule.after(current)
        assert nxt != current
        seen.add(nxt)
        current = nxt
    assert seen == {0, 1, 2, 3}


def test_the_nearest_schedule_visits_every_lamp_before_repeating() -> None:
    positions = [(0.0, 0.0), (1.0, 0.0), (3.0, 0.0), (6.0, 0.0)]
    schedule = LampSchedule("nearest", positions, 0, derive_rng(1, "world"))
    order = [0]
    for _ in range(6):
        order.append(schedule.after(order[-1]))
    assert order[:4] == [0, 1, 2, 3]
    assert len(set(order[3:7])) == 4


def test_the_farthest_schedule_jumps_to_the_farthest_unlit_lamp() -> None:
    positions = [(0.0, 0.0), (1.0, 0.0), (3.0, 0.0), (6.0, 0.0)]
    schedule = LampSchedule("farthest", positions, 0, derive_rng(1, "world"))
    assert schedule.after(0) == 3
    assert schedule.after(3) == 1
    assert schedule.after(1) == 2


def test_a_random_arena_lights_what_the_seed_s_world_stream_draws() -> None:
    # The stream keeps its old name: another would light other lamps for every seed.
    lamps = [Lamp(position_m=p) for p in [(2.0, 1.5), (2.5, 0.5), (0.5, 2.5), (2.7, 2.7)]]
    for seed in (1, 2, 3, 4):
        w = World(arena(lamps=lamps, next_lamp="random"), BODY, {}, seed)
        drive(w, 1.0, 8.0)
        [event] = [e for e in w.drain_events() if e.kind == "bulb_reached"]
        schedule = LampSchedule("random", w.lamp_positions_m, 0, derive_rng(seed, "world"))
        assert event.data["next"] == schedule.after(0) == w.lit_lamp
