from __future__ import annotations

import math
import statistics
from typing import Any

import pymunk
import pytest

from subsume.backends.sim._chipmunk import RayCaster
from subsume.backends.sim.sensors import (
    BULB_SIZE_M2,
    LIGHT_SENSOR_HEIGHT_M,
    NormalStream,
    directional_response,
)
from subsume.backends.sim.world import World, derive_rng
from subsume.calibration import calibrate, calibrate_all
from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose, Rock
from subsume.schema.robot import BodyConfig
from subsume.sensors.calibration import LinearCalibration, SharpIrCalibration
from subsume.sensors.light import LightSensorConfig, LightSensorModel
from subsume.sensors.rangefinder import RangefinderConfig, RangefinderModel, gp2d12_volts

BODY = BodyConfig()
R = BODY.radius_m
LIGHT4 = LightSensorConfig(kind="light")
LIGHT_AHEAD = LightSensorConfig(kind="light", count=1, angles_deg=[0.0], noise_std=0.0)
RANGE_AHEAD = RangefinderConfig(kind="rangefinder", count=1, angles_deg=[0.0], noise_std_v=0.0)
SHARP = SharpIrCalibration()
START = Pose(x_m=0.5, y_m=1.5, heading_deg=0.0)


def arena(**fields: Any) -> ArenaConfig:
    base: dict[str, Any] = {
        "name": "test",
        "size_m": (3.0, 3.0),
        "lamps": [Lamp(position_m=(0.2, 1.0))],
        "start": START,
    }
    base.update(fields)
    return ArenaConfig(**base)


def light_world(cfg: ArenaConfig, sensor: LightSensorConfig = LIGHT4, seed: int = 1) -> World:
    return World(cfg, BODY, {"light": sensor}, seed=seed)


def intensities(w: World) -> list[float]:
    model = w.sensor_model("light")
    assert isinstance(model, LightSensorModel)
    return model.intensities()


def range_world(cfg: ArenaConfig, sensor: RangefinderConfig = RANGE_AHEAD) -> World:
    return World(cfg, BODY, {"range": sensor}, seed=1)


def range_m(w: World) -> tuple[float, ...]:
    return calibrate_all(SHARP, w.read_raw("range"))


# Light ---------------------------------------------------------------------------------


def test_a_lit_lamp_ahead_left_reads_brighter_on_the_left_sensors() -> None:
    w = light_world(arena(lamps=[Lamp(position_m=(1.5, 2.0))]))
    right_far, right, left, left_far = w.read_raw("light")
    assert left > right
    assert left_far > right_far
    assert left == max(right_far, right, left, left_far)


def test_unlit_lamps_emit_nothing() -> None:
    lamps = [Lamp(position_m=(0.2, 1.0)), Lamp(position_m=(1.5, 1.5))]
    dark = intensities(light_world(arena(lamps=lamps, first_lamp=0)))
    lit = intensities(light_world(arena(lamps=lamps, first_lamp=1)))
    assert dark == [0.15] * 4
    assert all(value > 0.16 for value in lit)
    assert min(lit[1:3]) > 0.2


def test_light_falls_with_the_square_of_the_distance_over_the_bulbs_height() -> None:
    sensor_x = START.x_m + R
    d0 = (0.25 - LIGHT_SENSOR_HEIGHT_M) ** 2 + BULB_SIZE_M2

    def above_ambient(distance: float) -> float:
        cfg = arena(lamps=[Lamp(position_m=(sensor_x + distance, 1.5))])
        return intensities(light_world(cfg, LIGHT_AHEAD))[0] - 0.15

    near, far = above_ambient(1.0), above_ambient(2.0)
    assert near / far == pytest.approx((2.0**2 + d0) / (1.0**2 + d0), rel=1e-9)
    assert 3.5 < near / far < 4.0


def test_a_lamp_near_ahead_saturates_and_one_two_metres_away_still_shows() -> None:
    sensor_x = START.x_m + R
    near = light_world(arena(lamps=[Lamp(position_m=(sensor_x + 0.3, 1.5))]), LIGHT_AHEAD)
    far = light_world(arena(lamps=[Lamp(position_m=(sensor_x + 2.0, 1.5))]), LIGHT_AHEAD)
    assert intensities(near)[0] == pytest.approx(1.0, abs=0.05)
    assert intensities(far)[0] > 0.15 + 0.02


