"""Building a behaviour stack from a robot file (the checks live in ``config.checks``)."""

from __future__ import annotations

from subsume.core.behaviour import Behaviour, Inputs, derive_rng
from subsume.core.checks import stack_problems
from subsume.core.registry import resolve
from subsume.core.signals import SignalBus
from subsume.errors import ConfigError
from subsume.schema.robot import RobotConfig

__all__ = ["build_stack", "stack_problems"]


def build_stack(config: RobotConfig, bus: SignalBus, seed: int) -> list[Behaviour]:
    """Instantiate every enabled behaviour with its params, inputs and seeded RNG."""
    problems = stack_problems(config)
    if problems:
        raise ConfigError([f"{'.'.join(str(p) for p in loc)}: {msg}" for loc, msg in problems])
    moves = {"stop": (0.0, 0.0), **config.motor.moves}
    stack: list[Behaviour] = []
    for bc in config.behaviours:
        if not bc.enabled:
            continue
        cls = resolve(bc.type)
        params = cls.Params.model_validate(bc.params)
        inputs = Inputs({slot: bus[sig] for slot, sig in bc.inputs.items()})
        stack.append(
            cls(bc.name, params, inputs, derive_rng(seed, bc.name), moves, priority=bc.priority)
        )
    return stack
