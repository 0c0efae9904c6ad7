"""The line follower's own behaviours, line following and the obstacle detour (fake backend)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from conftest import make_config, run_fake

from subsume.behaviours.line_follow import LineFollow
from subsume.core.motor import MotorState
from subsume.core.stack import stack_problems

SENSORS = {
    "line": {"kind": "line", "count": 7},
    "sonar": {"kind": "sonar", "count": 1},
    "odometry": {"kind": "odometry"},
}
RATE_HZ = 20
FLOOR, TAPE = 0.8, 0.1
CRUISE = {
    "name": "cruise",
    "type": "t_scripted",
    "priority": 10,
    "params": {"script": [[0.0, "forward"]]},
}
FOLLOW = {"name": "follow", "type": "line_follow", "priority": 20, "inputs": {"line": "line"}}
DETOUR = {
    "name": "detour",
    "type": "obstacle_detour",
    "priority": 30,
    "inputs": {"range": "sonar", "line": "line", "odometry": "odometry"},
    "params": {"arc_power": [0.45, 0.6], "turn_past_s": 0.2, "rejoin_after_s": 0.5},
}


def tape_under(*elements: int) -> tuple[float, ...]:
    return tuple(TAPE if i in elements else FLOOR for i in range(7))


def run(
    layers: list[dict[str, Any]], script: dict[str, Callable[[float], Any]], duration: float
) -> list[MotorState]:
    cfg = make_config([*layers, CRUISE], sensors=SENSORS)
    states: list[MotorState] = []
    run_fake(cfg, duration, script=script, on_iteration=lambda rt, s: states.append(s))
    return states


def at(states: list[MotorState], t: float) -> MotorState:
    return states[round(t * RATE_HZ) - 1]


# Line following ----------------------------------------------------------------------------


def test_the_line_position_runs_from_the_rightmost_to_the_leftmost_element() -> None:
    assert LineFollow.line_position(tape_under(0), 0.5) == -1.0
    assert LineFollow.line_position(tape_under(3), 0.5) == 0.0
    assert LineFollow.line_position(tape_under(4, 5), 0.5) == pytest.approx(0.5)
    assert LineFollow.line_position(tape_under(), 0.5) is None


def test_a_centred_line_drives_straight_and_a_line_to_the_left_turns_left() -> None:
    states = run([FOLLOW], {"line": lambda t: tape_under(3) if t < 1.0 else tape_under(5)}, 2.0)
    centred, left = at(states, 0.5), at(states, 1.5)
    assert centred.winner == left.winner == "follow"
    assert centred.left == centred.right == pytest.approx(0.6)
    assert left.right > left.left
    assert left.right + left.left < 1.2  # slower off-centre


def test_a_lost_line_is_searched_for_on_its_last_side_then_released() -> None:
    states = run([FOLLOW], {"line": lambda t: tape_under(1) if t < 1.0 else tape_under()}, 4.0)
    searching = at(states, 1.5)
    assert searching.winner == "follow"
    assert searching.left > searching.right  # the line was last seen on the right
    assert at(states, 3.0).winner == "cruise"


def test_line_follow_refuses_a_line_input_bound_to_another_kind() -> None:
    bad = {**FOLLOW, "inputs": {"line": "sonar"}}
    problems = stack_problems(make_config([bad, CRUISE], sensors=SENSORS))
    assert problems == [
        (("behaviours", 0, "inputs", "line"), "'sonar' is a sonar signal; this slot needs line")
    ]


# Obstacle detour ---------------------------------------------------------------------------


def test_the_detour_spins_away_arcs_round_and_aligns_back_onto_the_line() -> None:
    def sonar(t: float) -> tuple[float, ...]:
        return (0.2,) if 1.0 <= t < 1.5 else (3.0,)

    def line(t: float) -> tuple[float, ...]:
        return tape_under(3) if t < 1.2 or t >= 3.0 else tape_under()

    def odometry(t: float) -> tuple[float, float, float]:
        # Turned right (negative) by the spin, then left past the start by the arc, then back.
        heading = (
            0.0 if t < 1.1 else -0.6 if t < 2.2 else 0.5 if t < 2.7 else 1.0 if t < 3.6 else 0.0
        )
        return (0.0, 0.0, heading)

    states = run([DETOUR, FOLLOW], {"sonar": sonar, "line": line, "odometry": odometry}, 5.0)
    assert at(states, 0.5).winner == "follow"
    spin = at(states, 1.3)
    assert (spin.winner, spin.left, spin.right) == ("detour", 0.5, -0.5)
    arc = at(states, 2.0)
    assert (arc.winner, arc.left, arc.right) == ("detour", 0.45, 0.6)
    still_arcing = at(states, 2.6)  # 29 degrees past the start heading: not yet return_deg
    assert (still_arcing.left, still_arcing.right) == (0.45, 0.6)
    straight = at(states, 2.9)  # 57 degrees past it: straight on to the line
    assert (straight.winner, straight.left, straight.right) == ("detour", 0.5, 0.5)
    align = at(states, 3.3)
    assert (align.winner, align.left, align.right) == ("detour", 0.5, -0.5)
    assert at(states, 4.0).winner == "follow"


def test_the_detour_gives_up_when_it_finds_no_line() -> None:
    detour = {**DETOUR, "params": {**DETOUR["params"], "give_up_s": 3.0}}
    script = {
        "sonar": lambda t: (0.2,) if 1.0 <= t < 1.5 else (3.0,),
        "line": lambda t: tape_under(),
    }
    states = run([detour], script, 6.0)
    assert at(states, 2.0).winner == "detour"
    assert at(states, 5.0).winner == "cruise"


def test_the_detour_needs_sonar_line_and_odometry_inputs() -> None:
    bad = {**DETOUR, "inputs": {"range": "line", "line": "line", "odometry": "odometry"}}
    problems = stack_problems(make_config([bad, CRUISE], sensors=SENSORS))
    assert problems == [
        (
            ("behaviours", 0, "inputs", "range"),
            "'line' is a line signal; this slot needs distances in metres (a rangefinder,"
            " a sonar or any kind read in m)",
        )
    ]
