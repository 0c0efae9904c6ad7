"""The example shield's memory holds in the ways a learned layer got past it.

Each test replays, on the fake backend in virtual time, what the sensors said before one
kind of contact the learned layer made under the example shield, or before it turned from
nothing (docs/learning.md, "What it does on held-out rooms"), and checks the example's
``keep_clear`` against it, and that the settings it had before the fix fail it (so each
test can fail).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from conftest import run_fake

from subsume.core.files import load_robot
from subsume.core.motor import MotorState
from subsume.schema.robot import BehaviourConfig, RobotConfig

SHIELD = Path(__file__).resolve().parents[2] / "examples" / "06_learned_layer" / "shield.yaml"
#: What each fix added to the example's keep_clear; without them it is the earlier one.
FIXES = (
    "fold_back_m",
    "slide_max_m",
    "memory_s",
    "memory_m",
    "unstick_s",
    "behind_deg",
    "held_s",
    "seen_m",
    "bucket_radius_m",
)
FAR = 0.8  # a rangefinder's reading with nothing in its beam (or a bucket too near it)
TICKS_PER_M = 400.0


def shield(
    *, fixed: bool = True, below: bool = False, without: tuple[str, ...] = (), move: str = ""
) -> RobotConfig:
    """The example shield's keep_clear alone, as shipped, without the fixes, or without the
    params ``without``; ``below`` puts a layer under it that drives forward all the time
    (or the powers ``move`` names: ``pivot``, (0.41, -0.19))."""
    config = load_robot(SHIELD)
    keep = next(b for b in config.behaviours if b.name == "keep_clear")
    dropped = FIXES if not fixed else without
    params = {k: v for k, v in keep.params.items() if k not in dropped}
    keep = keep.model_copy(update={"params": params})
    layers = [keep]
    if below:
        drive: dict[str, Any] = {"forward_s": [100.0, 100.0]}
        if move:
            drive["forward_move"] = move
        layers.append(BehaviourConfig(name="drive", type="random_walk", priority=10, params=drive))
    moves = {**config.motor.moves, "pivot": (0.41, -0.19)}
    motor = config.motor.model_copy(update={"moves": moves})
    return config.model_copy(update={"behaviours": layers, "wires": [], "motor": motor})


def winners(
    config: RobotConfig, duration: float, script: dict[str, Callable[[float], Any]]
) -> list[MotorState]:
    states: list[MotorState] = []
    run_fake(config, duration, script=script, on_iteration=lambda rt, s: states.append(s))
    return states


def spinning(state: MotorState) -> bool:
    return state.winner == "keep_clear" and state.left == -state.right != 0.0


def test_a_body_wedged_beside_a_bucket_remembers_it_however_long_it_waits() -> None:
    # Room 10094: a bucket seen ahead at 5 cm, then no beam on it (too near a sensor, it
    # reads far) while the body, wedged, neither turns nor moves. The shield kept it out of
    # reach for 60 s, forgot it (memory by time), and the learned layer pivoted into it.
    script = {
        "range": lambda t: (FAR, 0.05, FAR) if t < 0.2 else (FAR, FAR, FAR),
        "encoder": lambda t: 0,
        "imu": lambda t: 0.0,
    }
    fixed = winners(shield(), 90.0, script)
    assert all(s.winner == "keep_clear" for s in fixed[5:])
    before = winners(shield(fixed=False), 90.0, script)
    assert [s.winner for s in before[-10:]] == [None] * 10


def test_a_body_sliding_along_a_wall_keeps_off_what_it_slides_toward() -> None:
    # Tuning room 91 (and held-out 10101): the nose pushed into a wall at an angle, the drive
    # forward, the body slid along the wall; the passive wheel hardly turned, so the map
    # stood still while the body slid into a bucket seen ahead on its left. Here a layer
    # below drives forward, the left beam sees a bucket 0.15 m off at the start, and the
    # encoder and the IMU never move.
    script = {
        "range": lambda t: (0.15, FAR, FAR) if t < 0.1 else (FAR, FAR, FAR),
        "encoder": lambda t: 0,
        "imu": lambda t: 0.0,
    }
    fixed = winners(shield(below=True), 3.0, script)
    first = next(s for s in fixed if s.winner == "keep_clear")
    # The point is 0.27 m off, 0.0625 m beyond the keep-out distance: at 0.2 m/s asked
    # and none seen, the slide could have covered that in about 0.3 s.
    assert 0.3 <= first.iteration / 20 <= 0.6
    before = winners(shield(fixed=False, below=True), 3.0, script)
    assert all(s.winner == "drive" for s in before)


def test_a_bucket_nearer_than_the_rangefinder_reads_is_not_taken_for_gone() -> None:
    # Room 10094: a Sharp rangefinder reads an object nearer than 0.10 m as far away. Here
    # the middle beam reads a bucket coming nearer (0.30 to 0.12 m) as the body drives at
    # it, then far as the body stops against it; the body then turns in place.
    def reading(t: float) -> tuple[float, ...]:
        return (FAR, 0.30 - 0.2 * t if t < 0.9 else FAR, FAR)

    script = {
        "range": reading,
        "encoder": lambda t: round(TICKS_PER_M * 0.2 * min(t, 0.9)),
        "imu": lambda t: 0.0 if t < 1.0 else 20.0 * (t - 1.0),
    }
    fixed = winners(shield(), 4.0, script)
    assert all(s.winner == "keep_clear" for s in fixed[25:])
    before = winners(shield(fixed=False), 4.0, script)
    assert all(s.winner is None for s in before[25:])


def turned_in_place(deg_per_s: float, for_s: float) -> dict[str, Any]:
    """A bucket seen dead ahead in the first 0.1 s; the IMU turning ``deg_per_s`` for
    ``for_s`` seconds and then no further; the encoder never moving."""
    return {
        "range": lambda t: (FAR, 0.05, FAR) if t < 0.1 else (FAR, FAR, FAR),
        "encoder": lambda t: 0,
        "imu": lambda t: deg_per_s * min(t, for_s),
    }


def test_a_drive_out_that_gets_nowhere_turns_first() -> None:
    # Room 10094 again: the body spun until the bucket it had seen was behind it, then
    # drove out straight into a wall and pushed there for 55 s. Here the bucket is seen
    # dead ahead, the IMU says the body turned half round in the first second, and then the
    # encoder never moves.
    script = turned_in_place(170.0, 1.0)
    fixed = winners(shield(), 6.0, script)
    late = fixed[60:]  # 3 s on: 1 s of spinning, 1 s of driving out, then turning again
    assert any(spinning(s) for s in late)
    assert all(s.winner == "keep_clear" for s in late)
    before = winners(shield(fixed=False), 6.0, script)
    assert all(s.winner == "keep_clear" and s.left == s.right > 0 for s in before[60:])


def test_a_bucket_just_behind_the_lateral_axis_is_turned_from_not_driven_past() -> None:
    # Tuning room 45: the shield drove out with a bucket 100 degrees off the nose, the nose
    # against a wall; the body slid along the wall into it. Here a bucket is seen dead ahead
    # and the IMU says the body turned 115 degrees in half a second, then no further.
    script = turned_in_place(230.0, 0.5)
    fixed = winners(shield(), 1.5, script)
    assert all(spinning(s) for s in fixed[12:20])  # 0.6 to 1.0 s
    before = winners(shield(fixed=False), 1.5, script)
    assert all(s.winner == "keep_clear" and s.left == s.right > 0 for s in before[12:20])


def test_a_body_held_by_what_no_beam_sees_turns_from_it_rather_than_scrape_along_it() -> None:
    # Held-out room 10047: the nose against a wall, the layer below asking for a pivot
    # (0.41, -0.19), the body slid along the wall at a centimetre a second into a bucket no
    # beam ever saw; the beams read far, the passive wheel and the IMU hardly moved, and
    # with no point remembered there was nothing to keep clear of.
    script = {"range": lambda t: (FAR, FAR, FAR), "encoder": lambda t: 0, "imu": lambda t: 0.0}
    fixed = winners(shield(below=True, move="pivot"), 3.0, script)
    assert all(s.winner == "drive" for s in fixed[:18])  # under a second: not yet held
    assert all(spinning(s) for s in fixed[21:])  # then turning from where it pushed
    before = winners(shield(below=True, move="pivot", without=("held_s",)), 3.0, script)
    assert all(s.winner == "drive" for s in before)


def straight_on(ranges: Callable[[float], tuple[float, float, float]]) -> dict[str, Any]:
    """A body rolling straight on at 0.2 m/s (the passive wheel counting it, the IMU still),
    its three beams reading ``ranges(t)``."""
    return {
        "range": ranges,
        "encoder": lambda t: round(TICKS_PER_M * 0.2 * t),
        "imu": lambda t: 0.0,
    }


def test_a_body_that_follows_its_wheels_is_not_taken_for_held() -> None:
    # The same pivot, with the IMU turning as the wheels ask (0.75 rad/s); and forward at
    # 0.8 power with the passive wheel counting 0.2 m/s: nothing is remembered.
    turning = {
        "range": lambda t: (FAR, FAR, FAR),
        "encoder": lambda t: round(TICKS_PER_M * 0.0275 * t),
        "imu": lambda t: -43.0 * t,
    }
    assert all(s.winner == "drive" for s in winners(shield(below=True, move="pivot"), 5.0, turning))
    rolling = straight_on(lambda t: (FAR, FAR, FAR))
    assert all(s.winner == "drive" for s in winners(shield(below=True), 5.0, rolling))


def test_a_single_noisy_reading_of_nothing_is_not_remembered_as_a_bucket() -> None:
    # Tuning rooms: with nothing in view a rangefinder's 0.02 V of noise reads under 0.7 m
    # once in about 140 readings (three beams at 20 Hz: a point every few seconds), and the
    # body later turned from points where nothing was. Here the middle beam reads 0.66 m
    # once while the body rolls straight on at 0.2 m/s.
    script = straight_on(lambda t: (FAR, 0.66, FAR) if 0.45 < t < 0.55 else (FAR, FAR, FAR))
    fixed = winners(shield(below=True), 6.0, script)
    assert all(s.winner == "drive" for s in fixed)
    before = winners(shield(below=True, without=("seen_m",)), 6.0, script)
    assert any(s.winner == "keep_clear" for s in before)


def test_a_bucket_passed_close_beside_is_kept_clear_of_not_only_the_face_a_beam_saw() -> None:
    # Tuning room 38: the learned layer arced round a bucket on its right at full speed,
    # the beams having seen only the face it came toward (those points stayed outside the
    # keep-out distance), and touched it beside the shoulder. Here the left beam sees a
    # face 0.32 m off once, and the body rolls straight on past it at 0.2 m/s: the face
    # point comes no nearer than 0.22 m, the bucket behind it to 0.18 m.
    script = straight_on(lambda t: (0.32, FAR, FAR) if t < 0.1 else (FAR, FAR, FAR))
    fixed = winners(shield(below=True), 4.0, script)
    assert any(s.winner == "keep_clear" for s in fixed)
    before = winners(shield(below=True, without=("bucket_radius_m",)), 4.0, script)
    assert all(s.winner == "drive" for s in before)
