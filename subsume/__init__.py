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
    from subsume.behaviour import Behaviour, Inputs, NoParams, SignalInfo
    from subsume.config.base import StrictModel
    from subsume.config.files import load_arena, load_robot
    from subsume.core.observer import Observer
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
    from subsume.plugins import BACKENDS, BEHAVIOURS, MISSIONS, SENSOR_KINDS
    from subsume.registry import register
    from subsume.sensors.base import BoardInput, Mount, SensorConfig, SensorView, WireFormat

_WHERE = {
    "run": "subsume.api",
    "Session": "subsume.core.session",
    "Observer": "subsume.core.observer",
    "build_runtime": "subsume.api",
    "Backend": "subsume.backends.base",
    "BackendConfig": "subsume.backends.base",
    "BackendEvent": "subsume.backends.base",
    "RunContext": "subsume.backends.base",
    "Behaviour": "subsume.behaviour",
    "Inputs": "subsume.behaviour",
    "NoParams": "subsume.behaviour",
    "SignalInfo": "subsume.behaviour",
    "StrictModel": "subsume.config.base",
    "load_robot": "subsume.config.files",
    "load_arena": "subsume.config.files",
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
    "BACKENDS": "subsume.plugins",
    "BEHAVIOURS": "subsume.plugins",
    "MISSIONS": "subsume.plugins",
    "SENSOR_KINDS": "subsume.plugins",
    "register": "subsume.registry",
    "RunResult": "subsume.core.result",
    "Runtime": "subsume.core.runtime",
    "BoardInput": "subsume.sensors.base",
    "Mount": "subsume.sensors.base",
    "SensorConfig": "subsume.sensors.base",
    "SensorView": "subsume.sensors.base",
    "WireFormat": "subsume.sensors.base",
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
