"""The sonar's cone hears the nearest echo within its width, and only there."""

from __future__ import annotations

import math

import pytest

from subsume.backends.sim.world import World
from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose
from subsume.schema.robot import BodyConfig
from subsume.schema.sensor import Mount
from subsume.sensors.sonar import SonarConfig, SonarModel

BODY = BodyConfig()
R = BODY.radius_m
START = Pose(x_m=3.0, y_m=3.0, heading_deg=0.0)
#: Nothing but the one bucket within reach: the walls are 3 m away and max_m is 1.5.
SONAR = SonarConfig(kind="sonar", max_m=1.5, cone_deg=30.0, rays=7, noise_std_m=0.0)


def world_with_bucket_at(bearing_deg: float, range_m: float, sonar: SonarConfig = SONAR) -> World:
    """The robot at the start, a bucket whose centre is ``range_m`` from the front edge."""
    b = math.radians(bearing_deg)
    x, y = START.x_m + R + range_m * math.cos(b), START.y_m + range_m * math.sin(b)
    arena = ArenaConfig(
        name="sonar",
        size_m=(6.0, 6.0),
        lamps=[Lamp(position_m=(0.3, 0.3))],
        buckets=[Bucket(position_m=(x, y))],
        start=START,
    )
    return World(arena, BODY, {"sonar": sonar}, seed=1)


def distance(w: World) -> float | None:
    model = w.sensor_model("sonar")
    assert isinstance(model, SonarModel)
    return model.distances()[0]


def reading_m(w: World, sonar: SonarConfig = SONAR) -> float:
    value: tuple[float, ...] = sonar.converter(BODY)(w.read_raw("sonar"))
    return value[0]


@pytest.mark.parametrize("bearing_deg", [-10.0, 0.0, 5.0, 10.0])
def test_an_obstacle_inside_the_cone_reads_its_nearest_surface(bearing_deg: float) -> None:
    w = world_with_bucket_at(bearing_deg, 1.0)
    radius = Bucket.model_fields["radius_m"].default
    d = distance(w)
    assert d is not None
    assert abs(d - (1.0 - radius)) < 0.01
    assert abs(reading_m(w) - (1.0 - radius)) < 0.01


def test_an_obstacle_outside_the_cone_reads_max_range() -> None:
    w = world_with_bucket_at(30.0, 1.0)
    assert distance(w) is None
    assert reading_m(w) == pytest.approx(SONAR.max_m)


def test_a_wider_cone_hears_what_a_single_ray_misses() -> None:
    narrow = SONAR.model_copy(update={"rays": 1})
    assert distance(world_with_bucket_at(10.0, 1.0, narrow)) is None
    assert distance(world_with_bucket_at(10.0, 1.0, SONAR)) is not None


def test_an_obstacle_beyond_max_range_reads_max_range() -> None:
    w = world_with_bucket_at(0.0, 2.5)
    assert reading_m(w) == pytest.approx(SONAR.max_m)


def test_the_blind_zone_reads_min_range() -> None:
    convert = SONAR.converter(BODY)
    assert convert((SONAR.echo_us(0.01),)) == (SONAR.min_m,)


def test_noise_is_seeded_and_scales_with_noise_std() -> None:
    noisy = SONAR.model_copy(update={"noise_std_m": 0.02})
    a = [world_with_bucket_at(0.0, 1.0, noisy).read_raw("sonar") for _ in range(2)]
    assert a[0] == a[1]
    w = world_with_bucket_at(0.0, 1.0, noisy)
    readings = [reading_m(w, noisy) for _ in range(200)]
    spread = max(readings) - min(readings)
    assert 0.02 < spread < 0.2


def test_obstacles_lower_than_the_mount_give_no_echo() -> None:
    high = SONAR.model_copy(update={"mount_height_m": 1.0})
    assert distance(world_with_bucket_at(0.0, 1.0, high)) is None


def test_max_m_beyond_the_16_bit_echo_time_is_refused() -> None:
    with pytest.raises(ValueError, match="16-bit echo time"):
        SonarConfig(kind="sonar", max_m=10.0, speed_of_sound_m_s=300.0)


def test_each_transducer_listens_from_its_own_mount() -> None:
    # One on the front edge, one at the centre, both looking ahead: the centre one hears the
    # bucket a body radius further away.
    mounts = [Mount(x_m=R, y_m=0.0), Mount(x_m=0.0, y_m=0.0)]
    pair = SonarConfig(
        kind="sonar", count=2, angles_deg=[0, 0], mount=mounts, max_m=1.5, noise_std_m=0.0
    )
    model = world_with_bucket_at(0.0, 1.0, pair).sensor_model("sonar")
    assert isinstance(model, SonarModel)
    front, centre = model.distances()
    assert front is not None and centre is not None
    assert centre - front == pytest.approx(R, abs=0.005)