def test_ambient_alone_reads_near_ambient_with_low_spread() -> None:
    w = light_world(arena())
    values = [v for _ in range(250) for v in calibrate_all(LIGHT4.calibration, w.read_raw("light"))]
    assert statistics.fmean(values) == pytest.approx(0.15, abs=0.002)
    assert 0.002 < statistics.stdev(values) < 0.01


def test_a_bucket_between_the_robot_and_the_lamp_casts_a_shadow() -> None:
    lamps = [Lamp(position_m=(2.2, 1.5))]
    buckets = [Bucket(position_m=(1.4, 1.5))]
    shadowed = intensities(light_world(arena(lamps=lamps, buckets=buckets)))
    unshadowed = intensities(light_world(arena(lamps=lamps, buckets=buckets, shadows=False)))
    assert shadowed == [0.15] * 4
    assert min(unshadowed[1:3]) > 0.17


def test_a_low_rock_casts_no_shadow() -> None:
    lamps = [Lamp(position_m=(2.2, 1.5))]
    clear = intensities(light_world(arena(lamps=lamps)))
    with_rock = intensities(light_world(arena(lamps=lamps, rocks=[Rock(position_m=(1.4, 1.5))])))
    assert with_rock == clear


def test_raw_light_counts_invert_the_sensors_calibration() -> None:
    calibration = LinearCalibration(scale=2.0 / 1023.0, offset=0.1)
    sensor = LightSensorConfig(
        kind="light", count=1, angles_deg=[0.0], noise_std=0.0, calibration=calibration
    )
    w = light_world(arena(lamps=[Lamp(position_m=(1.5, 1.7))]), sensor)
    [raw] = w.read_raw("light")
    assert calibrate(calibration, raw) == pytest.approx(intensities(w)[0], abs=calibration.scale)


def test_the_light_response_is_a_cosine_lobe_that_ends_at_the_half_width() -> None:
    half = math.radians(60.0)
    assert directional_response(0.0, half) == 1.0
    assert directional_response(half / 2, half) == pytest.approx(math.cos(math.pi / 4))
    assert directional_response(half, half) == 0.0
    assert directional_response(2 * half, half) == 0.0


# Rangefinders ---------------------------------------------------------------------------


def _ahead(distance_m: float, radius_m: float = 0.15) -> tuple[float, float]:
    """Centre of a round obstacle whose edge is ``distance_m`` in front of the sensor."""
    return (START.x_m + R + distance_m + radius_m, START.y_m)


def test_a_rangefinder_sees_a_bucket_but_not_a_rock_at_the_same_distance() -> None:
    bucket = range_world(arena(buckets=[Bucket(position_m=_ahead(0.3))]))
    rock = range_world(arena(rocks=[Rock(position_m=_ahead(0.3), radius_m=0.15)]))
    assert range_m(bucket)[0] == pytest.approx(0.3, abs=0.005)
    assert range_m(rock)[0] == SHARP.max_m


def test_rangefinders_look_over_low_walls_but_see_tall_ones() -> None:
    near_wall = Pose(x_m=3.0 - 0.3 - R, y_m=1.5, heading_deg=0.0)
    low = range_world(arena(start=near_wall))
    tall = range_world(arena(start=near_wall, wall_height_m=0.5))
    assert range_m(low)[0] == SHARP.max_m
    assert range_m(tall)[0] == pytest.approx(0.3, abs=0.005)


def test_a_rangefinder_does_not_see_lamp_bases() -> None:
    w = range_world(arena(lamps=[Lamp(position_m=_ahead(0.2, 0.05))]))
    assert range_m(w)[0] == SHARP.max_m


def test_each_angled_rangefinder_sees_only_its_own_side() -> None:
    sensor = RangefinderConfig(kind="rangefinder", noise_std_v=0.0)
    heading = math.radians(sensor.angles_deg[0])
    rim_x = START.x_m + R * math.cos(heading)
    rim_y = START.y_m + R * math.sin(heading)
    left_bucket = (rim_x + 0.45 * math.cos(heading), rim_y + 0.45 * math.sin(heading))
    left, right = range_m(range_world(arena(buckets=[Bucket(position_m=left_bucket)]), sensor))
    assert left == pytest.approx(0.3, abs=0.01)
    assert right == SHARP.max_m


def test_an_object_closer_than_the_minimum_range_reads_like_a_farther_one() -> None:
    w = range_world(arena(buckets=[Bucket(position_m=_ahead(0.05))]))
    model = w.sensor_model("range")
    assert isinstance(model, RangefinderModel)
    [true_distance] = model.distances()
    assert true_distance == pytest.approx(0.05, abs=1e-6)
    assert range_m(w)[0] > 0.15


