"""Lint a valid robot file: mistakes that validation cannot catch, reported as warnings.

A stack can be valid and still not do what its author meant. :func:`lint` warns about:

- a layer that always wants control (a type with ``ALWAYS_ACTIVE``, like ``random_walk``)
  placed above other layers, which can then never win;
- a declared sensor that no behaviour reads;
- a duty rule for a behaviour that never moves the robot (every move its params name stops
  the motors), or for a disabled one: the rule can change nothing;
- an input bound to a signal published at under a quarter of the control rate, so that the
  behaviour acts on the same stale reading for several iterations.

Each warning is ``FILE:LINE:COL: warning: field.path: message``, located like the errors of
``subsume check``.

>>> from subsume.config.loader import parse_document
>>> from subsume.config.files import validate_robot
>>> from pathlib import Path
>>> doc = parse_document(Path("robots/robot4.yaml").read_text(), Path("robots/robot4.yaml"))
>>> lint(validate_robot(doc), doc)
[]
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

from subsume.behaviour import Behaviour
from subsume.config.loader import Document
from subsume.config.robot import ACTUATOR_SIGNALS, BehaviourConfig, RobotConfig
from subsume.errors import PluginError
from subsume.registry import resolve

__all__ = ["SLOW_SIGNAL_FRACTION", "lint", "lint_problems"]

Loc = tuple[str | int, ...]
#: An input whose signal is published at under this fraction of ``motor.rate_hz`` is slow.
SLOW_SIGNAL_FRACTION = 0.25


def lint(config: RobotConfig, doc: Document) -> list[str]:
    """Every warning for ``config`` as ``FILE:LINE:COL: warning: field.path: message``."""
    return [_located(doc, loc, message) for loc, message in lint_problems(config)]


def lint_problems(config: RobotConfig) -> list[tuple[Loc, str]]:
    """Every warning for ``config``, as ``(field path, message)``, in file order."""
    types = _types(config)
    return [
        *_unreachable_layers(config, types),
        *_unread_sensors(config),
        *_slow_inputs(config),
        *_idle_duty_rules(config, types),
    ]


def _located(doc: Document, loc: Loc, message: str) -> str:
    line, col = doc.where(loc)
    field = ".".join(str(p) for p in loc) or "<root>"
    return f"{doc.path}:{line}:{col}: warning: {field}: {message}"


def _types(config: RobotConfig) -> dict[int, type[Behaviour]]:
    """The behaviour type of each entry that resolves (a valid file's all do)."""
    types: dict[int, type[Behaviour]] = {}
    for i, bc in enumerate(config.behaviours):
        try:
            types[i] = resolve(bc.type)
        except PluginError:
            continue
    return types


#: How many of the layers below an always-active one a warning names.
NAMED_LAYERS = 5


def _enabled(config: RobotConfig) -> list[tuple[int, BehaviourConfig]]:
    return [(i, bc) for i, bc in enumerate(config.behaviours) if bc.enabled]


def _unreachable_layers(
    config: RobotConfig, types: Mapping[int, type[Behaviour]]
) -> list[tuple[Loc, str]]:
    problems: list[tuple[Loc, str]] = []
    enabled = _enabled(config)
    # Highest first, once: the layers below one are then a suffix (a stack of 5000 layers
    # used to sort 5000 times and name every layer below in every warning).
    ranked = sorted((other for _, other in enabled), key=lambda other: -other.priority)
    position = {id(other): n for n, other in enumerate(ranked)}
    for i, bc in enabled:
        cls = types.get(i)
        if cls is None or not cls.ALWAYS_ACTIVE:
            continue
        first = position[id(bc)] + 1  # priorities are unique: all after it are below it
        count = len(ranked) - first
        if count:
            names = ", ".join(f"'{o.name}'" for o in ranked[first : first + NAMED_LAYERS])
            if count > NAMED_LAYERS:
                names += f" and {count - NAMED_LAYERS} more"
            layers = "layer" if count == 1 else "layers"
            problems.append(
                (
                    ("behaviours", i, "priority"),
                    f"'{bc.name}' ({bc.type}) always wants control, so the {layers} below it"
                    f" ({names}) can never win; give it the lowest priority",
                )
            )
    return problems


def _unread_sensors(config: RobotConfig) -> list[tuple[Loc, str]]:
    # A sensor only a disabled layer reads is left alone: disabling a layer is deliberate.
    read = {sig for bc in config.behaviours for sig in bc.inputs.values()}
    return [
        (("sensors", name), f"no behaviour reads sensor '{name}'; bind it or remove it")
        for name in config.sensors
        if name not in read
    ]


def _rate_hz(config: RobotConfig, signal: str) -> float | None:
    sensor = config.sensors.get(signal)
    if sensor is not None:
        return sensor.rate_hz
    if signal in ACTUATOR_SIGNALS:
        return config.motor.rate_hz
    return None  # a backend's own signal (the serial link): its rate is the backend's


def _slow_inputs(config: RobotConfig) -> list[tuple[Loc, str]]:
    problems: list[tuple[Loc, str]] = []
    control_hz = config.motor.rate_hz
    for i, bc in _enabled(config):
        for slot, signal in bc.inputs.items():
            rate = _rate_hz(config, signal)
            if rate is None or rate >= SLOW_SIGNAL_FRACTION * control_hz:
                continue
            problems.append(
                (
                    ("behaviours", i, "inputs", slot),
                    f"'{signal}' is published at {rate:g} Hz, under a quarter of the"
                    f" {control_hz:g} Hz control rate: '{bc.name}' acts on each reading for"
                    f" {control_hz / rate:.0f} iterations; raise its rate_hz",
                )
            )
    return problems


def _named_moves(value: Any) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, list | tuple):
        return [v for v in value if isinstance(v, str)]
    if isinstance(value, Mapping):
        return [v for v in value.values() if isinstance(v, str)]
    return []


def _never_moves(cls: type[Behaviour], bc: BehaviourConfig, config: RobotConfig) -> str | None:
    """The moves a behaviour can propose, when its type names them and all of them stop."""
    if not cls.MOVE_FIELDS:
        return None  # it proposes raw powers, or nothing we can see: no judgement
    try:
        params = cls.Params.model_validate(bc.params)
    except ValidationError:
        return None
    moves = {"stop": (0.0, 0.0), **config.motor.moves}
    named = [m for field in cls.MOVE_FIELDS for m in _named_moves(getattr(params, field, None))]
    if named and all(moves.get(m) == (0.0, 0.0) for m in named):
        return ", ".join(dict.fromkeys(named))
    return None


def _idle_duty_rules(
    config: RobotConfig, types: Mapping[int, type[Behaviour]]
) -> list[tuple[Loc, str]]:
    problems: list[tuple[Loc, str]] = []
    index = {bc.name: i for i, bc in enumerate(config.behaviours)}
    for j, rule in enumerate(config.motor.duty):
        i = index.get(rule.behaviour)
        if i is None:
            continue  # validation reports it
        bc = config.behaviours[i]
        here: Loc = ("motor", "duty", j, "behaviour")
        if not bc.enabled:
            problems.append((here, f"'{bc.name}' is disabled, so this duty rule never applies"))
            continue
        cls = types.get(i)
        stops = None if cls is None else _never_moves(cls, bc, config)
        if stops is not None:
            problems.append(
                (
                    here,
                    f"'{bc.name}' never moves the robot (its moves: {stops}), so switching"
                    " its motors off changes nothing",
                )
            )
    return problems
