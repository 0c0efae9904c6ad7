"""Odometry integrates the wheels' ticks: close to the truth on the open floor, off with slip."""

from __future__ import annotations

import math

import pytest

from subsume.backends.sim.world import World
from subsume.schema.arena import ArenaConfig, Lamp, Pose
from subsume.schema.robot import BodyConfig
from subsume.sensors.odometry import OdometryConfig

BODY = BodyConfig()
EXACT = OdometryConfig(kind="odometry", wheel_scale_std=0.0)
START = Pose(x_m=1.0, y_m=1.5, heading_deg=90.0)


def world(cfg: OdometryConfig = EXACT, seed: int = 1, body: BodyConfig = BODY) -> World:
    # 3 m x 3 m: heading north from y = 1.5, the wall is 1.5 m ahead.
    arena = ArenaConfig(name="odo", lamps=[Lamp(position_m=(2.7, 0.3))], start=START)
    return World(arena, body, {"odo": cfg}, seed=seed)


def true_relative(w: World) -> tuple[float, float]:
    """The true pose from the start, in the start's frame (x forward, y left)."""
    x, y, _ = w.pose
    h = math.radians(START.heading_deg)
    dx, dy = x - START.x_m, y - START.y_m
    return (dx * math.cos(h) + dy * math.sin(h), -dx * math.sin(h) + dy * math.cos(h))


def drive(
    w: World,
    estimate: list[tuple[float, float, float]],
    convert: object,
    until: float,
    t0: float = 0.0,
) -> None:
    assert callable(convert)
    for k in range(1, round((until - t0) * 20) + 1):
        w.step_until(t0 + k / 20)
        estimate.append(convert(w.read_raw("odo")))


def error_m(w: World, est: tuple[float, float, float]) -> float:
    tx, ty = true_relative(w)
    return math.hypot(est[0] - tx, est[1] - ty)


def test_on_the_open_floor_the_estimate_follows_the_true_pose() -> None:
    w = world()
    convert = EXACT.converter(BODY)
    est: list[tuple[float, float, float]] = []
    w.set_wheels(0.8, 0.5)  # an arc
    drive(w, est, convert, 4.0)
    assert error_m(w, est[-1]) < 0.03
    assert est[-1][2] == pytest.approx(w.pose[2] - math.radians(START.heading_deg), abs=0.05)


def test_the_error_grows_while_the_wheels_slip_against_a_wall() -> None:
    # A slippery floor: the motors push with 6 N a wheel, the floor takes 1.5 N; a wheel
    # against the wall spins at (1 - 1.5 / 6) * 0.25 = 0.19 m/s while the body stays put.
    w = world(body=BodyConfig(traction_n=3.0))
    convert = EXACT.converter(BODY)
    est: list[tuple[float, float, float]] = []
    w.set_wheels(1.0, 1.0)
    drive(w, est, convert, 4.0)  # 1 m at 0.25 m/s: still short of the wall
    free = error_m(w, est[-1])
    drive(w, est, convert, 12.0, 4.0)  # reaches the wall at about 5.5 s, then pushes
    pushed = error_m(w, est[-1])
    drive(w, est, convert, 16.0, 12.0)
    longer = error_m(w, est[-1])
    assert free < 0.02
    assert pushed > 0.8  # the wheels turned about 1.2 m more than the body moved
    assert longer > pushed + 0.6
    # The estimate is straight ahead of the true pose: the wheels slip, they do not turn it.
    assert abs(est[-1][1]) < 0.05 and est[-1][0] > true_relative(w)[0]


def test_a_wheel_scale_error_bends_the_estimate_and_is_seeded() -> None:
    cfg = OdometryConfig(kind="odometry", wheel_scale_std=0.02)
    ends = []
    for seed in (1, 1, 2):
        w = world(cfg, seed)
        est: list[tuple[float, float, float]] = []
        w.set_wheels(1.0, 1.0)
        drive(w, est, cfg.converter(BODY), 4.0)
        ends.append(est[-1])
    assert ends[0] == ends[1]
    assert ends[0] != ends[2]
    assert abs(ends[0][2]) > 1e-3  # unequal wheels: the straight run looks like an arc


def test_each_run_gets_a_fresh_integrator() -> None:
    a, b = EXACT.converter(BODY), EXACT.converter(BODY)
    assert a((1000, 1000)) == (1.0, 0.0, 0.0)
    assert a((2000, 2000)) == (2.0, 0.0, 0.0)
    assert b((1000, 1000)) == (1.0, 0.0, 0.0)


def test_a_spin_in_place_turns_the_estimate_by_the_wheel_difference() -> None:
    convert = EXACT.converter(BODY)
    quarter = round(0.25 * math.pi * BODY.wheel_base_m * 1000)  # each wheel's ticks for 90 deg
    x, y, h = convert((-quarter, quarter))
    assert (x, y) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert h == pytest.approx(math.pi / 2, abs=0.01)
