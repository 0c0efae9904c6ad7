from __future__ import annotations

import math
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
import yaml

from subsume.backends.sim.world import SensorConfigs, World, derive_rng
from subsume.missions.base import NoMissionConfig, SimulatedWorld, WorldRule
from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose, Rock
from subsume.schema.robot import (
    BodyConfig,
    LightSensorConfig,
    RangefinderConfig,
    WheelEncoderConfig,
    clamp_power,
)

SIMS = Path(__file__).resolve().parents[3] / "sims"
BODY = BodyConfig()
ENCODER = WheelEncoderConfig(kind="wheel_encoder")
ROBOT4_SENSORS: dict[str, LightSensorConfig | RangefinderConfig | WheelEncoderConfig] = {
    "light": LightSensorConfig(kind="light"),
    "range": RangefinderConfig(kind="rangefinder"),
    "encoder": ENCODER,
}


def arena(**fields: Any) -> ArenaConfig:
    """A bare 3 m arena with one lamp in the far corner, overridden by ``fields``."""
    base: dict[str, Any] = {
        "name": "test",
        "size_m": (3.0, 3.0),
        "lamps": [Lamp(position_m=(2.7, 2.7))],
        "start": Pose(x_m=0.5, y_m=1.5, heading_deg=0.0),
    }
    base.update(fields)
    return ArenaConfig(**base)


def world(cfg: ArenaConfig, seed: int = 1, sensors: SensorConfigs | None = None) -> World:
    return World(cfg, BODY, {"encoder": ENCODER} if sensors is None else sensors, seed=seed)


def ticks(w: World) -> int:
    return w.read_raw("encoder")[0]


def test_driving_forward_in_the_open_reaches_max_speed_and_the_encoder_matches_the_distance() -> (
    None
):
    w = world(arena(size_m=(6.0, 6.0), start=Pose(x_m=0.5, y_m=3.0, heading_deg=0.0)))
    w.set_wheels(1.0, 1.0)
    w.step_until(10.0)
    x, y, heading = w.pose
    travelled = math.hypot(x - 0.5, y - 3.0)
    assert w.velocity[0] == pytest.approx(BODY.max_speed_m_s, rel=0.01)
    assert travelled == pytest.approx(10.0 * BODY.max_speed_m_s, rel=0.02)
    assert ticks(w) / ENCODER.ticks_per_m == pytest.approx(travelled, rel=0.01)
    assert abs(heading) < 1e-6


def test_driving_backwards_counts_the_encoder_down() -> None:
    w = world(arena(start=Pose(x_m=2.0, y_m=1.5, heading_deg=0.0)))
    w.set_wheels(-1.0, -1.0)
    w.step_until(4.0)
    assert w.pose[0] < 1.05
    assert ticks(w) / ENCODER.ticks_per_m == pytest.approx(w.pose[0] - 2.0, rel=0.02)


def test_pushing_against_a_rock_stalls_the_body_and_the_encoder_stops_counting() -> None:
    w = world(arena(rocks=[Rock(position_m=(1.5, 1.5), radius_m=0.1)]))
    w.set_wheels(1.0, 1.0)
    w.step_until(5.0)
    stalled_at = ticks(w)
    x_stalled = w.pose[0]
    w.step_until(10.0)
    assert w.pose[0] == pytest.approx(1.5 - 0.1 - BODY.radius_m, abs=0.005)
    assert abs(w.pose[0] - x_stalled) < 0.002
    assert abs(ticks(w) - stalled_at) <= 1
    assert abs(w.velocity[0]) < 0.01
    assert [e.kind for e in w.drain_events()] == ["rock_contact"]


def test_spinning_in_place_keeps_the_position_and_the_encoder_near_zero() -> None:
    w = world(arena(start=Pose(x_m=1.5, y_m=1.5, heading_deg=0.0)))
    w.set_wheels(-1.0, 1.0)
    w.step_until(10.0)
    x, y, _ = w.pose
    assert math.hypot(x - 1.5, y - 1.5) < 0.005
    assert abs(ticks(w)) <= 1
    expected_rate = 2.0 * BODY.max_speed_m_s / BODY.wheel_base_m
    assert w.velocity[1] == pytest.approx(expected_rate, rel=0.01)


