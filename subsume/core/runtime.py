"""The run of one robot: the control iteration, and what it starts and stops around it.

Each control iteration: pick what drives from the current proposals, apply duty rules,
send the powers, publish the ``motor`` signal, then tell the observers. The motors are
stopped on every way out of :meth:`Runtime.run`: normal end, exception, cancellation.
Build a run with :class:`subsume.Session`, the one way in; this is the engine it drives.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from subsume.core.arbiter import Arbiter, PriorityArbiter
from subsume.core.backend import Backend, BackendEvent, SteppedBackend
from subsume.core.behaviour import Behaviour
from subsume.core.clock import clock_of
from subsume.core.loop import ControlLoop, Iterate
from subsume.core.mission import Mission
from subsume.core.motor import Drive, MotorControl, MotorState
from subsume.core.observer import Callback, Counters, Observer, hooks
from subsume.core.result import MAX_DURATION_S, RunResult
from subsume.core.signals import Signal, SignalBus
from subsume.core.stack import build_stack
from subsume.core.supervisor import Heartbeat, Supervisor
from subsume.core.watchdog import default_hang_after_s
from subsume.core.wires import WiredArbiter
from subsume.errors import UsageError
from subsume.schema.robot import RobotConfig

__all__ = ["Runtime", "make_bus"]

log = logging.getLogger("subsume")


def make_bus(config: RobotConfig) -> SignalBus:
    """A bus with one signal per declared sensor, plus the ``motor`` actuator signal."""
    bus = SignalBus()
    for name, cfg in config.sensors.items():
        bus.add(
            Signal(
                name,
                cfg.initial_value(),
                period_s=1.0 / cfg.rate_hz,
                stale_after_periods=cfg.stale_after_periods,
            )
        )
    bus.add(
        Signal(
            "motor",
            MotorState(0, 0.0, 0.0, "stop", None, False, False),
            period_s=1.0 / config.motor.rate_hz,
        )
    )
    return bus


def _never() -> bool:
    return False


class Runtime:
    """Runs one robot on one backend for a duration, or until stopped.

    ``trace`` (a :class:`~subsume.core.trace.TraceWriter`), ``mission`` and ``on_iteration``
    become observers, placed before ``observers``: the trace, then the mission, then
    ``observers``, then ``on_iteration``.
    """

    def __init__(
        self,
        config: RobotConfig,
        backend: Backend,
        *,
        seed: int = 0,
        trace: Any = None,
        header: dict[str, Any] | None = None,
        on_iteration: Callable[[Runtime, MotorState], None] | None = None,
        hang_after_s: float | None = None,
        mission: Mission | None = None,
        watch: Path | None = None,
        observers: Sequence[Observer] = (),
    ) -> None:
        self.config = config
        self.backend = backend
        self.stepped = backend if isinstance(backend, SteppedBackend) else None
        if mission is None and self.stepped is not None:
            mission = self.stepped.mission()
        #: What scores this run (the arena's mission in simulation), or None.
        self.mission = mission
        self.seed = seed
        self.trace = trace
        #: Extra header fields (``robot_file``, ``arena_file``...), for the trace.
        self.header: dict[str, Any] = dict(header or {})
        #: The duration asked of :meth:`run` (None: until stopped), for the header.
        self.duration_s: float | None = None
        self.on_iteration = on_iteration
        self.observers = list(observers)
        self.bus = make_bus(config)
        backend.attach(self.bus)
        self.behaviours = build_stack(config, self.bus, seed)
        self.counters = Counters([b.name for b in self.behaviours])
        # Set when the run starts, from every observer's overridden methods.
        self._event_hooks: tuple[Callable[[BackendEvent], None], ...] = (self.counters.event,)
        self._iteration_hooks: tuple[Callable[[float, MotorState], None], ...] = ()
        self._on_change = config.motor.trigger == "on_change"
        self.arbiter: Arbiter
        self._arbitrate()
        self._control_loop: ControlLoop | None = None
        #: The robot file followed for hot reload (``--watch``), and a reload not yet applied.
        self.watch = watch
        #: The sha256 of the file's bytes as this run's config was read: the watcher's start.
        self.watch_digest: str | None = None
        self._staged: RobotConfig | None = None
        # Reloads to apply at given times of the run's clock (schedule_reload), soonest first.
        self._timed_reloads: deque[tuple[float, RobotConfig]] = deque()
        self.motor = MotorControl(config.motor, on_bad_powers=self._bad_powers)
        self._stop = asyncio.Event()
        self._stop_reason = "duration"
        self._loop: asyncio.AbstractEventLoop | None = None
        for b in self.behaviours:
            b._emit = self._behaviour_event
        if hang_after_s is None:
            hang_after_s = default_hang_after_s(
                config.motor.rate_hz,
                config.motor.late_after_periods,
                virtual=backend.virtual_time,
            )
        self.supervisor = Supervisor(
            hang_after_s,
            emit=self._behaviour_event,
            leave=lambda b: self.arbiter.remove(b),
            stop_run=self.request_stop,
        )
        #: Fails a behaviour that holds the loop without awaiting (see subsume.core.watchdog).
        self.watchdog = self.supervisor.watchdog

    # What observers read (see subsume.core.observer.RunView).

    @property
    def wins(self) -> dict[str, int]:
        """Control iterations each behaviour won (``none``: nobody proposed)."""
        return self.counters.wins

    @property
    def events(self) -> list[BackendEvent]:
        """The run's first events (see :data:`~subsume.core.result.MAX_KEPT_EVENTS`)."""
        return self.counters.events

    @property
    def event_counts(self) -> dict[str, int]:
        """Every event kind and how often it happened."""
        return self.counters.event_counts

    @property
    def recent_events(self) -> deque[BackendEvent]:
        """The latest events, for live views."""
        return self.counters.recent_events

    def time(self) -> float:
        """The run's clock, seconds (0.0 before it started)."""
        return self._loop.time() if self._loop is not None else 0.0

    def request_stop(self, reason: str = "stopped") -> None:
        """End the run at the next opportunity (e.g. on SIGINT); motors stop as usual."""
        self._stop_reason = reason
        self._stop.set()

    def record_event(self, event: BackendEvent) -> None:
        """Add an event to the run: every observer hears of it, in order."""
        for hook in self._event_hooks:
            hook(event)

    def _behaviour_event(self, kind: str, data: dict[str, Any]) -> None:
        self.record_event(BackendEvent(self.time(), kind, data))

    def _arbitrate(self) -> None:
        """The arbiter for ``self.config`` over ``self.behaviours``.

        Only a robot file with wires or commitment gets the wired arbiter: every other robot
        runs the plain priority pick, exactly as before they existed.
        """
        wired = not self.config.strict_priority
        self.arbiter = (
            WiredArbiter(self.behaviours, self.config)
            if wired
            else PriorityArbiter(self.behaviours)
        )
        hook = self._proposal_changed if wired or self._on_change else None
        for b in self.behaviours:
            b._changed = hook

    def _proposal_changed(self, b: Behaviour) -> None:
        self.arbiter.changed(b, self.time())
        if self._control_loop is not None:
            self._control_loop.changed()

    # Hot reload (the algorithm is subsume.core.reload's; these are the run's side of it).

    def follow(self, robot_file: Path) -> None:
        """Reload ``robot_file`` whenever it changes (``--watch``); call before :meth:`run`."""
        from subsume.core.reload import file_digest

        self.watch = Path(robot_file)
        self.watch_digest = file_digest(self.watch.read_bytes())

    def request_reload(self, config: RobotConfig) -> None:
        """Stage a validated ``config``; the next control iteration applies it first
        (see :func:`subsume.core.reload.apply_reload`)."""
        self._staged = config

    def schedule_reload(self, at_s: float, config: RobotConfig) -> None:
        """Apply ``config`` at the first control iteration at or after ``at_s`` (the run's
        clock), as a staged reload is applied; call before :meth:`run`, in time order.
        Raises ValueError for a config a running robot cannot take."""
        from subsume.core.reload import reload_problems

        problems = reload_problems(self.config, config)
        if problems:
            raise ValueError(problems[0][1])
        if self._timed_reloads and at_s < self._timed_reloads[-1][0]:
            raise ValueError("reloads must be scheduled in time order")
        self._timed_reloads.append((at_s, config))

    def record_reload_failure(self, file_sha256: str | None, error: str) -> None:
        """A reload rejected (invalid file, or a change that needs a restart); no sha256 when
        the path is no longer a regular file of a robot file's size."""
        self._behaviour_event("reload_failed", {"file_sha256": file_sha256, "error": error})

    def adopt(self, b: Behaviour) -> None:
        """A layer a reload added: its events are the run's, its wins counted."""
        b._emit = self._behaviour_event
        self.counters.wins.setdefault(b.name, 0)

    def install(self, config: RobotConfig, stack: list[Behaviour]) -> None:
        """Take ``config`` and ``stack`` as the run's own: arbitration is rebuilt at once,
        motor control where the duty rules changed (its iteration count goes on)."""
        if config.motor.duty != self.config.motor.duty:
            motor = MotorControl(config.motor, on_bad_powers=self._bad_powers)
            motor.iteration = self.motor.iteration  # the count goes on; the duty streak restarts
            self.motor = motor
        self.config = config
        self.behaviours = stack
        self._arbitrate()

    def _reloading(self) -> Iterate:
        """The control iteration, applying a staged reload (and those due by their time)
        at its start."""
        from subsume.core.reload import apply_reload

        inner = self._iteration_step()
        timed = self._timed_reloads

        def step(now: float) -> bool:
            nonlocal inner
            # Times are sums of float periods: an iteration a hair early is the one asked for.
            while timed and now >= timed[0][0] - 1e-9:
                apply_reload(self, timed.popleft()[1], now)
                inner = self._iteration_step()
            staged = self._staged
            if staged is not None:
                self._staged = None
                apply_reload(self, staged, now)
                inner = self._iteration_step()  # it holds the arbiter and motor control
            return inner(now)

        return step

    # The control loop.

    def _iteration_step(self) -> Iterate:
        """One control iteration at time ``now``; returns True when the run should end."""
        pick = self.arbiter.pick
        command = self.motor.command
        set_motors = self.backend.set_motors
        publish = self.bus["motor"].publish
        drain = self.backend.drain_events
        record = self.record_event
        iteration_hooks = self._iteration_hooks
        stepped = self.stepped
        mission = self.mission
        world_done = stepped.finished if stepped is not None else _never
        mission_done = mission.finished if mission is not None and mission.can_finish else _never
        # Only the checks that can say yes (not the base classes' "never"): a call each.
        done_checks = tuple(
            f
            for f in (world_done, mission_done)
            if f is not _never
            and getattr(f, "__func__", None) not in (SteppedBackend.finished, Mission.finished)
        )

        def iterate(now: float) -> bool:
            state = command(pick(now), now)
            set_motors(state.left, state.right)
            publish(state, now)
            events = drain()
            if events:
                for ev in events:
                    record(ev)
            for hook in iteration_hooks:
                hook(now, state)
            for done in done_checks:
                if done():
                    self._stop_reason = "finished"
                    return True
            return False

        return iterate

    async def _control(self, t0: float, duration_s: float | None) -> None:
        period = 1.0 / self.config.motor.rate_hz
        last = math.inf if duration_s is None else round(duration_s / period)
        reloads = self.watch is not None or self._timed_reloads
        iterate = self._reloading() if reloads else self._iteration_step()
        assert self._control_loop is not None
        await self._control_loop.run(iterate, t0, last)

    def _late(self, k: int, now: float, late_s: float) -> None:
        self.record_event(BackendEvent(now, "late_iteration", {"iteration": k, "late_s": late_s}))

    def _next_deadline(self, now: float) -> float:
        return self.arbiter.next_deadline(now)  # a reload may add wires or take them away

    def _bad_powers(self, drive: Drive, powers: tuple[float, float]) -> None:
        # Powers set around propose(): never sent; the behaviour leaves arbitration.
        b = self.arbiter.source_of(drive)
        b.release()
        self.arbiter.remove(b)
        self.supervisor.failed(b, f"CommandError: powers {powers!r} are not two numbers in [-1, 1]")

    def _all_observers(self) -> list[Observer]:
        observers: list[Observer] = [self.counters]
        if self.trace is not None:
            from subsume.core.record import TraceRecorder  # the writer needs orjson

            observers.append(TraceRecorder(self.trace))
        if self.mission is not None:
            from subsume.core.mission import MissionObserver

            observers.append(MissionObserver(self.mission))
        observers.append(Heartbeat(self.watchdog))
        observers.extend(self.observers)
        if self.on_iteration is not None:
            observers.append(Callback(self.on_iteration))
        return observers

    async def run(self, duration_s: float | None = None) -> RunResult:
        """Run for ``duration_s`` seconds of the loop's clock (None: until stopped)."""
        if duration_s is not None and not 0 <= duration_s <= MAX_DURATION_S:
            if self.trace is not None:
                self.trace.discard()  # nothing ran: the trace's path stays as it was
            raise UsageError(
                f"a run's duration must be between 0 and {MAX_DURATION_S:g} s, not {duration_s}"
            )
        loop = asyncio.get_running_loop()
        self._loop = loop
        self.duration_s = duration_s
        clock = clock_of(loop)
        if self.backend.virtual_time:
            if not clock.virtual:
                raise RuntimeError(f"the {self.backend.kind} backend needs virtual time")
            clock.set_stepper(self.stepped)
        period = 1.0 / self.config.motor.rate_hz
        self._control_loop = ControlLoop(
            clock,
            period=period,
            late_s=period * self.config.motor.late_after_periods,
            on_late=self._late,
            on_change=self._on_change,
            deadline=self._next_deadline,
        )
        observers = self._all_observers()
        self._event_hooks = hooks(observers, "event")
        self._iteration_hooks = hooks(observers, "iteration")
        self.bus.bind(loop)
        wall0 = time.perf_counter()
        t0 = loop.time()
        supervisor = self.supervisor
        control: asyncio.Task[None] | None = None
        stopper: asyncio.Task[bool] | None = None
        began = False
        try:
            # Opened first: a serial handshake takes real time and tells the header the
            # firmware version; the episode's clock starts once the robot is there.
            await self.backend.open()
            for start in hooks(observers, "start"):
                start(self)
            # Only now: on the wall clock, anything slow after t0 (the header imports numpy
            # and pymunk, 0.5 s on a busy machine) made the first iterations late, and then
            # fire in a burst. In virtual time nothing above moves the clock.
            t0 = loop.time()
            supervisor.begin(loop)
            began = True
            for b in self.behaviours:
                supervisor.start(b)
            if self.watch is not None:
                from subsume.core.reload import watch_robot_file

                supervisor.spawn(watch_robot_file(self, self.watch), "watch")
            control = loop.create_task(self._control(t0, duration_s), name="control")
            stopper = loop.create_task(self._stop.wait(), name="stop")
            self.watchdog.start(loop)
            # Not a TaskGroup: the first of the two to end ends the run, and the other is
            # cancelled by _shutdown (a group would wait for both).
            await asyncio.wait({control, stopper}, return_when=asyncio.FIRST_COMPLETED)
            if control.done():
                control.result()  # re-raise a control failure
        except asyncio.CancelledError:
            self._stop_reason = "cancelled"
            raise
        except BaseException:
            self._stop_reason = "error"
            raise
        finally:
            self._shutdown(loop, control, stopper)
            try:
                if began:
                    await supervisor.finish()  # still watched: a behaviour may hang on cancel
            finally:
                for ev in self.backend.drain_events():
                    self.record_event(ev)
            try:
                await self.backend.close()
            finally:
                if clock.virtual:
                    clock.set_stepper(None)
                result = self._result(loop.time() - t0, time.perf_counter() - wall0)
                for end in hooks(observers, "end"):
                    end(result)
        return result

    def _shutdown(
        self,
        loop: asyncio.AbstractEventLoop,
        control: asyncio.Task[None] | None,
        stopper: asyncio.Task[bool] | None,
    ) -> None:
        for t in (control, stopper):
            if t is not None and not t.done():
                t.cancel()
        try:
            self.backend.stop_motors()
        except Exception:  # stopping must never hide the original error
            log.exception("stopping the motors failed")
        state = MotorState(self.motor.iteration, 0.0, 0.0, "stop", None, False, False)
        self.bus["motor"].publish(state, loop.time())

    def _result(self, sim_s: float, wall_s: float) -> RunResult:
        failures = {b.name: b.failure or "" for b in self.behaviours if b.failure}
        counters = self.counters
        return RunResult(
            seed=self.seed,
            sim_time_s=sim_s,
            wall_time_s=wall_s,
            iterations=self.motor.iteration,
            wins=dict(counters.wins),
            events=list(counters.events),
            event_counts=dict(counters.event_counts),
            first_event_s=dict(counters.first_event_s),
            failures=failures,
            stopped_by=self._stop_reason,
            backend=self.backend.summary(),
            metrics=self.mission.metrics() if self.mission is not None else {},
            metric_kinds={k: m.kind for k, m in self.mission.METRICS.items()}
            if self.mission is not None
            else {},
        )
