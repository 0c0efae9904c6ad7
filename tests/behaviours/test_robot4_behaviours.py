"""robot4's four behaviours follow the seed's rules, on the fake backend in virtual time."""

from __future__ import annotations

import itertools
from typing import Any

import pytest
from conftest import MOVES, make_config, run_fake

from subsume.behaviours.slip_recovery import SlipRecoveryParams
from subsume.core.motor import MotorState


def layer(name: str, type_: str, priority: int, **kw: Any) -> dict[str, Any]:
    return {"name": name, "type": type_, "priority": priority, **kw}


def record(states: list[MotorState]) -> Any:
    return lambda rt, s: states.append(s)


# Random walk -------------------------------------------------------------------------------


def test_random_walk_alternates_forward_and_spins_for_random_durations() -> None:
    cfg = make_config(
        [layer("walk", "random_walk", 10, params={"forward_s": [1, 3], "spin_s": [0.5, 1]})]
    )
    states: list[MotorState] = []
    run_fake(cfg, 60.0, on_iteration=record(states))
    runs: list[tuple[str, int]] = []
    for s in states:
        if runs and runs[-1][0] == s.move:
            runs[-1] = (s.move, runs[-1][1] + 1)
        else:
            runs.append((s.move, 1))
    moves = [m for m, _ in runs]
    assert moves[0] == "forward"
    assert all((a == "forward") != (b == "forward") for a, b in itertools.pairwise(moves))
    assert {"spin_left", "spin_right"} <= set(moves)
    period = 1 / 20
    inner = runs[1:-1]  # the last stretch is cut by the end of the run
    fwd = [n * period for m, n in inner if m == "forward"]
    spin = [n * period for m, n in inner if m != "forward"]
    assert all(1 - period <= d <= 3 + period for d in fwd)
    assert all(0.5 - period <= d <= 1 + period for d in spin)
    assert len(set(fwd)) > 3  # random, not a fixed time


def test_random_walk_depends_on_the_seed_only() -> None:
    cfg = make_config([layer("walk", "random_walk", 10)])
    logs = [run_fake(cfg, 30.0, seed=s)[1].motor_log for s in (5, 5, 6)]
    assert logs[0] == logs[1]
    assert logs[0] != logs[2]


# Goal seeking ------------------------------------------------------------------------------

SEEK = layer(
    "seek",
    "light_seek",
    20,
    inputs={"light": "light"},
    params={
        "ambient": 0.3,
        "contrast": 0.05,
        "moves": ["arc_right", "forward", "forward", "arc_left"],
    },
)
WALK = layer("walk", "random_walk", 10)


def seek_move(readings: tuple[float, ...]) -> str | None:
    """What goal seeking proposes (as the winner's move) under constant readings."""
    cfg = make_config([SEEK])
    states: list[MotorState] = []
    run_fake(cfg, 1.0, script={"light": lambda t: readings}, on_iteration=record(states))
    return states[-1].move if states[-1].winner == "seek" else None


def test_goal_seeking_ignores_light_at_or_below_ambient() -> None:
    assert seek_move((0.1, 0.29, 0.2, 0.15)) is None


def test_goal_seeking_ignores_bright_light_without_contrast() -> None:
    # Above ambient everywhere, but no difference among the sensors: ambient, not a bulb.
    assert seek_move((0.6, 0.62, 0.61, 0.6)) is None


@pytest.mark.parametrize(
    ("readings", "move"),
    [
        ((0.9, 0.4, 0.35, 0.3), "arc_right"),
        ((0.3, 0.8, 0.5, 0.3), "forward"),
        ((0.3, 0.5, 0.8, 0.3), "forward"),
        ((0.3, 0.35, 0.4, 0.9), "arc_left"),
    ],
)
def test_goal_seeking_heads_for_the_brightest_sensor(
    readings: tuple[float, ...], move: str
) -> None:
    assert seek_move(readings) == move


