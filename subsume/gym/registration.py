"""The environment's id in Gymnasium's registry.

Gymnasium 1.x has no plug-in entry points (``gymnasium/envs/registration.py`` registers its
own environments and nothing else): an id is known once something registers it.
``import subsume.gym`` does; so does the start-up hook installed with the package (see
``subsume/gym/_site``), once Gymnasium is imported, so that a plain
``gymnasium.make("subsume/LightSeek-v0")`` works too; and ``make`` itself imports a module
named before a colon: ``gymnasium.make("subsume.gym:subsume/LightSeek-v0")``.
"""

from __future__ import annotations

__all__ = ["ENTRY_POINT", "ENV_ID", "register_envs"]

ENV_ID = "subsume/LightSeek-v0"
ENTRY_POINT = "subsume.gym.env:LightSeekEnv"


def register_envs() -> None:
    """Register ``subsume/LightSeek-v0`` (once: Gymnasium warns when an id is registered
    again)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point=ENTRY_POINT)
