"""The wall follower's own behaviours, bump escape and wall following, on the fake backend."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from conftest import make_config, run_fake

from subsume.core.motor import MotorState
from subsume.core.result import RunResult
from subsume.core.stack import stack_problems

SENSORS = {
    "range": {"kind": "rangefinder", "count": 3, "angles_deg": [60, 0, -60]},
    "bump": {"kind": "bump"},
}
FAR = 0.8
RATE_HZ = 20


def layer(name: str, type_: str, priority: int, **kw: Any) -> dict[str, Any]:
    return {"name": name, "type": type_, "priority": priority, **kw}


CRUISE = layer("cruise", "t_scripted", 10, params={"script": [[0.0, "forward"]]})


def run(
    top: dict[str, Any], script: dict[str, Callable[[float], Any]], duration: float, seed: int = 0
) -> tuple[RunResult, list[MotorState]]:
    cfg = make_config([top, CRUISE], sensors=SENSORS)
    states: list[MotorState] = []
    result, _, _ = run_fake(
        cfg, duration, script=script, seed=seed, on_iteration=lambda rt, s: states.append(s)
    )
    return result, states


def at(states: list[MotorState], t: float) -> MotorState:
    """The iteration at time ``t`` (iterations are 1 / RATE_HZ apart, the first at 0.05 s)."""
    return states[round(t * RATE_HZ) - 1]


def spans(states: list[MotorState], winner: str) -> list[tuple[str, float]]:
    """Consecutive runs of ``winner``'s moves, as (move, seconds)."""
    out: list[tuple[str, float]] = []
    for s in states:
        if s.winner != winner:
            if out and out[-1][0] != "":
                out.append(("", 0.0))
            continue
        if out and out[-1][0] == s.move:
            out[-1] = (s.move, out[-1][1] + 1 / RATE_HZ)
        else:
            out.append((s.move, 1 / RATE_HZ))
    return [(m, round(d, 3)) for m, d in out if m]


# Bump escape -------------------------------------------------------------------------------

ESCAPE = layer(
    "escape",
    "bump_escape",
    40,
    inputs={"bump": "bump"},
    params={
        "back_s": 0.4,
        "back_move": "back_arc_left",
        "turn_s": [0.5, 0.5],
        "recent_s": 2.0,
    },
)


def pressed(
    left: bool, right: bool, *windows: tuple[float, float]
) -> Callable[[float], tuple[bool, bool]]:
    return lambda t: (left, right) if any(a <= t < b for a, b in windows) else (False, False)


def test_a_press_on_the_left_backs_off_then_turns_right_then_gives_control_back() -> None:
    result, states = run(ESCAPE, {"bump": pressed(True, False, (1.0, 1.05))}, 4.0)
    assert at(states, 0.9).winner == "cruise"
    assert spans(states, "escape") == [("back_arc_left", 0.4), ("spin_right", 0.5)]
    assert at(states, 1.1).winner == "escape"
    assert at(states, 2.0).winner == "cruise"
    assert [e.data for e in result.events if e.kind == "bump"] == [
        {"behaviour": "escape", "side": "left", "repeat": False}
    ]


def test_a_press_on_the_right_turns_left() -> None:
    _, states = run(ESCAPE, {"bump": pressed(False, True, (1.0, 1.05))}, 4.0)
    assert spans(states, "escape") == [("back_arc_left", 0.4), ("spin_left", 0.5)]


def test_a_press_of_both_switches_turns_a_way_that_depends_on_the_seed() -> None:
    turns = set()
    for seed in range(8):
        _, states = run(ESCAPE, {"bump": pressed(True, True, (1.0, 1.05))}, 3.0, seed=seed)
        [(_, _), (turn, _)] = spans(states, "escape")
        turns.add(turn)
    assert turns == {"spin_left", "spin_right"}


def test_a_press_soon_after_an_escape_is_a_repeat_and_turns_twice_as_long() -> None:
    script = {"bump": pressed(False, True, (1.0, 1.05), (2.5, 2.55))}
    result, states = run(ESCAPE, script, 6.0)
    assert spans(states, "escape") == [
        ("back_arc_left", 0.4),
        ("spin_left", 0.5),
        ("back_arc_left", 0.4),
        ("spin_left", 1.0),
    ]
    assert [e.data["repeat"] for e in result.events if e.kind == "bump"] == [False, True]


def test_bump_escape_stays_quiet_while_nothing_touches_the_bumper() -> None:
    result, _ = run(ESCAPE, {}, 10.0)
    assert result.wins["escape"] == 0
    assert result.count("bump") == 0


def test_bump_escape_refuses_an_input_that_is_not_a_bumper() -> None:
    cfg = make_config([{**ESCAPE, "inputs": {"bump": "range"}}, CRUISE], sensors=SENSORS)
    assert stack_problems(cfg) == [
        (
            ("behaviours", 0, "inputs", "bump"),
            "'range' is a rangefinder signal; this slot needs bump",
        )
    ]


# Wall following ----------------------------------------------------------------------------