def test_rangefinder_noise_spreads_the_readings_by_a_few_counts() -> None:
    sensor = RangefinderConfig(kind="rangefinder", count=1, angles_deg=[0.0])
    w = range_world(arena(buckets=[Bucket(position_m=_ahead(0.4))]), sensor)
    raws = [w.read_raw("range")[0] for _ in range(300)]
    expected_counts = sensor.noise_std_v / SHARP.volts_per_count
    assert statistics.stdev(raws) == pytest.approx(expected_counts, rel=0.25)


def test_the_gp2d12_curve_inverts_the_default_calibration_in_range() -> None:
    for i in range(71):
        distance = 0.10 + i * 0.01
        volts = gp2d12_volts(distance, SHARP)
        assert SHARP.k_vm / (volts - SHARP.v0_v) - SHARP.b_m == pytest.approx(distance)


def test_the_gp2d12_curve_folds_back_below_the_minimum_and_floors_beyond_the_maximum() -> None:
    peak = gp2d12_volts(SHARP.min_m, SHARP)
    assert gp2d12_volts(0.05, SHARP) == pytest.approx(peak / 2)
    assert gp2d12_volts(0.0, SHARP) == 0.0
    floor = gp2d12_volts(SHARP.max_m, SHARP)
    assert gp2d12_volts(1.2, SHARP) == floor == gp2d12_volts(None, SHARP)
    assert floor == pytest.approx(0.446, abs=0.001)


# Calibration and noise ------------------------------------------------------------------


def test_linear_calibration_scales_and_offsets() -> None:
    cfg = LinearCalibration(scale=0.5, offset=1.0)
    assert calibrate(cfg, 10) == 6.0
    assert calibrate_all(cfg, [0, 2]) == (1.0, 2.0)


def test_sharp_calibration_clamps_to_its_range() -> None:
    assert calibrate(SHARP, 0) == SHARP.max_m
    assert calibrate(SHARP, 1023) == SHARP.min_m
    assert calibrate(SHARP, 208) == pytest.approx(0.3, abs=0.001)
    assert calibrate_all(SHARP, (0, 1023)) == (SHARP.max_m, SHARP.min_m)


def test_a_noise_stream_repeats_for_the_same_seed_across_batches() -> None:
    small = NormalStream(derive_rng(3, "sensor:x"), batch=3)
    large = NormalStream(derive_rng(3, "sensor:x"))
    assert [small.take() for _ in range(10)] == [large.take() for _ in range(10)]


def test_the_fast_ray_caster_agrees_with_pymunks_public_query() -> None:
    space = pymunk.Space()
    shapes = [
        pymunk.Circle(space.static_body, 0.15, (1.0, 1.0)),
        pymunk.Circle(space.static_body, 0.10, (2.0, 1.2)),
        pymunk.Poly.create_box_bb(space.static_body, pymunk.BB(1.4, 0.2, 1.6, 0.6)),
    ]
    for i, shape in enumerate(shapes):
        shape.filter = pymunk.ShapeFilter(categories=1 << i)
        space.add(shape)
    only_first_two = pymunk.ShapeFilter(mask=0b011)
    fast, public = RayCaster(space), RayCaster(space, fast=False)
    rng = derive_rng(0, "rays")
    hits = 0
    for _ in range(300):
        x0, y0, x1, y1 = rng.uniform(0.0, 2.5, 4).tolist()
        fast_alpha, fast_hit = fast.first((x0, y0), (x1, y1), only_first_two)
        public_alpha, public_hit = public.first((x0, y0), (x1, y1), only_first_two)
        assert fast_alpha == pytest.approx(public_alpha)
        if public_hit is None:
            assert fast_hit is None
        else:
            hits += 1
            assert isinstance(public_hit, pymunk.Shape)
            assert public_hit is not shapes[2]
            assert fast_hit == fast.handle(public_hit)
    assert hits > 20


def test_the_bound_calibrator_agrees_with_calibrate_on_every_raw_count() -> None:
    from subsume.calibration import calibrate, make_calibrator
    from subsume.schema.robot import LinearCalibration, SharpIrCalibration

    for cfg in (LinearCalibration(), SharpIrCalibration()):
        raws = tuple(range(1024))
        assert make_calibrator(cfg)(raws) == tuple(calibrate(cfg, r) for r in raws)
