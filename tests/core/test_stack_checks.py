"""What stops a stack from being built is found before the run, each with its field path."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from subsume.core.behaviour import Behaviour, SignalInfo
from subsume.core.checks import stack_problems
from subsume.core.files import load_robot
from subsume.core.registry import register
from subsume.schema.robot import RobotConfig

ROBOT = Path(__file__).with_name("robot4_frozen.yaml")


class NeedsParams(BaseModel):
    gain: float


@register("t_core_not_async")
class NotAsync(Behaviour):
    def run(self) -> None:  # type: ignore[override]
        return None


@register("t_core_needs")
class Needs(Behaviour):
    Params = NeedsParams
    INPUTS = ("light",)
    OPTIONAL_INPUTS = ("range",)

    async def run(self) -> None:
        return None


@register("t_core_checks")
class Checks(Behaviour):
    INPUTS = ("light",)

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        info = inputs["light"]
        if info.count != 3:
            return [(("inputs", "light"), f"{info.name}: {info.kind} x{info.count} ({info.unit})")]
        return []

    async def run(self) -> None:
        return None


@register("t_core_check_raises")
class CheckRaises(Checks):
    @classmethod
    def check_inputs(cls, params: BaseModel, inputs: Mapping[str, SignalInfo]) -> Any:
        raise KeyError("light")


def problems_of(*changes: tuple[int, dict[str, Any]]) -> list[tuple[tuple[str | int, ...], str]]:
    data = load_robot(ROBOT).model_dump()
    for i, change in changes:
        data["behaviours"][i].update(change)
    return stack_problems(RobotConfig.model_validate(data))


def test_robot4_as_written_has_no_problem() -> None:
    assert problems_of() == []


def test_each_misnamed_type_param_slot_and_move_is_found_with_its_path() -> None:
    r4 = load_robot(ROBOT).model_dump()["behaviours"]
    spin_away = {**r4[1]["params"]["spin_away"], "left": "spin_rite"}
    problems = problems_of(
        (0, {"type": "proximity_avod"}),
        (1, {"params": {**r4[1]["params"], "spin_away": spin_away}}),
        (2, {"params": {**r4[2]["params"], "ambiant": 1, "moves": ["fwd", "forward", 3]}}),
        (3, {"inputs": {"foo": "light"}}),
    )
    assert [loc for loc, _ in problems] == [
        ("behaviours", 0, "type"),
        ("behaviours", 1, "params", "spin_away", "left"),
        ("behaviours", 2, "params", "moves", 2),
        ("behaviours", 2, "params", "ambiant"),
        ("behaviours", 3, "inputs", "foo"),
    ]
    messages = [m for _, m in problems]
    assert messages[0].startswith("unknown behaviour type 'proximity_avod' (known: ")
    assert messages[0].endswith("did you mean 'proximity_avoid'?")
    assert messages[1] == (
        "no move named 'spin_rite' in motor.moves (moves: arc_left, arc_right, back_arc_left,"
        " back_arc_right, forward, spin_left, spin_right, stop); did you mean 'spin_right'?"
    )
    assert messages[3] == "unknown param for behaviour type 'light_seek'; did you mean 'ambient'?"
    assert messages[4] == "behaviour type 'random_walk' has no input slot 'foo' (slots: none)"


def test_a_bad_move_in_a_list_is_found_when_the_params_are_valid() -> None:
    r4 = load_robot(ROBOT).model_dump()["behaviours"]
    problems = problems_of((2, {"params": {**r4[2]["params"], "moves": ["fwd", "forward"] * 2}}))
    assert [(loc, m.split(" (")[0]) for loc, m in problems] == [
        (("behaviours", 2, "params", "moves", 0), "no move named 'fwd' in motor.moves"),
        (("behaviours", 2, "params", "moves", 2), "no move named 'fwd' in motor.moves"),
    ]


def test_a_run_that_is_not_a_coroutine_function_is_refused() -> None:
    [(loc, msg)] = problems_of((3, {"type": "t_core_not_async", "params": {}}))
    assert loc == ("behaviours", 3, "type")
    assert msg == (
        f"{__name__}:NotAsync.run is not a coroutine function: write 'async def run(self)'"
    )


def test_a_missing_param_and_a_missing_input_are_named() -> None:
    assert problems_of((3, {"type": "t_core_needs", "params": {}})) == [
        (("behaviours", 3, "params", "gain"), "required param is missing")
    ]
    assert problems_of((3, {"type": "t_core_needs", "params": {"gain": "x"}}))[0][0] == (
        "behaviours",
        3,
        "params",
        "gain",
    )
    problems = problems_of(
        (3, {"type": "t_core_needs", "params": {"gain": 1.0}, "inputs": {"range": "range"}})
    )
    assert problems == [
        (("behaviours", 3, "inputs"), "behaviour type 't_core_needs' needs input 'light' bound")
    ]
    both = {"light": "light", "range": "range"}
    assert problems_of((3, {"type": "t_core_needs", "params": {"gain": 1.0}, "inputs": both})) == []


def test_the_type_s_own_input_check_sees_each_signal_s_kind_size_and_unit() -> None:
    problems = problems_of(
        (3, {"type": "t_core_checks", "params": {}, "inputs": {"light": "light"}})
    )
    assert problems == [(("behaviours", 3, "inputs", "light"), "light: light x4 ()")]
    problems = problems_of(
        (3, {"type": "t_core_checks", "params": {}, "inputs": {"light": "range"}})
    )
    assert problems == [(("behaviours", 3, "inputs", "light"), "range: rangefinder x2 (m)")]
    assert problems_of(
        (3, {"type": "t_core_checks", "params": {}, "inputs": {"light": "motor"}})
    ) == [(("behaviours", 3, "inputs", "light"), "motor: motor x1 ()")]


def test_an_input_check_that_raises_is_a_problem_saying_where() -> None:
    [(loc, msg)] = problems_of(
        (3, {"type": "t_core_check_raises", "params": {}, "inputs": {"light": "light"}})
    )
    assert loc == ("behaviours", 3, "inputs")
    assert msg.startswith("CheckRaises.check_inputs raised KeyError: 'light' at ")
    assert "test_stack_checks.py:" in msg


def test_the_input_check_is_skipped_while_the_inputs_themselves_are_wrong() -> None:
    problems = problems_of(
        (
            3,
            {
                "type": "t_core_check_raises",
                "params": {},
                "inputs": {"light": "light", "x": "range"},
            },
        )
    )
    assert [loc for loc, _ in problems] == [("behaviours", 3, "inputs", "x")]
