"""Running a robot from a script: :func:`run` is a one-line :class:`~subsume.Session`.

>>> result = run("robots/robot4.yaml", seed=1, duration_s=5.0)  # doctest: +SKIP
>>> result.metrics["reached_bulb"]  # doctest: +SKIP
False
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.core.backend import Backend
from subsume.core.session import Session, backend_config, build_backend
from subsume.schema.robot import RobotConfig

if TYPE_CHECKING:
    from subsume.core.motor import MotorState
    from subsume.core.result import RunResult
    from subsume.core.runtime import Runtime
    from subsume.core.trace import TraceWriter

__all__ = ["Session", "backend_config", "build_backend", "build_runtime", "run"]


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
    """The run engine of a :class:`~subsume.Session` (kept for scripts written before
    sessions: build a ``Session`` instead)."""
    return Session(
        robot,
        backend=backend,
        seed=seed,
        robot_file=robot_file,
        options=options,
        trace=trace,
        on_iteration=on_iteration,
    ).runtime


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
    session = Session(
        robot,
        seed=seed,
        duration_s=duration_s,
        backend=backend,
        trace=trace,
        realtime=realtime,
        on_iteration=on_iteration,
        options=options,
    )
    return session.run_sync()
