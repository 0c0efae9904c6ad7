"""The explorer's layers one by one: each takes over when it should and lets go when it should
(robots/robot4_explorer.yaml on the fake backend, sensor readings scripted over time)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from conftest import REPO, run_fake

from subsume.core.files import load_robot
from subsume.core.motor import MotorState
from subsume.schema.robot import RobotConfig

EXPLORER = load_robot(REPO / "robots" / "robot4_explorer.yaml")
FAR = 2.0
DARK = (0.15, 0.15, 0.15, 0.15)
RATE_HZ = EXPLORER.motor.rate_hz


def explorer() -> RobotConfig:
    from subsume.backends.fake import FakeBackendConfig

    return EXPLORER.model_copy(update={"backend": FakeBackendConfig(type="fake")})


def winners(script: dict[str, Callable[[float], Any]], duration: float = 3.0) -> list[MotorState]:
    states: list[MotorState] = []
    run_fake(
        explorer(),
        duration,
        # The passive wheel turns (slip recovery sees the robot move), the room is dark.
        script={"light": lambda t: DARK, "encoder": lambda t: int(400 * 0.2 * t), **script},
        on_iteration=lambda run, s: states.append(s),
    )
    return states


def at(states: list[MotorState], t: float) -> MotorState:
    return states[round(t * RATE_HZ) - 1]


def test_in_a_passage_the_explorer_drives_on_where_bucket_avoidance_would_spin() -> None:
    # Both of robot4's beams see a wall 0.45 m off (under bucket avoidance's clear_m, 0.5
    # m), nothing is ahead: drive on. Then the left wall comes nearer than bucket
    # avoidance's threshold: the passage layer lets go and bucket avoidance spins away.
    def sides(t: float) -> tuple[float, float]:
        return (0.45, 0.45) if t < 1.5 else (0.3, 0.45)

    states = winners({"range": sides, "walls": lambda t: (FAR, FAR, FAR)})
    assert (at(states, 1.0).winner, at(states, 1.0).move) == ("passage", "forward")
    assert (at(states, 2.5).winner, at(states, 2.5).move) == ("bucket_avoidance", "spin_right")


def test_the_passage_layer_arcs_toward_the_more_open_side() -> None:
    states = winners(
        {"range": lambda t: (0.8, 0.5), "walls": lambda t: (FAR, FAR, FAR)}, duration=1.0
    )
    assert (at(states, 0.5).winner, at(states, 0.5).move) == ("passage", "arc_left")


def test_with_something_beside_a_shoulder_the_passage_layer_drives_straight_on() -> None:
    # The sides differ (it would arc left), but the beam looking out to the right sees
    # something 0.25 m off (under side_near_m, over side_clear_m): an arc would swing the
    # rear or the front toward it, so it drives straight on.
    states = winners(
        {"range": lambda t: (0.8, 0.5), "walls": lambda t: (FAR, FAR, 0.25)}, duration=1.0
    )
    assert (at(states, 0.5).winner, at(states, 0.5).move) == ("passage", "forward")


def test_the_passage_layer_lets_go_when_something_is_ahead() -> None:
    # Both sides see a wall 0.45 m off, but the beam ahead sees something at 0.4 m: that is
    # no passage (a bucket dead ahead, between robot4's beams): the layers below decide.
    states = winners(
        {"range": lambda t: (0.45, 0.45), "walls": lambda t: (FAR, 0.4, FAR)}, duration=1.0
    )
    assert all(s.winner != "passage" for s in states)


def test_out_in_the_open_the_passage_layer_stays_out_of_the_way() -> None:
    # One side open (beyond narrow_m): no passage; the search layer and random walk drive.
    states = winners(
        {"range": lambda t: (1.5, 0.45), "walls": lambda t: (FAR, FAR, FAR)}, duration=1.0
    )
    assert all(s.winner != "passage" for s in states)


def test_with_no_light_in_view_the_search_layer_follows_a_wall_and_goal_seeking_overrides_it() -> (
    None
):
    # A wall 0.4 m to the left (the search layer's left sensor): it takes the wall up.
    # From 2 s a bulb is in view, brightest on the front right: goal seeking takes over.
    def light(t: float) -> tuple[float, ...]:
        return DARK if t < 2.0 else (0.2, 0.35, 0.6, 0.3)

    states = winners(
        {"light": light, "range": lambda t: (FAR, FAR), "walls": lambda t: (0.4, FAR, FAR)},
        duration=3.0,
    )
    assert at(states, 1.0).winner == "search"
    assert at(states, 2.9).winner == "goal_seeking"


def test_robot4s_four_layers_are_in_the_explorer_as_they_are_in_robot4() -> None:
    robot4 = load_robot(REPO / "robots" / "robot4.yaml")
    layers = {b.name: b for b in EXPLORER.behaviours}
    for b in robot4.behaviours:
        assert layers[b.name] == b
    assert EXPLORER.motor == robot4.motor and EXPLORER.body == robot4.body


def test_the_passage_layer_lets_go_with_something_beside_the_robots_shoulder() -> None:
    # Both of robot4's beams see a wall 0.45 m off, nothing is ahead, but the beam looking
    # out to the left sees something 0.1 m off, which the beams at 30 degrees pass by: the
    # passage layer lets the search layer, which keeps its distance from it, drive.
    states = winners(
        {"range": lambda t: (0.45, 0.45), "walls": lambda t: (0.1, FAR, FAR)}, duration=1.0
    )
    assert all(s.winner != "passage" for s in states)
    assert at(states, 0.5).winner == "search"


def test_a_bucket_dead_ahead_between_robot4s_beams_turns_the_explorer_from_a_bulb_behind_it() -> (
    None
):
    # A bulb in view, brightest ahead; from 1.0 s to 2.0 s something dead ahead, 0.2 m off,
    # that robot4's beams at 30 degrees pass by: the ahead layer spins away over goal seeking,
    # and lets it drive again once the beam ahead reads clear.
    def walls(t: float) -> tuple[float, float, float]:
        return (FAR, 0.2 if 1.0 <= t < 2.0 else FAR, FAR)

    states = winners(
        {"light": lambda t: (0.2, 0.6, 0.6, 0.2), "range": lambda t: (FAR, FAR), "walls": walls}
    )
    assert at(states, 0.8).winner == "goal_seeking"
    assert (at(states, 1.5).winner, at(states, 1.5).move) == ("ahead_avoidance", "spin_right")
    assert at(states, 2.9).winner == "goal_seeking"


def test_a_passage_side_sensor_the_ahead_input_lacks_is_a_located_config_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from subsume.cli import main

    robot = str(REPO / "robots" / "robot4_explorer.yaml")
    side = "behaviours.passage.params.side_sensors=[0,3]"
    code = main(["run", robot, "--duration", "1", "--set", side])
    err = capsys.readouterr().err
    assert code == 2
    assert "robot4_explorer.yaml:" in err and "params.side_sensors.1: sensor index 3" in err


def test_the_passage_layer_lets_bucket_avoidance_finish_the_turn_it_has_begun() -> None:
    # A bucket on the left under bucket avoidance's threshold (0.4 m) at 1.0 s; from 1.1 s
    # the beam reads 0.45 m: over the passage layer's too_close_m, under avoidance's clear_m
    # (0.5 m), and from 1.6 s clear. The passage layer, whose wire would silence avoidance,
    # stays out until the turn is done (clear and 0.4 s past), then drives on.
    def sides(t: float) -> tuple[float, float]:
        if t < 1.0:
            return (FAR, FAR)
        return (0.3, 0.7) if t < 1.1 else (0.45, 0.7) if t < 1.6 else (0.7, 0.7)

    states = winners({"range": sides, "walls": lambda t: (FAR, FAR, FAR)})
    assert (at(states, 1.3).winner, at(states, 1.3).move) == ("bucket_avoidance", "spin_right")
    assert at(states, 1.8).winner == "bucket_avoidance"
    assert (at(states, 2.5).winner, at(states, 2.5).move) == ("passage", "forward")


def test_a_turn_that_outlasts_yield_s_is_a_spin_in_a_passage_and_the_passage_layer_cuts_it() -> (
    None
):
    # Both of robot4's beams see a wall 0.45 m off, under avoidance's clear_m: once it has
    # begun to turn (the left wall under 0.4 m at 1.0 s), it would spin for good. After
    # yield_s (1.5 s) of it the passage layer takes over and drives on.
    def sides(t: float) -> tuple[float, float]:
        return (0.3, 0.45) if 1.0 <= t < 1.1 else (0.45, 0.45)

    states = winners({"range": sides, "walls": lambda t: (FAR, FAR, FAR)}, duration=4.0)
    assert at(states, 0.5).winner == "passage"
    assert at(states, 2.3).winner == "bucket_avoidance"
    assert (at(states, 3.0).winner, at(states, 3.0).move) == ("passage", "forward")


def test_a_passage_layer_yielding_without_the_drive_input_is_a_located_config_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from subsume.cli import main

    robot = str(REPO / "robots" / "robot4_explorer.yaml")
    inputs = "behaviours.passage.inputs={range: range, ahead: walls}"
    code = main(["run", robot, "--duration", "1", "--set", inputs])
    err = capsys.readouterr().err
    assert code == 2
    assert "robot4_explorer.yaml:" in err and "params.yield_to: yield_to needs the drive" in err


def test_along_a_wall_the_passage_layer_cuts_bucket_avoidances_turn_at_once() -> None:
    # The same turn as above, but on the left both robot4's beam and the beam looking out
    # to the left see something under wall_m (0.65 m): a wall alongside (a bucket is too
    # small for both), where turning on would only point the robot at the next wall. The
    # passage layer takes over as soon as robot4's beams read over its too_close_m.
    def sides(t: float) -> tuple[float, float]:
        if t < 1.0:
            return (FAR, FAR)
        return (0.3, 0.7) if t < 1.1 else (0.45, 0.7)

    states = winners({"range": sides, "walls": lambda t: (0.4, FAR, FAR)})
    assert at(states, 1.05).winner == "bucket_avoidance"
    assert at(states, 1.3).winner == "passage"


def test_a_bucket_beside_the_shoulder_that_only_the_side_beam_sees_is_no_wall() -> None:
    # The beam looking out to the left sees something 0.4 m off, but robot4's left beam
    # reads clear once the turn has begun: something small (a bucket), not a wall. Bucket
    # avoidance finishes its turn.
    def sides(t: float) -> tuple[float, float]:
        if t < 1.0:
            return (FAR, FAR)
        return (0.3, 0.7) if t < 1.1 else (0.7, 0.7)

    states = winners({"range": sides, "walls": lambda t: (0.4, FAR, FAR)})
    assert at(states, 1.3).winner == "bucket_avoidance"


def test_wall_m_with_one_side_sensor_is_a_located_config_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from subsume.cli import main

    robot = str(REPO / "robots" / "robot4_explorer.yaml")
    code = main(
        ["run", robot, "--duration", "1", "--set", "behaviours.passage.params.side_sensors=[0]"]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "robot4_explorer.yaml:" in err and "wall_m needs side_sensors [left, right]" in err
