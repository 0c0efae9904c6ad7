"""The simulated bumper and interior walls: contacts close switches, walls stop and show."""

from __future__ import annotations

from typing import Any

import pytest
from pydantic import ValidationError

from subsume.backends.sim.backend import SimBackend
from subsume.backends.sim.world import SensorConfigs, World
from subsume.core.runtime import make_bus
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.schema.arena import ArenaConfig, Lamp, Pose, Rock, Wall
from subsume.schema.robot import BodyConfig, BumpSensorConfig, RangefinderConfig, RobotConfig
from subsume.sensors.bump import BumpSensorModel
from subsume.sensors.rangefinder import RangefinderModel

BODY = BodyConfig()
R = BODY.radius_m
BUMP = BumpSensorConfig(kind="bump")
#: A wall across the arena at x = 1.5, 0.30 m tall, 0.05 m thick.
ACROSS = Wall(from_m=(1.5, 0.0), to_m=(1.5, 3.0), height_m=0.30)


def arena(heading_deg: float = 0.0, **fields: Any) -> ArenaConfig:
    base: dict[str, Any] = {
        "name": "test",
        "size_m": (3.0, 3.0),
        "lamps": [Lamp(position_m=(2.7, 2.7))],
        "walls": [ACROSS],
        "start": Pose(x_m=1.0, y_m=1.5, heading_deg=heading_deg),
    }
    base.update(fields)
    return ArenaConfig(**base)


def drive(w: World, left: float, right: float, until_s: float) -> None:
    w.set_wheels(left, right)
    w.step_until(until_s)


def distances(w: World, name: str = "range") -> list[float | None]:
    model = w.sensor_model(name)
    assert isinstance(model, RangefinderModel)
    return model.distances()


def bump_world(heading_deg: float = 0.0, **fields: Any) -> World:
    return World(arena(heading_deg, **fields), BODY, {"bump": BUMP}, seed=1)


def test_driving_into_an_interior_wall_stops_at_the_wall_and_records_the_contact() -> None:
    w = bump_world()
    drive(w, 1.0, 1.0, 4.0)
    x, _, _ = w.pose
    assert x == pytest.approx(1.5 - 0.025 - R, abs=0.005)
    assert [(e.kind, e.data) for e in w.drain_events()] == [("wall_contact", {"wall": "walls.0"})]


def test_a_head_on_touch_closes_both_switches_while_it_lasts() -> None:
    w = bump_world()
    assert w.read_raw("bump") == (0, 0)
    drive(w, 1.0, 1.0, 4.0)
    assert w.read_raw("bump") == (1, 1)
    drive(w, -1.0, -1.0, 4.2)
    assert w.read_raw("bump") == (0, 0)


@pytest.mark.parametrize(("heading_deg", "switches"), [(40.0, (0, 1)), (-40.0, (1, 0))])
def test_a_touch_to_one_side_of_the_heading_closes_that_sides_switch(
    heading_deg: float, switches: tuple[int, int]
) -> None:
    # Heading 40 degrees left of the wall's normal: the wall is met on the right. Read just
    # after the touch: pushing on, the stalled wheels let the wall square the robot up.
    w = bump_world(heading_deg)
    w.set_wheels(1.0, 1.0)
    while not w.has_events:
        w.step()
    drive(w, 1.0, 1.0, w.time_s + 0.5)
    assert w.read_raw("bump") == switches


def test_a_touch_behind_the_bumper_closes_nothing() -> None:
    w = bump_world(180.0, start=Pose(x_m=1.5 - 0.025 - R - 0.05, y_m=1.5, heading_deg=180.0))
    drive(w, -1.0, -1.0, 2.0)
    model = w.sensor_model("bump")
    assert isinstance(model, BumpSensorModel)
    assert model.contact_angles()  # touching, with its back
    assert w.read_raw("bump") == (0, 0)


