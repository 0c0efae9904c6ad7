"""docs/configuration.md's light model is the simulator's: its constants and its table."""

from __future__ import annotations

import re

import pytest
from conftest import REPO

from subsume.backends.sim import sensors
from subsume.backends.sim.world import World
from subsume.calibration import calibrate_all
from subsume.schema.arena import ArenaConfig, Lamp, Pose
from subsume.schema.robot import BodyConfig
from subsume.sensors.light import LightSensorConfig

PAGE = (REPO / "docs" / "configuration.md").read_text(encoding="utf-8")


def _table() -> list[tuple[float, float]]:
    section = PAGE.split("<!-- light-model -->", 1)[1]
    rows = re.findall(r"^\| ([\d.]+) m \| ([\d.]+) \|", section, re.M)
    return [(float(r), float(v)) for r, v in rows]


def test_the_page_gives_the_simulators_constants() -> None:
    assert f"G = {sensors.LAMP_GAIN_M2:g} m^2" in PAGE
    height, size = sensors.LIGHT_SENSOR_HEIGHT_M, sensors.BULB_SIZE_M2
    assert f"(height_m - {height:g} m)^2 + {size:g} m^2" in PAGE


def test_the_light_model_table_is_what_the_simulator_reads() -> None:
    table = _table()
    assert len(table) == 5
    body = BodyConfig()
    sensor = LightSensorConfig(kind="light", count=1, angles_deg=[0.0], noise_std=0.0)
    for r, shown in table:
        arena = ArenaConfig(
            name="light-model",
            size_m=(6.0, 3.0),
            ambient=0.15,
            shadows=False,
            lamps=[Lamp(position_m=(0.5 + body.radius_m + r, 1.5))],
            start=Pose(x_m=0.5, y_m=1.5, heading_deg=0.0),
        )
        world = World(arena, body, {"light": sensor}, seed=1)
        [reading] = calibrate_all(sensor.calibration, world.read_raw("light"))
        assert reading == pytest.approx(shown, abs=0.002), f"r = {r} m"
