"""The registry of behaviour types: by short name, by import path, or by entry point.

A thin face of :data:`subsume.plugins.BEHAVIOURS`, kept because user code imports
``register`` from here.

>>> resolve("random_walk").__name__
'RandomWalk'
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

from subsume.behaviour import Behaviour
from subsume.plugins import BEHAVIOURS

__all__ = ["ENTRY_POINT_GROUP", "available", "register", "resolve"]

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
