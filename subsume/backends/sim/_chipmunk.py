"""The one module that touches pymunk's private parts: its cffi binding of chipmunk.

pymunk's public wrappers build result objects (``SegmentQueryInfo``, ``Vec2d``) and check
their arguments on every call; the simulator's hot paths call the very C functions the
wrappers call, without the wrappers. Everything here falls back to the public API when
pymunk lacks its cffi module (or names it differently), so a pymunk release that moves it
costs speed, never correctness; ``tests/backends/sim/test_chipmunk.py`` fails loudly when the
fast path is lost on the pinned pymunk.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pymunk

try:
    from pymunk._chipmunk_cffi import ffi as _ffi
    from pymunk._chipmunk_cffi import lib as _lib
except ImportError:  # pragma: no cover - a pymunk without it gets the public API
    _ffi = _lib = None

__all__ = ["FAST", "BodyAccess", "RayCaster", "fast_space_step"]

#: Whether the fast paths are available with this pymunk.
FAST = _lib is not None


class RayCaster:
    """The first shape a segment meets, like ``Space.segment_query_first`` but about four times
    faster: pymunk builds a ``SegmentQueryInfo``, two ``Vec2d`` and looks the shape up on every
    query; a sensor only needs how far along the hit is and, for shadows, which shape it was.

    ``fast=False`` (or a pymunk without its cffi module) uses the public API instead.
    """

    def __init__(self, space: pymunk.Space, fast: bool = True) -> None:
        self._space = space
        cp_space = getattr(space, "_space", None)
        self._fast = fast and _lib is not None and cp_space is not None
        if self._fast:
            assert _ffi is not None and _lib is not None
            self._cp_space: Any = cp_space
            self._cp_query: Any = _lib.cpSpaceSegmentQueryFirst
            self._info: Any = _ffi.new("cpSegmentQueryInfo *")
            self._null: Any = _ffi.NULL

    def handle(self, shape: pymunk.Shape) -> object:
        """What :meth:`first` returns for ``shape``, to compare hits against."""
        return getattr(shape, "_shape", shape) if self._fast else shape

    def first(
        self,
        start: tuple[float, float],
        end: tuple[float, float],
        shape_filter: pymunk.ShapeFilter,
    ) -> tuple[float, object | None]:
        """``(alpha, shape handle)`` of the first hit, alpha in [0, 1]; ``(1.0, None)`` if none."""
        if self._fast:
            info = self._info
            hit = self._cp_query(self._cp_space, start, end, 0.0, shape_filter, info)
            if hit == self._null:
                return (1.0, None)
            return (info.alpha, hit)
        result = self._space.segment_query_first(start, end, 0.0, shape_filter)
        if result is None:
            return (1.0, None)
        return (result.alpha, result.shape)


def fast_space_step(space: pymunk.Space) -> Callable[[float], None]:
    """``space.step`` without pymunk's wrapper, which only queues shapes added or removed inside
    callbacks (the simulator never does). Call ``space.step`` once first: that checks every
    body's mass."""
    handle = getattr(space, "_space", None)
    if _lib is None or handle is None:
        return space.step
    step = _lib.cpSpaceStep

    def fast(dt: float) -> None:
        step(handle, dt)

    return fast


class BodyAccess:
    """A body's position, angle and velocities, and the force and torque to set on it, by
    chipmunk's own calls.

    pymunk's ``Body`` properties wrap one C call each in an assert and a new ``Vec2d``;
    calling the C functions saves about 1 us of a 3 us physics step.
    """

    __slots__ = (
        "get_angle",
        "get_angular_velocity",
        "get_position",
        "get_velocity",
        "handle",
        "set_force",
        "set_torque",
    )

    def __init__(self, body: pymunk.Body) -> None:
        handle = getattr(body, "_body", None)
        if _lib is not None and handle is not None:
            self.handle: Any = handle
            self.get_position: Callable[[Any], Any] = _lib.cpBodyGetPosition
            self.get_angle: Callable[[Any], float] = _lib.cpBodyGetAngle
            self.get_velocity: Callable[[Any], Any] = _lib.cpBodyGetVelocity
            self.get_angular_velocity: Callable[[Any], float] = _lib.cpBodyGetAngularVelocity
            self.set_force: Callable[[Any, tuple[float, float]], None] = _lib.cpBodySetForce
            self.set_torque: Callable[[Any, float], None] = _lib.cpBodySetTorque
        else:  # pragma: no cover - only without pymunk's cffi module
            self.handle = body
            self.get_position = _get("position")
            self.get_angle = _get("angle")
            self.get_velocity = _get("velocity")
            self.get_angular_velocity = _get("angular_velocity")
            self.set_force = _set("force")
            self.set_torque = _set("torque")


def _get(name: str) -> Callable[[Any], Any]:
    return lambda body: getattr(body, name)


def _set(name: str) -> Callable[[Any, Any], None]:
    return lambda body, value: setattr(body, name, value)