def test_goal_seeking_stays_active_while_it_senses_the_light_and_releases_after() -> None:
    cfg = make_config([SEEK, WALK])
    bright = (0.3, 0.4, 0.8, 0.3)
    states: list[MotorState] = []
    run_fake(
        cfg,
        6.0,
        script={"light": lambda t: bright if 1.0 <= t < 4.0 else (0.1, 0.1, 0.1, 0.1)},
        on_iteration=record(states),
    )
    winners = {round(s.iteration / 20, 2): s.winner for s in states}
    assert all(winners[t] == "seek" for t in (1.1, 2.0, 3.0, 3.95))
    assert all(winners[t] == "walk" for t in (0.5, 4.1, 5.5))


# Slip recovery -----------------------------------------------------------------------------

SLIP = layer(
    "slip",
    "slip_recovery",
    30,
    inputs={"encoder": "encoder", "drive": "motor"},
    params={
        "poll_interval_s": 0.5,
        "min_ticks": 4,
        "spin_s": 1.0,
        "back_arc_s": 1.5,
        "recent_s": 6.0,
    },
)
FORWARD = layer("cruise", "t_scripted", 10, params={"script": [[0.0, "forward"]]})


def test_slip_recovery_spins_for_a_fixed_time_the_first_time_it_is_stuck() -> None:
    cfg = make_config([SLIP, FORWARD])
    states: list[MotorState] = []

    # The encoder stops counting from t = 2 s to 3.5 s while the wheels keep driving forward.
    def ticks(t: float) -> int:
        return int(min(t, 2.0) * 40) if t < 3.5 else int((t - 1.5) * 40)

    result, _, _ = run_fake(cfg, 6.0, script={"encoder": ticks}, on_iteration=record(states))
    spins = [s for s in states if s.winner == "slip"]
    assert spins and all(s.move == "spin_left" for s in spins)
    assert len(spins) == 20  # exactly spin_s = 1.0 s at 20 Hz
    first = spins[0].iteration / 20
    assert 2.5 <= first <= 3.05  # noticed at the first poll whose whole interval was stalled
    assert [e.data["repeat"] for e in result.events if e.kind == "stuck"] == [False]


def test_slip_recovery_arcs_backwards_when_stuck_again_soon_after() -> None:
    cfg = make_config([SLIP, FORWARD])
    states: list[MotorState] = []
    result, _, _ = run_fake(cfg, 8.0, script={"encoder": lambda t: 0}, on_iteration=record(states))
    slip_moves = [s.move for s in states if s.winner == "slip"]
    assert slip_moves[0] == "spin_left"
    assert "back_arc_left" in slip_moves
    repeats = [e.data["repeat"] for e in result.events if e.kind == "stuck"]
    assert repeats[0] is False and repeats[1] is True


AWAY = {
    "spin_away": {"left": "spin_right", "right": "spin_left"},
    "back_arc_away": {"left": "back_arc_left", "right": "back_arc_right"},
}
SLIP_AWAY = {
    **SLIP,
    "inputs": {"encoder": "encoder", "drive": "motor", "range": "range"},
    "params": {**SLIP["params"], **AWAY},
}


def recoveries(move: str, duration: float = 8.0, **script: Any) -> list[tuple[str, int]]:
    """The slip layer's moves (and how many iterations each) while ``move`` drives into
    something that stops the encoder for good."""
    cruise = layer("cruise", "t_scripted", 10, params={"script": [[0.0, move]]})
    cfg = make_config([SLIP_AWAY, cruise])
    states: list[MotorState] = []
    run_fake(cfg, duration, script={"encoder": lambda t: 0, **script}, on_iteration=record(states))
    runs: list[tuple[str, int]] = []
    last = 0
    for s in states:
        if s.winner != "slip":
            continue
        if runs and runs[-1][0] == s.move and s.iteration == last + 1:
            runs[-1] = (s.move, runs[-1][1] + 1)
        else:
            runs.append((s.move, 1))
        last = s.iteration
    return runs


