"""The drive and contact model: a push ends when the motors stop pushing, slip stays real.

Each case drives robot4's body into an obstacle for 2 s, checks that it really stalled there
(the wheels turn, the body does not: the slip the encoder must see), then spins it in place
for 1 s: it must turn like a robot that never pushed, in open floor.
"""

from __future__ import annotations

import math

import pytest

from subsume.backends.sim.world import World
from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose, Rock
from subsume.schema.robot import BodyConfig

BODY = BodyConfig(mass_kg=1.5, max_force_n=12.0)
LAMP = [Lamp(position_m=(2.8, 2.8))]
SPIN = {"left": (-0.6, 0.6), "right": (0.6, -0.6)}


def world(start: Pose, **fields: object) -> World:
    return World(ArenaConfig(name="t", lamps=LAMP, start=start, **fields), BODY, {}, seed=1)  # type: ignore[arg-type]


def spin_for_1_s(w: World, direction: str) -> float:
    """Degrees turned in 1 s of spinning (positive: to the left)."""
    h = w.pose[2]
    w.set_wheels(*SPIN[direction])
    w.step_until(w.time_s + 1.0)
    return math.degrees(math.remainder(w.pose[2] - h, math.tau))


def free_spin(direction: str) -> float:
    return spin_for_1_s(world(Pose(x_m=1.5, y_m=1.5)), direction)


def push(w: World) -> None:
    """Drive forward for 4 s; the last second must be a stall: the wheels drive, and the
    body moves less than robot4's slip threshold (1 cm in 0.5 s) in that time."""
    w.set_wheels(0.8, 0.8)
    w.step_until(3.0)
    travel = w.travel_m
    w.step_until(4.0)
    assert abs(w.travel_m - travel) < 0.02, "the body should have stalled against the obstacle"


CASES = {
    # The pocket: a rock 0.15 m off the west wall, the robot driving into the gap.
    "pocket": (
        Pose(x_m=0.125, y_m=1.45, heading_deg=-97.5),
        {"rocks": [Rock(position_m=(0.25, 1.05), radius_m=0.10)]},
    ),
    "wall corner": (Pose(x_m=0.5, y_m=0.5, heading_deg=-135.0), {}),
    # A rock touching the west wall; the robot drives into the corner they make.
    "rock against wall": (
        Pose(x_m=0.416, y_m=1.489, heading_deg=-137.6),
        {"rocks": [Rock(position_m=(0.10, 1.0), radius_m=0.10)]},
    ),
    "bucket side": (
        Pose(x_m=1.0, y_m=1.5, heading_deg=20.0),
        {"buckets": [Bucket(position_m=(1.6, 1.5), radius_m=0.15)]},
    ),
}


@pytest.mark.parametrize("direction", ["left", "right"])
@pytest.mark.parametrize("case", list(CASES))
def test_after_a_push_the_robot_spins_like_one_that_never_pushed(case: str, direction: str) -> None:
    start, fields = CASES[case]
    w = world(start, **fields)
    push(w)
    turned = spin_for_1_s(w, direction)
    free = free_spin(direction)
    assert abs(free) > 80.0  # 1.5 rad/s, less the first step's acceleration
    assert turned == pytest.approx(free, rel=0.15), (case, turned, free)


@pytest.mark.parametrize("case", list(CASES))
def test_with_the_motors_off_nothing_keeps_pushing(case: str) -> None:
    start, fields = CASES[case]
    w = world(start, **fields)
    push(w)
    w.set_wheels(0.0, 0.0)
    w.step_until(4.2)
    pose = w.pose
    w.step_until(6.0)
    # Stopped and settled: no leftover force drives it on or twists it.
    assert w.velocity == pytest.approx((0.0, 0.0), abs=1e-3)
    assert math.dist(pose[:2], w.pose[:2]) < 1e-3
    assert w.pose[2] == pytest.approx(pose[2], abs=1e-3)


def test_a_stalled_robot_still_pushes_while_the_motors_drive() -> None:
    # Real slip against an immovable obstacle: a minute of driving does not get it through.
    start, fields = CASES["wall corner"]
    w = world(start, **fields)
    push(w)
    x, y, _ = w.pose
    w.step_until(60.0)
    assert math.dist((x, y), w.pose[:2]) < 0.005


def test_backing_out_of_the_pocket_works_at_once() -> None:
    start, fields = CASES["pocket"]
    w = world(start, **fields)
    push(w)
    travel = w.travel_m
    w.set_wheels(-0.8, -0.8)
    w.step_until(5.0)
    assert w.travel_m - travel < -0.15  # 0.2 m/s backwards, less the start