@pytest.mark.parametrize("heading_deg", range(0, 360, 30))
def test_the_robot_cannot_leave_the_arena_driving_full_speed_at_a_wall(heading_deg: int) -> None:
    w = world(arena(start=Pose(x_m=1.5, y_m=1.5, heading_deg=heading_deg)))
    r = BODY.radius_m
    for left, right in [(1.0, 1.0), (1.0, 0.7), (0.6, 1.0), (1.0, 1.0)]:
        w.set_wheels(left, right)
        for _ in range(1500):
            w.step()
            x, y, _ = w.pose
            assert r - 0.005 <= x <= 3.0 - r + 0.005
            assert r - 0.005 <= y <= 3.0 - r + 0.005
    assert any(e.kind == "wall_contact" for e in w.drain_events())


def test_pressing_against_a_wall_is_one_wall_contact() -> None:
    w = world(arena(start=Pose(x_m=2.0, y_m=1.5, heading_deg=0.0)))
    w.set_wheels(1.0, 1.0)
    w.step_until(20.0)
    assert w.pose[0] == pytest.approx(3.0 - BODY.radius_m, abs=0.005)
    assert [(e.kind, e.data) for e in w.drain_events()] == [("wall_contact", {"wall": "east"})]


def test_each_new_touch_of_a_box_rock_is_one_event() -> None:
    rock = Rock(position_m=(1.5, 1.5), shape="box", size_m=(0.2, 0.4), angle_deg=10.0)
    w = world(arena(rocks=[rock]))
    for t, power in [(6.0, 1.0), (8.0, -1.0), (14.0, 1.0)]:
        w.set_wheels(power, power)
        w.step_until(t)
    assert [(e.kind, e.data) for e in w.drain_events()] == [("rock_contact", {"rock": 0})] * 2


def test_a_bucket_contact_is_counted_once_per_touch() -> None:
    w = world(arena(buckets=[Bucket(position_m=(1.5, 1.5))]))
    w.set_wheels(1.0, 1.0)
    w.step_until(8.0)
    assert w.bucket_touches == 1
    w.set_wheels(-1.0, -1.0)
    w.step_until(10.0)
    assert w.bucket_touches == 1
    w.set_wheels(1.0, 1.0)
    w.step_until(15.0)
    assert w.bucket_touches == 2
    contacts = [e for e in w.drain_events() if e.kind == "bucket_contact"]
    assert [e.data for e in contacts] == [{"bucket": 0, "count": 1}, {"bucket": 0, "count": 2}]
    assert contacts[0].time_s == pytest.approx((1.5 - 0.15 - 0.12 - 0.5) / 0.25, abs=0.05)


def test_sliding_round_a_bucket_is_one_touch() -> None:
    # Chipmunk ends and restarts this contact as the robot slides round the bucket.
    w = world(arena(buckets=[Bucket(position_m=(1.5, 1.5))], start=Pose(x_m=0.5, y_m=1.7)))
    w.set_wheels(1.0, 1.0)
    w.step_until(8.0)
    assert w.bucket_touches == 1
    assert [e.kind for e in w.drain_events()].count("bucket_contact") == 1


def _run(w: World) -> list[tuple[Any, ...]]:
    record: list[tuple[Any, ...]] = []
    for i, (left, right) in enumerate([(1.0, 1.0), (1.0, -1.0), (0.4, 1.0), (1.0, 1.0)] * 5):
        w.set_wheels(left, right)
        w.step_until((i + 1) * 1.5)
        record.append((w.pose, w.read_raw("light"), w.read_raw("range"), w.read_raw("encoder")))
    return record


def test_the_same_seed_gives_the_same_trajectory_and_readings_bit_for_bit() -> None:
    cfg = ArenaConfig.model_validate(yaml.safe_load((SIMS / "arena.yaml").read_text()))
    first = _run(World(cfg, BODY, ROBOT4_SENSORS, seed=7))
    second = _run(World(cfg, BODY, ROBOT4_SENSORS, seed=7))
    assert first == second


