"""What a backend's author needs, in one place: the backend interface (from
:mod:`subsume.core.backend`) and the robot-file model it extends (from
:mod:`subsume.schema.backend`).

A backend is a plug-in: its robot-file model is a :class:`BackendConfig` subclass registered
under its ``type`` (:data:`subsume.schema.plugins.BACKENDS`, entry-point group
``subsume.backends``), and :meth:`BackendConfig.create` builds the :class:`Backend` for a
run. Backends that advance a world of their own in virtual time are stepped backends
(:class:`SteppedBackend`).
"""

from __future__ import annotations

from subsume.core.backend import Backend, BackendEvent, LivePose, SteppedBackend
from subsume.schema.backend import BackendConfig, RunContext

__all__ = [
    "Backend",
    "BackendConfig",
    "BackendEvent",
    "LivePose",
    "RunContext",
    "SteppedBackend",
]
