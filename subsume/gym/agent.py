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

    def drive(self, powers: tuple[float, float]) -> None:
        """Propose ``powers``, which the environment has already made two floats in [-1, 1]:
        the same as :meth:`propose`, without its checks (this runs every step)."""
        if self._changed is not None:
            self.propose(powers)
            return
        self.proposal = powers
        self._powers = powers

    async def run(self) -> None:
        # A behaviour whose run returns leaves arbitration: wait until the run ends.
        await asyncio.get_running_loop().create_future()
