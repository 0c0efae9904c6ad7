"""subsume: a small subsumption-architecture framework for robots.

What a script needs is here::

    import subsume

    @subsume.register("wiggle")
    class Wiggle(subsume.Behaviour[subsume.NoParams]):
        async def run(self) -> None: ...

    result = subsume.run("robots/robot4.yaml", seed=1, duration_s=60)
    # or, with observers of your own:
    result = subsume.Session("robots/robot4.yaml", seed=1, duration_s=60).run_sync()
    print(result.metrics)

Names are imported on first use, so ``import subsume`` (and the command line) stays fast.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from subsume.version import __version__

if TYPE_CHECKING:
    from subsume.api import build_runtime, run
    from subsume.backends.base import Backend, BackendConfig, BackendEvent, RunContext
    from subsume.core.behaviour import Behaviour, Inputs, NoParams, SignalInfo
    from subsume.core.files import load_arena, load_robot
    from subsume.core.observer import Observer
    from subsume.core.registry import BEHAVIOURS, register
    from subsume.core.result import RunResult
    from subsume.core.runtime import Runtime
    from subsume.core.session import Session
    from subsume.errors import (
        BackendError,
        BehaviourError,
        ConfigError,
        PluginError,
        SubsumeError,
        TraceError,
        UsageError,
    )
    from subsume.missions.base import Metric, Mission, MissionConfig
    from subsume.schema.base import StrictModel
    from subsume.schema.plugins import BACKENDS, MISSIONS, SENSOR_KINDS
    from subsume.schema.sensor import BoardInput, Mount, SensorConfig, SensorView, WireFormat

_WHERE = {
    "run": "subsume.api",
    "Session": "subsume.core.session",
    "Observer": "subsume.core.observer",
    "build_runtime": "subsume.api",
    "Backend": "subsume.backends.base",
    "BackendConfig": "subsume.backends.base",
    "BackendEvent": "subsume.backends.base",
    "RunContext": "subsume.backends.base",
    "Behaviour": "subsume.core.behaviour",
    "Inputs": "subsume.core.behaviour",
    "NoParams": "subsume.core.behaviour",
    "SignalInfo": "subsume.core.behaviour",
    "StrictModel": "subsume.schema.base",
    "load_robot": "subsume.core.files",
    "load_arena": "subsume.core.files",
    "SubsumeError": "subsume.errors",
    "ConfigError": "subsume.errors",
    "UsageError": "subsume.errors",
    "BackendError": "subsume.errors",
    "BehaviourError": "subsume.errors",
    "PluginError": "subsume.errors",
    "TraceError": "subsume.errors",
    "Metric": "subsume.missions.base",
    "Mission": "subsume.missions.base",
    "MissionConfig": "subsume.missions.base",
    "BACKENDS": "subsume.schema.plugins",
    "BEHAVIOURS": "subsume.core.registry",
    "MISSIONS": "subsume.schema.plugins",
    "SENSOR_KINDS": "subsume.schema.plugins",
    "register": "subsume.core.registry",
    "RunResult": "subsume.core.result",
    "Runtime": "subsume.core.runtime",
    "BoardInput": "subsume.schema.sensor",
    "Mount": "subsume.schema.sensor",
    "SensorConfig": "subsume.schema.sensor",
    "SensorView": "subsume.schema.sensor",
    "WireFormat": "subsume.schema.sensor",
}

__all__ = [
    "BACKENDS",
    "BEHAVIOURS",
    "MISSIONS",
    "SENSOR_KINDS",
    "Backend",
    "BackendConfig",
    "BackendError",
    "BackendEvent",
    "Behaviour",
    "BehaviourError",
    "BoardInput",
    "ConfigError",
    "Inputs",
    "Metric",
    "Mission",
    "MissionConfig",
    "Mount",
    "NoParams",
    "Observer",
    "PluginError",
    "RunContext",
    "RunResult",
    "Runtime",
    "SensorConfig",
    "SensorView",
    "Session",
    "SignalInfo",
    "StrictModel",
    "SubsumeError",
    "TraceError",
    "UsageError",
    "WireFormat",
    "__version__",
    "build_runtime",
    "load_arena",
    "load_robot",
    "register",
    "run",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'subsume' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
