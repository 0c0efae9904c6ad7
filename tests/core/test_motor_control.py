"""Motor control: the winner's powers reach the motors only when they are in [-1, 1]."""

from __future__ import annotations

import math
import random
from typing import Any

import pytest
from conftest import make_config

from subsume.core.behaviour import Behaviour
from subsume.core.motor import MotorControl, MotorState


def control(bad: list[tuple[str, tuple[float, float]]] | None = None) -> MotorControl:
    cfg = make_config([{"name": "a", "type": "t_scripted", "priority": 1, "params": {}}])
    if bad is None:
        return MotorControl(cfg.motor)
    return MotorControl(cfg.motor, on_bad_powers=lambda b, p: bad.append((b.name, p)))


def winner(powers: tuple[float, float]) -> Behaviour[Any]:
    b: Behaviour[Any] = Behaviour("a", None, {}, random.Random(0), {})
    # Set past propose(), as a faulty behaviour might: motor control is the last guard.
    b.proposal, b._powers = powers, powers
    return b


def test_nobody_winning_stops_the_motors_ungated_and_not_driving() -> None:
    state = control().command(None, 1.0)
    assert state == MotorState(1, 0.0, 0.0, "stop", None, False, False, math.inf)


def test_the_built_in_stop_move_is_zero_power() -> None:
    assert control().moves["stop"] == (0.0, 0.0)


@pytest.mark.parametrize("powers", [(1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0)])
def test_powers_at_the_limits_reach_the_motors(powers: tuple[float, float]) -> None:
    bad: list[tuple[str, tuple[float, float]]] = []
    state = control(bad).command(winner(powers), 0.0)
    assert (state.left, state.right, state.winner) == (*powers, "a")
    assert bad == []


@pytest.mark.parametrize(
    "powers", [(1.5, 0.0), (-1.5, 0.0), (0.0, 1.5), (0.0, -1.5), (math.nan, 0.0)], ids=repr
)
@pytest.mark.parametrize("told", [True, False], ids=["reported", "unreported"])
def test_powers_out_of_range_stop_the_motors_and_are_reported(
    powers: tuple[float, float], told: bool
) -> None:
    bad: list[tuple[str, tuple[float, float]]] = []
    mc = control(bad if told else None)
    state = mc.command(winner(powers), 2.0)
    assert state == MotorState(1, 0.0, 0.0, "stop", None, False, False, math.inf)
    assert [name for name, _ in bad] == (["a"] if told else [])
    # The next good winner starts a fresh streak: it drives at once.
    good = mc.command(winner((0.5, 0.5)), 2.05)
    assert (good.left, good.right, good.driving, good.driving_since) == (0.5, 0.5, True, 2.05)
