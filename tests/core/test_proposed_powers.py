"""A behaviour's ``(left, right)`` proposal is taken only as two finite numbers in [-1, 1]."""

from __future__ import annotations

import math
import random
from typing import Any

import pytest

from subsume.core.behaviour import Behaviour, CommandError


def layer() -> Behaviour[Any]:
    return Behaviour("b", None, {}, random.Random(0), {"stop": (0.0, 0.0)})


@pytest.mark.parametrize("command", [(1, -1), (-1.0, 1.0), (0.25, -0.5), (1, 0), (0, -1)], ids=repr)
def test_powers_within_the_limits_are_proposed_as_floats(command: tuple[float, float]) -> None:
    b = layer()
    b.propose(command)
    assert b.proposal == command
    assert b.powers == (float(command[0]), float(command[1]))
    assert all(type(p) is float for p in b.powers)


@pytest.mark.parametrize(
    "command",
    [
        (1.01, 0.0),
        (-1.01, 0.0),
        (0.0, 1.01),
        (0.0, -1.01),
        (math.nan, 0.0),
        (0.0, math.inf),
        (True, 0.0),
        (0.0, False),
        (0.5,),
        (0.5, 0.5, 0.5),
        [0.5, 0.5],
        ("0.5", 0.5),
    ],
    ids=repr,
)
def test_anything_else_is_refused_with_the_behaviour_and_the_command_named(
    command: Any,
) -> None:
    b = layer()
    with pytest.raises(CommandError, match=r"behaviour 'b' proposed .*a command is a move name"):
        b.propose(command)
    assert b.proposal is None
    assert b.powers == (0.0, 0.0)