@pytest.mark.parametrize(
    ("move", "spin", "back_arc"),
    [("arc_left", "spin_right", "back_arc_left"), ("arc_right", "spin_left", "back_arc_right")],
)
def test_slip_recovery_turns_away_from_the_side_it_was_arcing_to(
    move: str, spin: str, back_arc: str
) -> None:
    # Arcing left into something: the obstacle is on the left. The spin turns right, and the
    # back arc pivots on the left wheel, so that the nose swings right, away from it.
    runs = recoveries(move)
    assert [m for m, _ in runs[:2]] == [spin, back_arc]
    assert runs[0][1] == 20 and runs[1][1] == 30  # spin_s 1.0 s, back_arc_s 1.5 s


@pytest.mark.parametrize(
    ("ranges", "spin", "back_arc"),
    [((0.3, 0.8), "spin_right", "back_arc_left"), ((0.8, 0.3), "spin_left", "back_arc_right")],
)
def test_driving_straight_it_turns_away_from_the_side_its_rangefinders_last_saw(
    ranges: tuple[float, float], spin: str, back_arc: str
) -> None:
    # Something near on one side for the first second only, then nothing in range.
    runs = recoveries("forward", range=lambda t: ranges if t < 1.0 else (0.8, 0.8))
    assert [m for m, _ in runs[:2]] == [spin, back_arc]


def test_what_the_rangefinders_see_during_a_recovery_decides_the_next_side() -> None:
    # Stuck driving straight at 1 s; during the spin (1-2 s, no poll) the right rangefinder
    # sweeps past something near. Stuck again at 2.5 s: the back arc turns away from the
    # right, although at every poll the beams read clear.
    runs = recoveries("forward", range=lambda t: (0.8, 0.3) if 1.2 <= t < 1.8 else (0.8, 0.8))
    assert [m for m, _ in runs[:2]] == ["spin_right", "back_arc_right"]


def test_stuck_again_and_again_in_one_place_it_changes_side_and_turns_further() -> None:
    runs = recoveries("arc_left", duration=20.0)
    moves = [m for m, _ in runs]
    # Spin, back arc away from the left; then, the cycle going on, the other side each time,
    # each back arc followed by a spin the same way.
    assert moves[:6] == [
        "spin_right",
        "back_arc_left",
        "back_arc_right",
        "spin_left",
        "back_arc_left",
        "spin_right",
    ]
    assert all(n == 20 for m, n in runs[3:6:2])  # cycle_spin_s 1.0 s


def test_slip_recovery_reports_the_side_and_the_cycle() -> None:
    cruise = layer("cruise", "t_scripted", 10, params={"script": [[0.0, "arc_right"]]})
    result, _, _ = run_fake(make_config([SLIP_AWAY, cruise]), 12.0, script={"encoder": lambda t: 0})
    stuck = [(e.data["side"], e.data["cycle"]) for e in result.events if e.kind == "stuck"]
    assert stuck[:4] == [("right", 0), ("right", 1), ("left", 2), ("right", 3)]


def test_side_moves_need_both_sides() -> None:
    with pytest.raises(ValueError, match="a move for each side"):
        SlipRecoveryParams.model_validate({"back_arc_away": {"left": "back_arc_left"}})


def test_slip_recovery_stays_quiet_while_the_passive_wheel_turns() -> None:
    cfg = make_config([SLIP, FORWARD])
    result, _, _ = run_fake(cfg, 10.0, script={"encoder": lambda t: int(t * 40)})
    assert result.wins["slip"] == 0
    assert result.count("stuck") == 0


def test_slip_recovery_stays_quiet_when_the_wheels_are_not_driving_forward() -> None:
    spin = layer("spinner", "t_scripted", 10, params={"script": [[0.0, "spin_left"]]})
    cfg = make_config([SLIP, spin])
    result, _, _ = run_fake(cfg, 10.0, script={"encoder": lambda t: 0})
    assert result.wins["slip"] == 0