def test_a_different_seed_gives_different_sensor_noise() -> None:
    cfg = arena()
    a = World(cfg, BODY, ROBOT4_SENSORS, seed=1)
    b = World(cfg, BODY, ROBOT4_SENSORS, seed=2)
    assert [a.read_raw("light") for _ in range(5)] != [b.read_raw("light") for _ in range(5)]
    assert a.pose == b.pose


def test_time_is_the_step_count_times_the_step() -> None:
    w = world(arena())
    for _ in range(1000):
        w.step()
    assert w.time_s == 1000 * 0.01
    w.step_until(10.504)
    assert w.time_s == 1050 * 0.01
    w.step_until(10.505)
    assert w.time_s == 1051 * 0.01


def test_wheel_powers_are_clamped_and_nan_means_stop() -> None:
    w = world(arena())
    w.set_wheels(5.0, 5.0)
    w.step_until(2.0)
    assert w.velocity[0] == pytest.approx(BODY.max_speed_m_s, rel=0.01)
    w.set_wheels(math.nan, math.nan)
    w.step_until(3.0)
    assert abs(w.velocity[0]) < 1e-6


def test_randomised_positions_move_by_at_most_the_jitter_and_repeat_per_seed() -> None:
    cfg = arena(
        buckets=[Bucket(position_m=(1.5, 1.5))],
        rocks=[Rock(position_m=(2.0, 0.6))],
        randomise={"positions_m": 0.1, "start_heading": True},
    )
    snaps = [World(cfg, BODY, {}, seed=s).snapshot() for s in (1, 1, 2)]
    assert snaps[0] == snaps[1]
    assert snaps[0] != snaps[2]
    for snap in snaps:
        bx, by = snap["buckets"][0]["position_m"]
        assert abs(bx - 1.5) <= 0.1 and abs(by - 1.5) <= 0.1
    assert snaps[0]["start"]["heading_rad"] != snaps[2]["start"]["heading_rad"]


def test_a_start_on_top_of_a_bucket_is_refused() -> None:
    with pytest.raises(ValueError, match="overlaps bucket 0"):
        world(arena(buckets=[Bucket(position_m=(0.6, 1.5))]))


def test_the_snapshot_describes_the_arena_for_plots() -> None:
    w = world(arena(buckets=[Bucket(position_m=(1.5, 1.5))], rocks=[Rock(position_m=(2, 1))]))
    snap = w.snapshot()
    assert snap["size_m"] == [3.0, 3.0]
    assert len(snap["walls"]) == 4
    assert snap["buckets"] == [{"position_m": [1.5, 1.5], "radius_m": 0.15, "height_m": 0.4}]
    assert snap["rocks"][0]["shape"] == "round"
    assert snap["lamps"][0]["position_m"] == [2.7, 2.7]
    assert snap["lit_lamp"] == 0


def test_reading_an_unknown_sensor_names_the_known_ones() -> None:
    with pytest.raises(KeyError, match="encoder"):
        world(arena()).read_raw("sonar")


@pytest.mark.parametrize("name", ["arena.yaml", "cluttered.yaml", "open.yaml"])
def test_every_arena_file_runs_with_robot4s_sensors(name: str) -> None:
    cfg = ArenaConfig.model_validate(yaml.safe_load((SIMS / name).read_text()))
    w = World(cfg, BODY, ROBOT4_SENSORS, seed=3)
    w.set_wheels(0.8, 1.0)
    w.step_until(5.0)
    assert len(w.read_raw("light")) == 4
    assert len(w.read_raw("range")) == 2


def test_derived_generators_are_independent_per_name_and_repeat_per_seed() -> None:
    a = derive_rng(5, "sensor:light").standard_normal(3)
    assert np.array_equal(a, derive_rng(5, "sensor:light").standard_normal(3))
    assert not np.array_equal(a, derive_rng(5, "sensor:range").standard_normal(3))


def test_pending_events_stay_one_list_that_a_drain_empties() -> None:
    w = world(arena(rocks=[Rock(position_m=(1.5, 1.5), radius_m=0.1)]))
    pending = w.pending
    w.set_wheels(1.0, 1.0)
    w.step_until(5.0)
    assert w.has_events and [e.kind for e in pending] == ["rock_contact"]
    drained = w.drain_events()
    assert [e.kind for e in drained] == ["rock_contact"]
    assert w.pending is pending and not pending and not w.has_events


