"""A rangefinder mounted on the front edge sees what robot4's angled pair cannot."""

from __future__ import annotations

from conftest import REPO

from subsume.backends.sim.world import World
from subsume.core.files import load_robot
from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose
from subsume.schema.sensor import Mount
from subsume.sensors.rangefinder import RangefinderConfig, RangefinderModel

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")
BODY = ROBOT4.body
R = BODY.radius_m
START = Pose(x_m=1.5, y_m=1.5, heading_deg=0.0)


def distances_with_bucket_ahead(sensor: RangefinderConfig, gap_m: float) -> list[float | None]:
    """True distances with a bucket dead ahead, its surface ``gap_m`` from the front edge."""
    radius = Bucket.model_fields["radius_m"].default
    arena = ArenaConfig(
        name="mounts",
        lamps=[Lamp(position_m=(0.3, 0.3))],
        buckets=[Bucket(position_m=(START.x_m + R + gap_m + radius, START.y_m))],
        start=START,
    )
    model = World(arena, BODY, {"range": sensor}, seed=1).sensor_model("range")
    assert isinstance(model, RangefinderModel)
    return model.distances()


def test_robot4s_edge_mounted_pair_misses_a_bucket_dead_ahead_at_10_cm() -> None:
    pair = ROBOT4.sensors["range"]
    assert isinstance(pair, RangefinderConfig)
    assert pair.mount is None and sorted(pair.angles_deg) == [-30.0, 30.0]
    assert distances_with_bucket_ahead(pair, 0.10) == [None, None]


def test_a_front_edge_rangefinder_sees_that_bucket_at_10_cm() -> None:
    front = RangefinderConfig(
        kind="rangefinder",
        count=1,
        angles_deg=[0.0],
        mount=Mount(x_m=R, y_m=0.0, heading_deg=0.0),
        mount_height_m=0.30,
    )
    [d] = distances_with_bucket_ahead(front, 0.10)
    assert d is not None and abs(d - 0.10) < 0.005


def test_a_mount_at_the_centre_measures_from_the_centre() -> None:
    centre = RangefinderConfig(kind="rangefinder", count=1, angles_deg=[0.0], mount=Mount())
    [d] = distances_with_bucket_ahead(centre, 0.10)
    assert d is not None and abs(d - (R + 0.10)) < 0.005
