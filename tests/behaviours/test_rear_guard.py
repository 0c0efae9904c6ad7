"""``type: rear_guard``: a back arc's rear swings away from what a side beam saw, on the fake
backend in virtual time (a scripted layer below makes the back arcs)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from conftest import make_config, run_fake

from subsume.core.motor import MotorState
from subsume.core.stack import stack_problems

FAR = 2.0
SENSORS = {"walls": {"kind": "rangefinder", "count": 3, "angles_deg": [80, 0, -80]}}
GUARD = {
    "name": "rear_guard",
    "type": "rear_guard",
    "priority": 35,
    "inputs": {"range": "walls", "drive": "motor"},
    "params": {"near_m": 0.25, "memory_s": 3.0, "hold_s": 1.0},
}


def run(
    script: list[tuple[float, str | None]], walls: Callable[[float], Any], duration: float
) -> list[MotorState]:
    below = {"name": "below", "type": "t_scripted", "priority": 30, "params": {"script": script}}
    states: list[MotorState] = []
    run_fake(
        make_config([GUARD, below], sensors=SENSORS),
        duration,
        script={"walls": walls},
        on_iteration=lambda rt, s: states.append(s),
    )
    return states


def at(states: list[MotorState], t: float) -> tuple[str | None, str]:
    s = states[round(t * 20) - 1]
    return s.winner, s.move


def test_a_back_arc_swinging_into_a_bucket_seen_on_the_left_goes_the_other_way() -> None:
    # The left beam sees something 0.15 m off until 1.0 s (then the robot has turned); at
    # 1.5 s the layer below starts a back arc whose rear swings left: the guard spins away
    # in place instead, hold_s at a time, while the sighting is under memory_s old.
    states = run(
        [(0.0, "forward"), (1.5, "back_arc_left")],
        lambda t: (0.15 if t < 1.0 else FAR, FAR, FAR),
        duration=6.0,
    )
    assert at(states, 1.2) == ("below", "forward")
    assert at(states, 2.0) == ("rear_guard", "spin_right")
    # Taken over again at 2.6 s and 3.7 s (each for 1.0 s); at 4.75 s the sighting is over
    # 3 s old, and the back arc runs as asked.
    assert at(states, 4.5) == ("rear_guard", "spin_right")
    assert at(states, 5.0) == ("below", "back_arc_left")


@pytest.mark.parametrize(
    ("walls", "arc"),
    [
        ((FAR, FAR, FAR), "back_arc_left"),  # nothing seen beside
        ((FAR, FAR, 0.15), "back_arc_left"),  # seen on the right: the rear swings left
        ((FAR, 0.15, FAR), "back_arc_right"),  # straight ahead is no side
    ],
)
def test_a_back_arc_away_from_anything_seen_beside_is_left_alone(
    walls: tuple[float, float, float], arc: str
) -> None:
    states = run([(0.0, "forward"), (1.0, arc)], lambda t: walls, duration=3.0)
    assert all(s.winner != "rear_guard" for s in states)
    assert at(states, 2.0) == ("below", arc)


def test_the_mirror_image_a_bucket_on_the_right_spins_the_robot_left() -> None:
    states = run([(0.0, "back_arc_right")], lambda t: (FAR, FAR, 0.2), duration=1.0)
    assert at(states, 0.5) == ("rear_guard", "spin_left")


def test_a_side_sensor_the_range_input_lacks_is_a_config_error() -> None:
    guard = {**GUARD, "params": {"right_sensor": 3}}
    problems = stack_problems(make_config([guard], sensors=SENSORS))
    assert [(loc[-1], "sensor index 3" in msg) for loc, msg in problems] == [("right_sensor", True)]
