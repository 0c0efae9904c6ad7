"""The compass reads the true yaw, with noise and a drift that stays bounded."""

from __future__ import annotations

import math
import statistics

import pytest

from subsume.backends.sim.world import World
from subsume.schema.arena import ArenaConfig, Lamp, Pose
from subsume.schema.robot import BodyConfig
from subsume.sensors.heading import HeadingConfig, HeadingModel, wrap_deg

BODY = BodyConfig()
COMPASS = HeadingConfig(kind="heading")


def world(cfg: HeadingConfig = COMPASS, seed: int = 1, heading_deg: float = 30.0) -> World:
    arena = ArenaConfig(
        name="heading",
        lamps=[Lamp(position_m=(0.3, 0.3))],
        start=Pose(x_m=1.5, y_m=1.5, heading_deg=heading_deg),
    )
    return World(arena, BODY, {"heading": cfg}, seed=seed)


def errors_over(w: World, cfg: HeadingConfig, seconds: float, rate_hz: float) -> list[float]:
    """Reading minus true yaw, degrees, at ``rate_hz`` for ``seconds`` of simulated time."""
    convert = cfg.converter(BODY)
    model = w.sensor_model("heading")
    assert isinstance(model, HeadingModel)
    out: list[float] = []
    for k in range(1, round(seconds * rate_hz) + 1):
        w.step_until(k / rate_hz)
        out.append(wrap_deg(convert(w.read_raw("heading")) - model.true_deg()))
    return out


def test_a_still_robot_reads_its_heading_within_the_noise() -> None:
    cfg = COMPASS.model_copy(update={"drift_deg_per_sqrt_s": 0.0})
    errors = errors_over(world(cfg), cfg, 10.0, 10.0)
    assert abs(statistics.fmean(errors)) < 0.2
    assert 0.3 < statistics.stdev(errors) < 0.8


@pytest.mark.parametrize("seed", range(5))
def test_the_drift_stays_bounded_over_a_long_run(seed: int) -> None:
    # 20 minutes: the walk's spread is 0.05 * sqrt(1200) = 1.7 degrees; 5 spreads plus the
    # noise bound every seed's worst error.
    errors = errors_over(world(seed=seed), COMPASS, 1200.0, 2.0)
    assert max(abs(e) for e in errors) < 5 * 0.05 * math.sqrt(1200.0) + 4 * 0.5


def test_the_drift_wanders_away_from_zero() -> None:
    cfg = COMPASS.model_copy(update={"noise_std_deg": 0.0})
    spread = [abs(errors_over(world(cfg, seed=s), cfg, 600.0, 1.0)[-1]) for s in range(8)]
    assert statistics.fmean(spread) > 0.2


def test_a_bias_rate_drifts_at_that_rate() -> None:
    cfg = COMPASS.model_copy(update={"bias_deg_per_s": 0.01, "drift_deg_per_sqrt_s": 0.0})
    errors = errors_over(world(cfg), cfg, 300.0, 1.0)
    assert statistics.fmean(errors[-10:]) == pytest.approx(0.01 * 295.5, abs=0.5)


def test_the_reading_tracks_a_spinning_robot_and_wraps() -> None:
    cfg = COMPASS.model_copy(update={"drift_deg_per_sqrt_s": 0.0})
    w = world(cfg)
    w.set_wheels(-0.5, 0.5)
    convert = cfg.converter(BODY)
    seen: list[float] = []
    for k in range(1, 201):
        w.step_until(k * 0.05)
        value = convert(w.read_raw("heading"))
        assert -180.0 <= value < 180.0
        assert abs(wrap_deg(value - math.degrees(w.pose[2]))) < 3.0
        seen.append(value)
    assert min(seen) < -150.0 and max(seen) > 150.0


def test_an_imu_reads_from_its_start_heading() -> None:
    cfg = HeadingConfig(kind="heading", reference="start", noise_std_deg=0.0)
    w = world(cfg, heading_deg=120.0)
    assert abs(cfg.converter(BODY)(w.read_raw("heading"))) < 0.5


def test_the_same_seed_gives_the_same_readings() -> None:
    a = errors_over(world(seed=3), COMPASS, 20.0, 5.0)
    b = errors_over(world(seed=3), COMPASS, 20.0, 5.0)
    assert a == b