FOLLOW_PARAMS: dict[str, Any] = {
    "target_m": 0.25,
    "acquire_m": 0.4,
    "lose_m": 0.6,
    "front_m": 0.3,
    "cruise_power": 0.6,
    "gain_per_m": 2.0,
    "max_steer": 0.3,
    "corner_turn": 0.5,
    "search_inner_power": 0.2,
    "search_s": 1.0,
    "follow_s": [100.0, 100.0],
    "leave_turn_s": [0.5, 0.5],
    "ignore_s": 3.0,
}


def follow(**params: Any) -> dict[str, Any]:
    return layer(
        "follow", "wall_follow", 20, inputs={"range": "range"}, params={**FOLLOW_PARAMS, **params}
    )


def ranges(
    left: float | Callable[[float], float] = FAR,
    front: float | Callable[[float], float] = FAR,
    right: float | Callable[[float], float] = FAR,
) -> dict[str, Callable[[float], tuple[float, float, float]]]:
    def value(v: float | Callable[[float], float], t: float) -> float:
        return v(t) if callable(v) else v

    return {"range": lambda t: (value(left, t), value(front, t), value(right, t))}


def test_wall_following_leaves_control_below_while_no_wall_is_near() -> None:
    result, _ = run(follow(), ranges(), 5.0)
    assert result.wins["follow"] == 0


def test_on_target_it_drives_straight_at_cruise_power() -> None:
    _, states = run(follow(), ranges(left=0.25), 2.0)
    last = states[-1]
    assert last.winner == "follow"
    assert last.move == "powers"
    assert (last.left, last.right) == pytest.approx((0.6, 0.6))


def test_too_far_from_a_left_wall_it_steers_left_in_proportion() -> None:
    _, states = run(follow(), ranges(left=0.35), 2.0)
    assert (states[-1].left, states[-1].right) == pytest.approx((0.4, 0.8))


def test_too_near_a_right_wall_it_steers_left_and_the_steering_is_capped() -> None:
    _, states = run(follow(), ranges(right=0.1), 2.0)
    assert (states[-1].left, states[-1].right) == pytest.approx((0.3, 0.9))


def test_a_wall_ahead_turns_it_away_from_the_wall_it_follows() -> None:
    _, states = run(follow(), ranges(left=0.25, front=lambda t: 0.2 if t >= 1.0 else FAR), 2.0)
    assert (at(states, 0.9).left, at(states, 0.9).right) == pytest.approx((0.6, 0.6))
    assert (states[-1].left, states[-1].right) == pytest.approx((0.5, -0.5))


def test_a_lost_wall_is_searched_for_by_arcing_toward_it_then_given_up() -> None:
    _, states = run(follow(), ranges(left=lambda t: 0.25 if t < 1.0 else FAR), 4.0)
    searching = at(states, 1.5)
    assert searching.winner == "follow"
    assert (searching.left, searching.right) == pytest.approx((0.2, 0.6))
    assert at(states, 2.5).winner == "cruise"


def test_a_wall_found_again_while_searching_is_followed_on() -> None:
    wall = ranges(left=lambda t: FAR if 1.0 <= t < 1.5 else 0.25)
    _, states = run(follow(), wall, 4.0)
    assert all(s.winner == "follow" for s in states[round(0.1 * RATE_HZ) :])
    assert (states[-1].left, states[-1].right) == pytest.approx((0.6, 0.6))


def test_after_its_time_on_a_wall_it_turns_away_and_ignores_walls_for_a_while() -> None:
    top = follow(follow_s=[2.0, 2.0])
    _, states = run(top, ranges(left=0.25), 8.0)
    assert at(states, 1.5).winner == "follow"
    leaving = at(states, 2.3)
    assert (leaving.left, leaving.right) == pytest.approx((0.5, -0.5))
    assert at(states, 3.0).winner == "cruise"
    assert at(states, 5.4).winner == "cruise"  # 2.0 s on the wall, 0.5 s turning, 3.0 s ignoring
    assert at(states, 6.0).winner == "follow"


@pytest.mark.parametrize(
    ("side", "left", "right", "powers"),
    [
        ("either", 0.3, 0.35, (0.5, 0.7)),  # the nearer wall, on the left
        ("either", 0.35, 0.3, (0.7, 0.5)),  # the nearer wall, on the right
        ("right", 0.3, 0.35, (0.8, 0.4)),
        ("left", FAR, 0.3, None),  # a right wall alone is no wall for a left follower
    ],
)
def test_side_picks_the_wall_to_follow(
    side: str, left: float, right: float, powers: tuple[float, float] | None
) -> None:
    result, states = run(follow(side=side), ranges(left=left, right=right), 2.0)
    if powers is None:
        assert result.wins["follow"] == 0
    else:
        assert (states[-1].left, states[-1].right) == pytest.approx(powers)


def test_wall_following_refuses_a_sensor_index_the_rangefinder_does_not_have() -> None:
    cfg = make_config([follow(right_sensor=3), CRUISE], sensors=SENSORS)
    assert stack_problems(cfg) == [
        (
            ("behaviours", 0, "params", "right_sensor"),
            "sensor index 3 is out of range for 3 rangefinders",
        )
    ]


def test_wall_following_needs_target_below_acquire_below_lose() -> None:
    cfg = make_config([follow(target_m=0.5), CRUISE], sensors=SENSORS)
    [(loc, message)] = stack_problems(cfg)
    assert loc == ("behaviours", 0, "params")
    assert "target_m < acquire_m <= lose_m" in message
