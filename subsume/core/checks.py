"""Checking that a robot file's behaviour stack can be built: types, params, inputs, moves.

Part of validating a robot file (``config.files.load_robot``): it resolves each behaviour
type through the registry and asks the type about its params and inputs, so a mistake is
reported at its line like any other.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

from subsume.core.behaviour import SignalInfo
from subsume.core.failures import describe_failure
from subsume.core.registry import BEHAVIOURS
from subsume.errors import PluginError
from subsume.schema.robot import RobotConfig
from subsume.suggest import did_you_mean

__all__ = ["signal_info", "stack_problems"]

Loc = tuple[str | int, ...]


def _moves_in(value: Any) -> list[tuple[Loc, str]]:
    if isinstance(value, str):
        return [((), value)]
    if isinstance(value, list | tuple):
        return [((i,), v) for i, v in enumerate(value) if isinstance(v, str)]
    if isinstance(value, Mapping):
        return [((k,), v) for k, v in value.items() if isinstance(v, str)]
    return []


def signal_info(config: RobotConfig, name: str) -> SignalInfo:
    """The kind, size and unit of the signal called ``name`` in this robot."""
    sensor = config.sensors.get(name)
    if sensor is not None:
        unit = sensor.view(config.body.radius_m).unit
        return SignalInfo(name, sensor.kind, getattr(sensor, "count", 1), unit)
    return SignalInfo(name, name)


def stack_problems(config: RobotConfig) -> list[tuple[Loc, str]]:
    """Every problem that would stop the stack from being built, with its field path.

    Resolves each behaviour type, validates its params against the type's model, checks
    that its required input slots are bound (and no unknown slot is), and that every move
    its params name is one of the robot's moves.
    """
    problems: list[tuple[Loc, str]] = list(config.reference_problems())
    moves = {"stop", *config.motor.moves}
    for i, bc in enumerate(config.behaviours):
        here: Loc = ("behaviours", i)
        try:
            cls = BEHAVIOURS.resolve(bc.type)
        except PluginError as exc:
            problems.append(((*here, "type"), str(exc)))
            continue
        if not inspect.iscoroutinefunction(cls.run):
            where = f"{cls.__module__}:{cls.__qualname__}.run"
            problems.append(
                (
                    (*here, "type"),
                    f"{where} is not a coroutine function: write 'async def run(self)'",
                )
            )
            continue
        try:
            params = cls.Params.model_validate(bc.params)
        except ValidationError as exc:
            for err in exc.errors(include_url=False):
                msg = str(err["msg"]).removeprefix("Value error, ")
                if err["type"] == "extra_forbidden":
                    hint = did_you_mean(err["loc"][-1], cls.Params.model_fields)
                    msg = f"unknown param for behaviour type '{bc.type}'{hint}"
                elif err["type"] == "missing":
                    msg = "required param is missing"
                problems.append(((*here, "params", *err["loc"]), msg))
            continue
        slots = set(cls.INPUTS) | set(cls.OPTIONAL_INPUTS)
        for slot in cls.INPUTS:
            if slot not in bc.inputs:
                problems.append(
                    ((*here, "inputs"), f"behaviour type '{bc.type}' needs input '{slot}' bound")
                )
        for slot in bc.inputs:
            if slot not in slots:
                allowed = ", ".join(sorted(slots)) or "none"
                problems.append(
                    (
                        (*here, "inputs", slot),
                        f"behaviour type '{bc.type}' has no input slot '{slot}' (slots: {allowed})",
                    )
                )
        infos = {slot: signal_info(config, sig) for slot, sig in bc.inputs.items()}
        if not any(loc[:3] == (*here, "inputs") for loc, _ in problems):
            try:
                found = cls.check_inputs(params, infos)
            except Exception as exc:  # the user's own check failed: say where, not a crash
                report = describe_failure(exc, cls)
                at = f" at {report.where}" if report.where else ""
                found = [
                    (("inputs",), f"{cls.__qualname__}.check_inputs raised {report.summary}{at}")
                ]
            problems.extend(((*here, *loc), msg) for loc, msg in found)
        for field in cls.MOVE_FIELDS:
            for sub, move in _moves_in(getattr(params, field, None)):
                if move not in moves:
                    known = ", ".join(sorted(moves))
                    problems.append(
                        (
                            (*here, "params", field, *sub),
                            f"no move named '{move}' in motor.moves (moves: {known})"
                            + did_you_mean(move, moves),
                        )
                    )
    return problems