# Bucket avoidance --------------------------------------------------------------------------

AVOID = layer(
    "avoid",
    "proximity_avoid",
    40,
    inputs={"range": "range"},
    params={"threshold_m": 0.3, "clear_m": 0.4, "left_sensors": [0], "right_sensors": [1]},
)


def avoid_moves(ranges: Any, duration: float = 3.0) -> list[MotorState]:
    cfg = make_config([AVOID, FORWARD])
    states: list[MotorState] = []
    run_fake(cfg, duration, script={"range": ranges}, on_iteration=record(states))
    return states


def test_bucket_avoidance_spins_away_from_the_left_sensor() -> None:
    states = avoid_moves(lambda t: (0.2, 0.8))
    assert states[-1].winner == "avoid"
    assert (states[-1].left, states[-1].right) == MOVES["spin_right"]


def test_bucket_avoidance_spins_away_from_the_right_sensor() -> None:
    states = avoid_moves(lambda t: (0.8, 0.25))
    assert (states[-1].left, states[-1].right) == MOVES["spin_left"]


def test_bucket_avoidance_is_quiet_when_nothing_is_near() -> None:
    states = avoid_moves(lambda t: (0.8, 0.8))
    assert all(s.winner == "cruise" for s in states)


def test_bucket_avoidance_keeps_turning_until_clear_then_gives_control_back() -> None:
    # Near at 1 s; at 1.5 s the reading is between threshold and clear (still turning);
    # clear from 2 s on.
    def ranges(t: float) -> tuple[float, float]:
        if t < 1.0:
            return (0.8, 0.8)
        if t < 1.5:
            return (0.25, 0.8)
        if t < 2.0:
            return (0.35, 0.8)
        return (0.8, 0.8)

    states = avoid_moves(ranges)
    by_t = {round(s.iteration / 20, 2): s for s in states}
    assert by_t[0.9].winner == "cruise"
    assert by_t[1.2].winner == "avoid" and by_t[1.2].move == "spin_right"
    assert by_t[1.8].winner == "avoid"
    # Clear at 2.0 s, it turns on for turn_past_s (default 0.3 s) so the body clears too.
    assert by_t[2.2].winner == "avoid"
    assert by_t[2.4].winner == "cruise"


def test_bucket_avoidance_takes_a_sonar_as_it_takes_rangefinders() -> None:
    # Both give metres: the slot asks for distances, not for a kind.
    from subsume.core.checks import stack_problems

    sonar = {"range": {"kind": "sonar", "count": 2, "angles_deg": [30, -30]}}
    cfg = make_config([AVOID, FORWARD], sensors=sonar)
    assert stack_problems(cfg) == []
    states: list[MotorState] = []
    run_fake(cfg, 2.0, script={"range": lambda t: (0.2, 1.5)}, on_iteration=record(states))
    assert (states[-1].winner, states[-1].move) == ("avoid", "spin_right")


@pytest.mark.parametrize("type_", ["proximity_avoid", "wall_follow", "slip_recovery"])
def test_a_slot_for_distances_refuses_a_signal_not_read_in_metres(type_: str) -> None:
    from subsume.core.checks import stack_problems

    bound = {
        "range": "light",
        **({"encoder": "encoder", "drive": "motor"} if "slip" in type_ else {}),
    }
    cfg = make_config([FORWARD])
    bad = cfg.model_copy(
        update={"behaviours": [*cfg.behaviours, cfg.behaviours[0].model_copy(
            update={"name": "bad", "type": type_, "priority": 50, "inputs": bound, "params": {}}
        )]}
    )  # fmt: skip
    assert (
        ("behaviours", 1, "inputs", "range"),
        "'light' is a light signal; this slot needs distances in metres (a rangefinder,"
        " a sonar or any kind read in m)",
    ) in stack_problems(bad)
