"""A session: the one way to run a robot.

It builds the run from a robot file (or a loaded config), an arena, a backend by name and
its options, a seed and a duration, with the observers you give it; the command line,
``batch``, ``whatif``, the backend conformance suite and :func:`subsume.run` all go
through it. Run it in your own event loop, or let it make one::

    async with Session("robots/robot4.yaml", seed=1, duration_s=60) as s:
        result = await s.run()

    result = Session("robots/robot4.yaml", seed=1, duration_s=60).run_sync()

``run_sync`` makes the loop the backend needs: virtual time for a simulation (paced to the
wall clock with ``realtime=True``), the ordinary loop for hardware.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import signal
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.core.backend import Backend
from subsume.core.clock import new_loop
from subsume.core.observer import Observer
from subsume.core.result import RunResult
from subsume.core.runtime import Runtime
from subsume.schema.backend import BackendConfig, RunContext
from subsume.schema.robot import RobotConfig

if TYPE_CHECKING:
    from subsume.core.mission import Mission
    from subsume.core.motor import MotorState
    from subsume.core.trace import TraceWriter

__all__ = ["Session", "backend_config", "build_backend"]


def backend_config(robot: RobotConfig, backend_type: str | None = None) -> BackendConfig:
    """The robot file's backend settings; for another backend by name, its settings in the
    file's ``backends:`` list, or that backend's defaults."""
    if backend_type is None or backend_type == robot.backend.type:
        return robot.backend
    for other in robot.backends:
        if other.type == backend_type:
            return other
    from subsume.schema.plugins import BACKENDS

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


class Session:
    """One run of one robot, built at once (a config or backend error is raised here).

    ``robot``: a robot file or a loaded :class:`~subsume.schema.robot.RobotConfig` (then
    ``robot_file`` may name the file it came from, for the trace's header). ``backend``: a
    backend type by name (default: the file's), or a built :class:`Backend`. ``arena`` and
    ``options`` go to the backend (``port``, ``baud``...). ``duration_s``: seconds of the
    run's clock, None or ``inf`` to run until stopped. ``trace``: a path or a
    :class:`~subsume.core.trace.TraceWriter`. ``observers`` watch the run after the trace and
    the mission (see :class:`~subsume.core.observer.Observer`); ``on_iteration(run,
    state)`` is called after them. ``watch``: reload the robot file as it changes.
    ``reloads``: ``(time, config)`` pairs in time order, each applied at the first control
    iteration at or after its time by the same hand-over as ``watch``'s (a run that was
    reloaded, run again; a what-if's edit taken over from the middle of a run).
    """

    def __init__(
        self,
        robot: str | Path | RobotConfig,
        *,
        arena: str | Path | None = None,
        backend: str | Backend | None = None,
        options: Mapping[str, Any] | None = None,
        seed: int = 0,
        duration_s: float | None = 300.0,
        trace: str | Path | TraceWriter | None = None,
        observers: Sequence[Observer] = (),
        on_iteration: Callable[[Any, MotorState], None] | None = None,
        realtime: bool = False,
        robot_file: str | Path | None = None,
        header: Mapping[str, Any] | None = None,
        watch: bool = False,
        hang_after_s: float | None = None,
        mission: Mission | None = None,
        reloads: Sequence[tuple[float, RobotConfig]] = (),
    ) -> None:
        writer = _writer(trace)
        try:
            if not isinstance(robot, RobotConfig):
                from subsume.core.files import load_robot

                robot_file = Path(robot)
                robot = load_robot(robot_file)
            opts = dict(options or {})
            if arena is not None:
                opts["arena"] = arena
            if not isinstance(backend, Backend):
                backend = build_backend(
                    robot, backend=backend, seed=seed, robot_file=robot_file, options=opts
                )
            extra: dict[str, Any] = {}
            arena_file = getattr(backend, "arena_file", None)
            if arena_file is not None:
                extra["arena_file"] = arena_file
            port = getattr(backend, "port", None)
            if isinstance(port, str):
                extra["port"] = port
            if robot_file is not None:
                extra["robot_file"] = str(robot_file)  # for 'subsume whatif' to run it again
            extra.update(header or {})
            self.runtime = Runtime(
                robot,
                backend,
                seed=seed,
                trace=writer,
                header=extra,
                on_iteration=on_iteration,
                hang_after_s=hang_after_s,
                mission=mission,
                observers=[*observers, *backend.observers()],
            )
            for at_s, later in reloads:
                self.runtime.schedule_reload(at_s, later)
            if watch:
                if robot_file is None:
                    raise ValueError("watch=True needs the robot file (robot_file=...)")
                self.runtime.follow(Path(robot_file))
        except BaseException:
            if writer is not None:
                writer.discard()  # the run never started: leave the trace's path as it was
            raise
        self.duration_s = None if duration_s is None or math.isinf(duration_s) else duration_s
        self.realtime = realtime
        self.result: RunResult | None = None

    @property
    def config(self) -> RobotConfig:
        """The robot's configuration (the latest, after a hot reload)."""
        return self.runtime.config

    @property
    def backend(self) -> Backend:
        return self.runtime.backend

    def time(self) -> float:
        """The run's clock, seconds (virtual time in simulation; 0.0 before it started)."""
        return self.runtime.time()

    def keep_alive(self) -> None:
        """Tell the watchdog the run is alive while it makes no control iteration on
        purpose (a dashboard's pause holds it inside one); any thread may call it."""
        self.runtime.watchdog.beats += 1

    def request_stop(self, reason: str = "stopped") -> None:
        """End the run at the next opportunity; the motors stop as on every way out."""
        self.runtime.request_stop(reason)

    async def run(self) -> RunResult:
        """Run the robot in the running loop (see :meth:`run_sync` for one of its own)."""
        self.result = await self.runtime.run(self.duration_s)
        return self.result

    def run_sync(self, *, handle_signals: bool = False) -> RunResult:
        """Run on a loop of its own: virtual time for a simulation, the ordinary loop else.

        ``handle_signals``: every signal that ends a process by default (SIGHUP, SIGINT,
        SIGQUIT, SIGTERM) stops the run instead (the motors stop, the trace gets its end).
        """
        pace = 1.0 if self.realtime else None
        loop = self.backend.new_loop() or new_loop(virtual=self.backend.virtual_time, pace=pace)
        if handle_signals:
            asyncio.set_event_loop(loop)
            for sig in (signal.SIGHUP, signal.SIGINT, signal.SIGQUIT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    loop.add_signal_handler(sig, self.request_stop, sig.name.lower())
        main = loop.create_task(self.run(), name="run")
        try:
            return loop.run_until_complete(main)
        except BaseException:
            # Something escaped the loop (a KeyboardInterrupt outside any behaviour, say)
            # while the run was suspended: let it wind up, so the motors stop and the trace
            # gets its end, before the error goes on.
            if not main.done():
                main.cancel()
                with contextlib.suppress(BaseException):
                    loop.run_until_complete(main)
            raise
        finally:
            if handle_signals:
                asyncio.set_event_loop(None)
            loop.close()

    async def aclose(self) -> None:
        """Let go of a session that never ran: its trace's path stays as it was."""
        trace = self.runtime.trace
        if self.result is None and trace is not None and not trace.published:
            trace.discard()

    async def __aenter__(self) -> Session:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()


def _writer(trace: str | Path | TraceWriter | None) -> TraceWriter | None:
    if trace is None or not isinstance(trace, str | Path):
        return trace
    from subsume.core.trace import TraceWriter  # here: it needs orjson

    return TraceWriter(trace)
