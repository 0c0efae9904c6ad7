"""Running a robot from a script: build the backend a robot file names, run, get a result.

>>> result = run("robots/robot4.yaml", seed=1, duration_s=5.0)  # doctest: +SKIP
>>> result.metrics["reached_bulb"]  # doctest: +SKIP
False
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.backends.base import Backend, BackendConfig, RunContext
from subsume.config.robot import RobotConfig

if TYPE_CHECKING:
    from subsume.motor import MotorState
    from subsume.runtime import RunResult, Runtime
    from subsume.trace import TraceWriter

__all__ = ["backend_config", "build_backend", "build_runtime", "run"]


def backend_config(robot: RobotConfig, backend_type: str | None = None) -> BackendConfig:
    """The robot file's backend settings, or the defaults of another backend by name."""
    if backend_type is None or backend_type == robot.backend.type:
        return robot.backend
    from subsume.plugins import BACKENDS

    cls: type[BackendConfig] = BACKENDS.resolve(backend_type)
    return cls.model_validate({"type": backend_type})


def build_backend(
    robot: RobotConfig,
    *,
    backend: str | None = None,
    seed: int = 0,
    robot_file: str | Path | None = None,
    options: Mapping[str, Any] | None = None,
) -> Backend:
    """The backend for one run: the file's (or ``backend`` by name), built with ``options``
    (``arena``, ``port``, ``baud``, ...: what the command line would pass)."""
    context = RunContext(
        seed=seed,
        robot_file=None if robot_file is None else Path(robot_file),
        options=dict(options or {}),
    )
    return backend_config(robot, backend).create(robot, context)


def build_runtime(
    robot: RobotConfig,
    *,
    backend: str | Backend | None = None,
    seed: int = 0,
    robot_file: str | Path | None = None,
    options: Mapping[str, Any] | None = None,
    trace: TraceWriter | None = None,
    on_iteration: Callable[[Runtime, MotorState], None] | None = None,
) -> Runtime:
    """A :class:`~subsume.runtime.Runtime` ready to run ``robot`` on its backend."""
    from subsume.runtime import Runtime

    if not isinstance(backend, Backend):
        backend = build_backend(
            robot, backend=backend, seed=seed, robot_file=robot_file, options=options
        )
    header: dict[str, Any] = {}
    arena_file = getattr(backend, "arena_file", None)
    if arena_file is not None:
        header["arena_file"] = arena_file
    port = getattr(backend, "port", None)
    if isinstance(port, str):
        header["port"] = port
    if robot_file is not None:
        header["robot_file"] = str(robot_file)  # for 'subsume whatif' to run it again
    return Runtime(robot, backend, seed=seed, trace=trace, header=header, on_iteration=on_iteration)


def run(
    robot: str | Path | RobotConfig,
    *,
    seed: int = 0,
    duration_s: float | None = 300.0,
    backend: str | Backend | None = None,
    trace: str | Path | None = None,
    realtime: bool = False,
    on_iteration: Callable[[Runtime, MotorState], None] | None = None,
    **options: Any,
) -> RunResult:
    """Run a robot file (or a loaded config) and return what it did.

    Simulated runs go in virtual time (``realtime=True`` paces them to the clock); other
    backends run on an ordinary event loop. ``options`` are the backend's (``arena=``,
    ``port=``, ``baud=``).
    """
    from subsume.config.files import load_robot
    from subsume.trace import TraceWriter
    from subsume.vtime import VirtualTimeLoop

    robot_file: Path | None = None
    if not isinstance(robot, RobotConfig):
        robot_file = Path(robot)
        robot = load_robot(robot_file)
    writer = TraceWriter(trace) if trace is not None else None
    try:
        runtime = build_runtime(
            robot,
            backend=backend,
            seed=seed,
            robot_file=robot_file,
            options=options,
            trace=writer,
            on_iteration=on_iteration,
        )
    except BaseException:
        if writer is not None:
            writer.discard()  # the run never started: leave the trace's path as it was
        raise
    if runtime.backend.virtual_time:
        loop: asyncio.AbstractEventLoop = VirtualTimeLoop(pace=1.0 if realtime else None)
    else:
        loop = asyncio.new_event_loop()
    try:
        return loop.run_until_complete(runtime.run(duration_s))
    finally:
        loop.close()
