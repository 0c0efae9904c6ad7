"""The line array reads the tape under whichever elements are over it."""

from __future__ import annotations

import pytest

from subsume.backends.sim.world import World
from subsume.schema.arena import ArenaConfig, Lamp, Pose, Tape
from subsume.schema.robot import BodyConfig
from subsume.schema.sensor import Mount
from subsume.sensors.line import LineSensorConfig, LineSensorModel

BODY = BodyConfig()
TAPE_Y = 1.5
#: Five sensors 15 mm apart over 19 mm tape: one element at a time sits over it.
LINE = LineSensorConfig(kind="line", count=5, spacing_m=0.015, noise_std=0.0)


def world_at(offset_m: float, sensor: LineSensorConfig = LINE, heading_deg: float = 0.0) -> World:
    """The robot ``offset_m`` to the left of a tape running along +x (its heading)."""
    arena = ArenaConfig(
        name="line",
        lamps=[Lamp(position_m=(0.3, 0.3))],
        tape=[Tape(points_m=[(0.2, TAPE_Y), (2.8, TAPE_Y)], width_m=0.019, reflectance=0.1)],
        floor_reflectance=0.8,
        start=Pose(x_m=1.5, y_m=TAPE_Y + offset_m, heading_deg=heading_deg),
    )
    return World(arena, BODY, {"line": sensor}, seed=1)


def values(w: World, sensor: LineSensorConfig = LINE) -> tuple[float, ...]:
    out: tuple[float, ...] = sensor.converter(BODY)(w.read_raw("line"))
    return out


def dark(w: World) -> list[int]:
    return [i for i, v in enumerate(values(w)) if v < 0.45]


@pytest.mark.parametrize(
    ("offset_m", "element"),
    [(0.0, 2), (0.015, 1), (-0.015, 3), (0.03, 0), (-0.03, 4)],
)
def test_the_element_over_the_tape_reads_dark_and_the_others_the_floor(
    offset_m: float, element: int
) -> None:
    # The robot left of the tape (+ offset) has the tape under its right side: a lower index.
    w = world_at(offset_m)
    v = values(w)
    assert dark(w) == [element]
    assert v[element] == pytest.approx(0.1, abs=0.01)
    assert all(x == pytest.approx(0.8, abs=0.01) for i, x in enumerate(v) if i != element)


def test_off_the_tape_every_element_reads_the_floor() -> None:
    assert dark(world_at(0.2)) == []


def test_halfway_between_two_elements_both_see_the_tape_edge() -> None:
    wide = LINE.model_copy(update={"spacing_m": 0.010})
    v = values(world_at(0.005, wide), wide)
    assert v[1] < 0.8 and v[2] < 0.8
    assert v[0] == pytest.approx(0.8, abs=0.01)


def test_the_row_sits_behind_the_front_edge_and_crosses_tape_there() -> None:
    # Heading across the tape: only a row whose x is over the tape reads it.
    poses = LINE.element_poses(BODY.radius_m)
    assert {round(p.x_m, 6) for p in poses} == {round(BODY.radius_m - LINE.setback_m, 6)}
    model = world_at(-(BODY.radius_m - LINE.setback_m), heading_deg=90.0).sensor_model("line")
    assert isinstance(model, LineSensorModel)
    assert all(r < 0.5 for r in model.reflectances())


def test_per_element_mounts_place_each_sensor() -> None:
    mounts = [Mount(x_m=0.05, y_m=0.0), Mount(x_m=0.05, y_m=0.04)]
    cfg = LineSensorConfig(kind="line", count=2, mount=mounts, noise_std=0.0)
    w = world_at(-0.04, cfg)
    v = values(w, cfg)
    assert v[0] > 0.7 and v[1] < 0.2


def test_a_mount_list_of_the_wrong_length_is_refused() -> None:
    with pytest.raises(ValueError, match="mount lists 1 pose but the sensor has 5 elements"):
        LineSensorConfig(kind="line", mount=[Mount()])


def test_noise_is_seeded() -> None:
    noisy = LINE.model_copy(update={"noise_std": 0.05})
    assert world_at(0.0, noisy).read_raw("line") == world_at(0.0, noisy).read_raw("line")
    w = world_at(0.0, noisy)
    assert len({w.read_raw("line") for _ in range(20)}) > 1
