"""The registry of behaviour types: by short name, by import path, or by entry point.

>>> resolve("random_walk").__name__
'RandomWalk'
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import TypeVar

from subsume.behaviour import Behaviour
from subsume.errors import BehaviourError

__all__ = ["ENTRY_POINT_GROUP", "available", "register", "resolve"]

ENTRY_POINT_GROUP = "subsume.behaviours"
B = TypeVar("B", bound=type[Behaviour])

_builtin: dict[str, type[Behaviour]] = {}
_builtins_loaded = False


def register(name: str) -> Callable[[B], B]:
    """Class decorator: make a behaviour type available under a short name."""

    def deco(cls: B) -> B:
        if name in _builtin and _builtin[name] is not cls:
            raise BehaviourError(f"behaviour type '{name}' is registered twice")
        _builtin[name] = cls
        return cls

    return deco


def _load_builtins() -> None:
    global _builtins_loaded
    if not _builtins_loaded:
        _builtins_loaded = True
        importlib.import_module("subsume.behaviours")


def available() -> dict[str, str]:
    """Every known short name and where it comes from (built in or an entry point)."""
    _load_builtins()
    found = {name: f"{cls.__module__}:{cls.__qualname__}" for name, cls in _builtin.items()}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep.value)
    return found


def resolve(type_name: str) -> type[Behaviour]:
    """Find the class for ``type_name``: ``light_seek``, ``pkg.mod:Class`` or an entry point."""
    if ":" in type_name:
        return _check(type_name, _import_path(type_name))
    _load_builtins()
    if type_name in _builtin:
        return _builtin[type_name]
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == type_name:
            try:
                loaded = ep.load()
            except Exception as exc:
                raise BehaviourError(
                    f"entry point '{type_name}' ({ep.value}) failed to load: {exc}"
                ) from None
            return _check(type_name, loaded)
    known = ", ".join(sorted(available())) or "none"
    raise BehaviourError(f"unknown behaviour type '{type_name}' (known: {known})")


def _import_path(path: str) -> object:
    module_name, _, attr = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise BehaviourError(f"cannot import module '{module_name}': {exc}") from None
    obj: object = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise BehaviourError(f"module '{module_name}' has no attribute '{attr}'") from None
    return obj


def _check(name: str, obj: object) -> type[Behaviour]:
    if isinstance(obj, type) and issubclass(obj, Behaviour):
        return obj
    raise BehaviourError(f"'{name}' is not a subsume Behaviour subclass")
