"""Gymnasium environments on subsume's stack (the ``gym`` extra): a learned layer under a
hand-written shield. Importing this package registers ``subsume/LightSeek-v0``::

    import gymnasium, subsume.gym
    env = gymnasium.make("subsume/LightSeek-v0", shield=True)

See docs/learning.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from subsume.gym.registration import ENV_ID, register_envs

if TYPE_CHECKING:
    from subsume.gym.env import LightSeekEnv, StepOutcome

__all__ = ["ENV_ID", "LightSeekEnv", "StepOutcome", "register_envs"]

register_envs()


def __getattr__(name: str) -> Any:
    if name in ("LightSeekEnv", "StepOutcome"):
        from subsume.gym import env

        return getattr(env, name)
    raise AttributeError(f"module 'subsume.gym' has no attribute '{name}'")
