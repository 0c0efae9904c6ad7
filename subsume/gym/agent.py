"""The agent's layer: a behaviour whose proposals come from outside the stack (a trainer).

It is one layer among the others, at its own priority, so what the agent proposes goes
through the same arbitration as every layer's: the layers above it (the shield) win when
they want control. Its task does nothing but wait; the environment proposes for it at each
control iteration's instant, before the iteration picks.
"""

from __future__ import annotations

import asyncio

from subsume.core.behaviour import Behaviour, NoParams

__all__ = ["AGENT_TYPE", "Agent"]

#: The type the environment's robot file names for the agent's layer.
AGENT_TYPE = "subsume.gym.agent:Agent"


class Agent(Behaviour[NoParams]):
    """The trainer's layer; :class:`subsume.gym.LightSeekEnv` proposes its actions."""

    async def run(self) -> None:
        # A behaviour whose run returns leaves arbitration: wait until the run ends.
        await asyncio.get_running_loop().create_future()