def test_a_sensor_s_reader_reads_what_read_raw_reads_and_an_unknown_name_is_named() -> None:
    w = world(arena())
    w.set_wheels(1.0, 1.0)
    w.step_until(1.0)
    assert w.reader("encoder")() == w.read_raw("encoder") == (ticks(w),)
    for read in (w.reader, w.read_raw):
        with pytest.raises(KeyError, match="no sensor named 'sonar' \\(sensors: encoder\\)"):
            read("sonar")


def test_set_wheels_clamps_every_kind_of_value_as_clamp_power_does() -> None:
    w = world(arena())
    nan, inf = math.nan, math.inf
    values: list[float] = [nan, inf, -inf, 2, -2, 1, -1, 0, 1.0, -1.0, 0.0, -0.0, 0.5, -0.75]
    values += [math.nextafter(1.0, 2.0), math.nextafter(-1.0, -2.0), 1e-300]
    for v in values:
        w.set_wheels(v, -v)
        for got, want in zip(w.wheels, (clamp_power(v), clamp_power(-v)), strict=True):
            assert repr(got) == repr(want) and type(got) is type(want), v


def reference_steps(steps: int, dt: float, t_s: float) -> int:
    """The steps ``step_until`` must have taken: whole steps ``k`` with ``k * dt + dt / 2 <= t``,
    written out with no shared state."""
    while steps * dt + 0.5 * dt <= t_s:
        steps += 1
    return steps


@pytest.mark.parametrize("dt", [0.01, 0.005, 1 / 60, 0.002, 1 / 3, 0.1])
def test_step_until_takes_exactly_the_steps_that_fit_to_half_a_step(dt: float) -> None:
    w = World(arena(), BODY, {"encoder": ENCODER}, seed=1, physics_dt_s=dt)
    assert w.physics_dt_s == dt
    taken: list[int] = []

    def counting_step() -> None:  # the physics is not what is checked here
        w._steps += 1
        taken.append(w._steps)

    w.step = counting_step  # type: ignore[method-assign]
    rng = np.random.default_rng(7)
    targets: list[float] = [-1.0, 0.0, 0.25 * dt, 0.5 * dt]
    t = 0.0
    for _ in range(400):
        t += float(rng.uniform(0.0, 7.0 * dt))
        k = round(t / dt)
        # Random times, and the boundaries themselves with their neighbouring floats.
        edge = k * dt + 0.5 * dt
        targets += [t, math.nextafter(edge, -math.inf), edge, math.nextafter(edge, math.inf)]
    targets += [math.nan, t]
    steps = 0
    for target in targets:
        expected = reference_steps(steps, dt, target)
        w.step_until(target)
        assert w._steps == expected, (dt, target)
        steps = expected
    assert taken == list(range(1, steps + 1))


class RuleProbe(NoMissionConfig):
    """A mission whose world rule notes what it is given, and how many events are pending."""

    def world_rule(self, arena: ArenaConfig, world: SimulatedWorld) -> WorldRule:
        def rule(x: float, y: float) -> None:
            state = world.state
            RULE_CALLS.append((x, y, state.x_m, state.y_m, len(cast(World, world).pending)))

        return rule


RULE_CALLS: list[tuple[float, float, float, float, int]] = []


def test_the_mission_s_world_rule_runs_after_every_step_once_the_contacts_are_in() -> None:
    RULE_CALLS.clear()
    cfg = arena(rocks=[Rock(position_m=(1.0, 1.5), radius_m=0.1)]).model_copy(
        update={"mission": RuleProbe()}
    )
    w = world(cfg)
    w.set_wheels(1.0, 1.0)
    w.step_until(3.0)
    assert len(RULE_CALLS) == 300
    assert all(x == sx and y == sy for x, y, sx, sy, _ in RULE_CALLS)
    [contact] = w.drain_events()
    first_seen = next(i for i, call in enumerate(RULE_CALLS) if call[4])
    assert round(contact.time_s / 0.01) == first_seen + 1
