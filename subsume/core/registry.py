"""The registry of behaviour types: by short name, by import path, or by entry point.

:data:`BEHAVIOURS` is a :class:`subsume.schema.plugins.Registry` like the sensor kinds',
backends' and missions' registries; it lives here, beside the :class:`Behaviour` it checks,
because the schema below the core knows nothing of behaviours.

>>> resolve("random_walk").__name__
'RandomWalk'
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

from subsume.core.behaviour import Behaviour
from subsume.schema.plugins import Registry

__all__ = ["BEHAVIOURS", "ENTRY_POINT_GROUP", "available", "register", "resolve"]


def _behaviour_type(obj: object) -> type[Behaviour] | None:
    return obj if isinstance(obj, type) and issubclass(obj, Behaviour) else None


BEHAVIOURS: Registry[type[Behaviour]] = Registry(
    "behaviour type",
    "subsume.behaviours",
    {
        "random_walk": "subsume.behaviours.random_walk:RandomWalk",
        "light_seek": "subsume.behaviours.light_seek:LightSeek",
        "slip_recovery": "subsume.behaviours.slip_recovery:SlipRecovery",
        "proximity_avoid": "subsume.behaviours.proximity_avoid:ProximityAvoid",
        "bump_escape": "subsume.behaviours.bump_escape:BumpEscape",
        "wall_follow": "subsume.behaviours.wall_follow:WallFollow",
        "passage": "subsume.behaviours.passage:Passage",
        "rear_guard": "subsume.behaviours.rear_guard:RearGuard",
        "line_follow": "subsume.behaviours.line_follow:LineFollow",
        "obstacle_detour": "subsume.behaviours.obstacle_detour:ObstacleDetour",
        "policy": "subsume.behaviours.policy:Policy",
        "follow_velocity": "subsume.backends.ros2.nav:FollowVelocity",
    },
    _behaviour_type,
    "a subsume Behaviour subclass",
)

ENTRY_POINT_GROUP = BEHAVIOURS.group
B = TypeVar("B", bound=type[Behaviour[Any]])


def register(name: str) -> Callable[[B], B]:
    """Class decorator: make a behaviour type available under a short name."""
    return cast(Callable[[B], B], BEHAVIOURS.register(name))


def available() -> dict[str, str]:
    """Every known short name and where it comes from (built in or an entry point)."""
    return BEHAVIOURS.available()


def resolve(type_name: str) -> type[Behaviour]:
    """Find the class for ``type_name``: ``light_seek``, ``pkg.mod:Class`` or an entry point."""
    return BEHAVIOURS.resolve(type_name)
