"""Lint a valid robot file: mistakes that validation cannot catch, reported as warnings.

A stack can be valid and still not do what its author meant. :func:`lint` warns about:

- a layer that always wants control (a type with ``ALWAYS_ACTIVE``, like ``random_walk``)
  placed above other layers, which can then never win;
- a declared sensor that no behaviour reads;
- a duty rule for a behaviour that never moves the robot (every move its params name stops
  the motors), or for a disabled one: the rule can change nothing;
- an input bound to a signal published at under a quarter of the control rate, so that the
  behaviour acts on the same stale reading for several iterations;
- a wire that acts on nothing (one end disabled), or whose ``by`` always wants control, so
  that the layer it suppresses or inhibits can never win; ``preempts`` with no committed
  layer below it;
- with a trace (``subsume check ROBOT --trace RUN``), chatter: the winner switching more than
  :data:`CHATTER_SWITCHES_PER_S` times in a second, between layers without ``min_hold_s``.

Each warning is ``FILE:LINE:COL: warning: field.path: message``, located like the errors of
``subsume check``.

>>> from subsume.schema.loader import parse_document
>>> from subsume.core.files import validate_robot
>>> from pathlib import Path
>>> doc = parse_document(Path("robots/robot4.yaml").read_text(), Path("robots/robot4.yaml"))
>>> lint(validate_robot(doc), doc)
[]
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from subsume.core.behaviour import Behaviour
from subsume.core.registry import resolve
from subsume.errors import PluginError
from subsume.observe.chatter import CHATTER_SWITCHES_PER_S
from subsume.schema.loader import Document
from subsume.schema.robot import ACTUATOR_SIGNALS, BehaviourConfig, RobotConfig

__all__ = [
    "CHATTER_SWITCHES_PER_S",
    "SLOW_SIGNAL_FRACTION",
    "chatter_problems",
    "lint",
    "lint_problems",
    "lint_trace",
]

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
        *_idle_wires(config, types),
        *_idle_preempts(config),
    ]


def lint_trace(config: RobotConfig, doc: Document, trace: str | Path) -> list[str]:
    """Warnings that need a run of ``config``: chatter in the trace at ``trace``."""
    from subsume.observe.chatter import find_chatter
    from subsume.observe.trace_stats import load_stats  # numpy: only when a trace is linted

    chatter = find_chatter(load_stats(trace))  # one pass: only the stretches are kept
    if chatter is None:
        return []
    problems = chatter_problems(config, chatter.switches, chatter.pair, chatter.at_s)
    return [_located(doc, loc, message) for loc, message in problems]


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
    # An inhibited layer falls silent while its inhibitor speaks: the layers below it win then.
    inhibited = {w.spec.of for w in config.wires if w.kind == "inhibit"}
    for i, bc in enabled:
        cls = types.get(i)
        if cls is None or not cls.ALWAYS_ACTIVE or bc.name in inhibited:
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


def _idle_wires(config: RobotConfig, types: Mapping[int, type[Behaviour]]) -> list[tuple[Loc, str]]:
    problems: list[tuple[Loc, str]] = []
    index = {bc.name: i for i, bc in enumerate(config.behaviours)}
    for j, wire in enumerate(config.wires):
        kind, spec = wire.kind, wire.spec
        here: Loc = ("wires", j, kind)
        ends = [(end, index.get(getattr(spec, end))) for end in ("by", "of")]
        disabled = [
            (end, i) for end, i in ends if i is not None and not config.behaviours[i].enabled
        ]
        if disabled:
            end, i = disabled[0]
            name = config.behaviours[i].name
            problems.append(((*here, end), f"'{name}' is disabled, so this wire never acts"))
            continue
        by = index.get(spec.by)
        cls = None if by is None else types.get(by)
        if by is not None and cls is not None and cls.ALWAYS_ACTIVE:
            verb = "replaces" if kind == "suppress" else "blocks"
            problems.append(
                (
                    (*here, "by"),
                    f"'{spec.by}' ({config.behaviours[by].type}) always wants control, so it"
                    f" {verb} '{spec.of}' for good and '{spec.of}' can never win",
                )
            )
    return problems


def _idle_preempts(config: RobotConfig) -> list[tuple[Loc, str]]:
    problems: list[tuple[Loc, str]] = []
    enabled = _enabled(config)
    for i, bc in enabled:
        if not bc.preempts:
            continue
        if not any(o.min_hold_s > 0 for _, o in enabled if o.priority < bc.priority):
            problems.append(
                (
                    ("behaviours", i, "preempts"),
                    f"no layer below '{bc.name}' has min_hold_s, so there is nothing to preempt",
                )
            )
    return problems


def chatter_problems(
    config: RobotConfig, switches: int, pair: tuple[str, str], at_s: float
) -> list[tuple[Loc, str]]:
    """Warnings for a run whose winner switched ``switches`` times in the second from ``at_s``.

    ``pair`` is the two layers that traded control most in that second; each of them
    without ``min_hold_s`` gets the warning, at its entry.
    """
    if switches <= CHATTER_SWITCHES_PER_S:
        return []
    index = {bc.name: i for i, bc in enumerate(config.behaviours)}
    a, b = pair
    problems: list[tuple[Loc, str]] = []
    for name in dict.fromkeys(pair):
        i = index.get(name)
        if i is None or config.behaviours[i].min_hold_s > 0:
            continue
        other = b if name == a else a
        problems.append(
            (
                ("behaviours", i, "name"),
                f"control chatters: the winner switched {switches} times in one second at"
                f" {at_s:.2f} s, '{name}' <-> '{other}'; give '{name}' a min_hold_s"
                " (see docs/arbitration.md)",
            )
        )
    return problems