def test_the_bumper_feels_a_low_rock_the_rangefinders_miss() -> None:
    rock = Rock(position_m=(1.0 + R + 0.3, 1.5), radius_m=0.08)
    sensors: SensorConfigs = {
        "bump": BUMP,
        "range": RangefinderConfig(kind="rangefinder", count=1, angles_deg=[0.0], noise_std_v=0),
    }
    w = World(arena(walls=[], rocks=[rock]), BODY, sensors, seed=1)
    drive(w, 1.0, 1.0, 3.0)
    assert w.read_raw("bump") == (1, 1)
    assert distances(w) == [None]


def test_a_rangefinder_sees_an_interior_wall_as_tall_as_its_mount() -> None:
    sensor = RangefinderConfig(
        kind="rangefinder", count=1, angles_deg=[0.0], mount_height_m=0.12, noise_std_v=0.0
    )
    tall = World(arena(), BODY, {"range": sensor}, seed=1)
    low = World(
        arena(walls=[ACROSS.model_copy(update={"height_m": 0.10})]), BODY, {"range": sensor}, seed=1
    )
    [distance] = distances(tall)
    assert distance == pytest.approx(1.5 - 0.025 - 1.0 - R, abs=0.002)
    assert distances(low) == [None]


def test_an_interior_wall_defaults_to_the_outer_walls_height() -> None:
    w = World(arena(walls=[Wall(from_m=(1.5, 0), to_m=(1.5, 3))], wall_height_m=0.2), BODY, {}, 1)
    assert w.snapshot()["walls"][4] == {
        "from_m": [1.5, 0.0],
        "to_m": [1.5, 3.0],
        "height_m": 0.2,
        "thickness_m": 0.05,
    }


def test_an_arena_without_interior_walls_has_the_same_snapshot_as_before() -> None:
    walls = World(arena(walls=[]), BODY, {}, 1).snapshot()["walls"]
    assert len(walls) == 4
    assert all(set(w) == {"from_m", "to_m", "height_m"} for w in walls)


def test_a_start_on_an_interior_wall_is_refused() -> None:
    with pytest.raises(ValueError, match="overlaps interior wall 0"):
        World(arena(start=Pose(x_m=1.45, y_m=1.5)), BODY, {}, 1)


def test_wall_ends_outside_the_arena_are_reported_at_their_own_path() -> None:
    with pytest.raises(ValidationError) as caught:
        arena(walls=[Wall(from_m=(1.0, 1.0), to_m=(3.5, 1.0)), Wall(from_m=(1, 2), to_m=(1, 2))])
    assert [(e["loc"], e["msg"]) for e in caught.value.errors()] == [
        (("walls", 0, "to_m"), "(3.5, 1) is outside the 3 m x 3 m arena"),
        (("walls", 1, "to_m"), "a wall needs two different ends"),
    ]


def test_the_sim_backend_publishes_the_bumper_as_two_booleans() -> None:
    config = RobotConfig.model_validate(
        {
            "robot": "bumper",
            "sensors": {"bump": {"kind": "bump"}},
            "motor": {"moves": {"forward": [1.0, 1.0]}},
            "behaviours": [
                {
                    "name": "go",
                    "type": "t_scripted",
                    "priority": 1,
                    "params": {"script": [[0.0, "forward"]]},
                }
            ],
        }
    )
    assert make_bus(config)["bump"].value == (False, False)
    seen: list[tuple[float, Any]] = []
    session = Session(
        config,
        backend=SimBackend(config, arena(), seed=1),
        seed=1,
        duration_s=4.0,
        on_iteration=lambda rt, state: seen.append((rt.time(), rt.bus["bump"].value)),
    )
    run_virtual(session.run())
    assert {value for _, value in seen} == {(False, False), (True, True)}
    first_press = next(t for t, value in seen if value == (True, True))
    # The body's edge meets the wall's face after (1.5 - 0.025 - R - 1.0) m at 0.25 m/s,
    # plus the motors' spin-up (about 0.03 s), the first control iteration and the bumper's
    # report period (0.05 s each).
    assert first_press == pytest.approx((1.5 - 0.025 - R - 1.0) / BODY.max_speed_m_s, abs=0.15)
