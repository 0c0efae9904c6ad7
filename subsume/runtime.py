"""The runtime: builds everything from a robot file and runs the control loop.

Each control iteration: pick the winner from the current proposals, apply duty rules,
send the powers, publish the ``motor`` signal, record the iteration. The motors are
stopped on every way out of :meth:`Runtime.run`: normal end, exception, cancellation.
"""

from __future__ import annotations

import asyncio
import importlib.metadata
import logging
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from subsume import __version__
from subsume.arbiter import PriorityArbiter
from subsume.backends.base import Backend, BackendEvent, SteppedBackend
from subsume.behaviour import Behaviour, BehaviourState
from subsume.clock import clock_of
from subsume.config.robot import RobotConfig
from subsume.core.loop import ControlLoop
from subsume.errors import UsageError
from subsume.failures import FailureReport, describe_failure
from subsume.missions.base import Mission
from subsume.motor import MotorControl, MotorState
from subsume.signals import Signal, SignalBus
from subsume.stack import build_stack
from subsume.trace import (
    TRACE_FORMAT,
    HeaderRecord,
    TraceWriter,
    WiredIterationRecord,
    config_digest,
)
from subsume.vtime import CANCEL_GRACE_S, abandon, wait_bounded
from subsume.watchdog import (
    BEHAVIOUR_TASK_PREFIX,
    BehaviourHang,
    Watchdog,
    default_hang_after_s,
)
from subsume.wiring import WiredArbiter

__all__ = ["MAX_DURATION_S", "RunResult", "Runtime", "make_bus"]

log = logging.getLogger("subsume")

#: The longest run, seconds (about 32 years): beyond it an iteration count no longer fits
#: a float's exact integers at any sane control rate.
MAX_DURATION_S = 1e9
#: Events a run keeps in memory in full (the trace records every one).
MAX_KEPT_EVENTS = 5000
#: The latest events kept for live views.
RECENT_EVENTS = 32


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


@dataclass
class RunResult:
    """What a run did, for summaries, ``--json`` output and tests."""

    seed: int
    sim_time_s: float
    wall_time_s: float
    iterations: int
    wins: dict[str, int]
    events: list[BackendEvent]
    failures: dict[str, str]
    stopped_by: str
    backend: dict[str, Any] = field(default_factory=dict)
    #: What the mission scored (see :mod:`subsume.missions`), by metric name.
    metrics: dict[str, Any] = field(default_factory=dict)
    #: The mission's metric descriptions (name -> kind), for summaries.
    metric_kinds: dict[str, str] = field(default_factory=dict)
    #: Every event kind and how often it happened; ``events`` keeps only the first
    #: :data:`MAX_KEPT_EVENTS` (the trace has them all), so a long run's memory stays flat.
    event_counts: dict[str, int] = field(default_factory=dict)
    first_event_s: dict[str, float] = field(default_factory=dict)
    trace: str | None = None
    trace_sha256: str | None = None

    @property
    def control_share(self) -> dict[str, float]:
        """Fraction of control iterations each behaviour won (``none``: nobody proposed)."""
        n = max(self.iterations, 1)
        return {name: count / n for name, count in self.wins.items()}

    def count(self, kind: str) -> int:
        """How many events of ``kind`` the run had (all of them, not only those kept)."""
        return self.event_counts.get(kind, 0)

    def first(self, kind: str) -> float | None:
        """When the first event of ``kind`` happened, or None."""
        return self.first_event_s.get(kind)

    def to_json(self) -> dict[str, Any]:
        """The result as one JSON object.

        ``metrics`` holds the mission's figures; each is also a top-level key (unless the name
        is one of the keys below), so scripts written before ``metrics`` existed, which read
        the figures at the top level, keep working (docs/configuration.md, missions).
        """
        out: dict[str, Any] = {
            "seed": self.seed,
            "sim_time_s": round(self.sim_time_s, 6),
            "wall_time_s": round(self.wall_time_s, 6),
            "iterations": self.iterations,
            "metrics": dict(self.metrics),
            "control_share": {k: round(v, 6) for k, v in self.control_share.items()},
            "failures": self.failures,
            "stopped_by": self.stopped_by,
            "trace": self.trace,
            "trace_sha256": self.trace_sha256,
        }
        for source in (self.metrics, self.backend):
            out.update({k: v for k, v in source.items() if k not in out})
        return out


#: No task factory was replaced (the run ended before it began).
_UNSET: Any = object()


def _describe(exc: BaseException) -> str:
    """``Type: message`` (``Type`` alone when there is no message, as for ``sys.exit()``)."""
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _version_of(distribution: str) -> str:
    # From the installed metadata: importing numpy or pymunk here would cost the header
    # (written as the run's clock starts) a tenth of a second.
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _never() -> bool:
    return False


def _pose_scorer(
    stepped: SteppedBackend | None, mission: Mission | None
) -> Callable[[float], Sequence[BackendEvent]] | None:
    """The per-iteration call of a mission that scores where the robot went (simulation only):
    the mission's own fast path on the backend's live pose where both have one."""
    if stepped is None or mission is None or not mission.needs_pose:
        return None
    live = stepped.live_pose()
    if live is not None:
        fast = mission.pose_scorer(live)
        if fast is not None:
            return fast
    pose_of = stepped.pose
    on_iteration = mission.on_iteration

    def score(now: float) -> list[BackendEvent]:
        pose = pose_of()
        return [] if pose is None else on_iteration(now, pose)

    return score


class Runtime:
    """Runs one robot on one backend for a duration, or until stopped.

    >>> from subsume.backends.fake import FakeBackend
    >>> from subsume.vtime import run_virtual
    >>> rt = Runtime(config, FakeBackend(), seed=1)  # doctest: +SKIP
    >>> result = run_virtual(rt.run(10.0))  # doctest: +SKIP
    """

    def __init__(
        self,
        config: RobotConfig,
        backend: Backend,
        *,
        seed: int = 0,
        trace: TraceWriter | None = None,
        header: dict[str, Any] | None = None,
        on_iteration: Callable[[Runtime, MotorState], None] | None = None,
        hang_after_s: float | None = None,
        mission: Mission | None = None,
        watch: Path | None = None,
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
        self._header_extra = header or {}
        #: The duration asked of :meth:`run` (None: until stopped), for the header.
        self._duration_s: float | None = None
        self.on_iteration = on_iteration
        self.bus = make_bus(config)
        backend.attach(self.bus)
        self.behaviours = build_stack(config, self.bus, seed)
        self.arbiter: PriorityArbiter | WiredArbiter
        self._wired: WiredArbiter | None = None
        self._on_change = config.motor.trigger == "on_change"
        self._arbitrate()
        self._control_loop: ControlLoop | None = None
        #: The robot file followed for hot reload (``--watch``), and a reload not yet applied.
        self.watch = watch
        #: The sha256 of the file's bytes as this run's config was read: the watcher's start.
        self.watch_digest: str | None = None
        self._staged: RobotConfig | None = None
        self._tasks: dict[str, asyncio.Task[None]] = {}
        self._all_tasks: list[asyncio.Task[None]] = []
        self.motor = MotorControl(config.motor, on_bad_powers=self._bad_powers)
        #: The first MAX_KEPT_EVENTS events, the latest few, and a count of every kind.
        self.events: list[BackendEvent] = []
        self.recent_events: deque[BackendEvent] = deque(maxlen=RECENT_EVENTS)
        self.event_counts: dict[str, int] = {}
        self.first_event_s: dict[str, float] = {}
        self.wins: dict[str, int] = {b.name: 0 for b in self.behaviours}
        self.wins["none"] = 0
        self._header_written = False
        #: The sensor signals an ``it`` record shows, looked up on the first traced iteration.
        self._traced_signals: list[tuple[str, Signal[Any]]] | None = None
        self._stop = asyncio.Event()
        #: The behaviours' tasks and every task they started (see _task_factory).
        self._descendants: set[asyncio.Task[Any]] = set()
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
        #: Fails a behaviour that holds the loop without awaiting (see subsume.watchdog).
        self.watchdog = Watchdog(hang_after_s, on_stall=self._stalled, on_busy=self._busy)
        #: Behaviour tasks the watchdog found keeping virtual time still, cancelled to fail.
        self._busy_hangs: dict[asyncio.Task[Any], BehaviourHang] = {}

    def request_stop(self, reason: str = "stopped") -> None:
        """End the run at the next opportunity (e.g. on SIGINT); motors stop as usual."""
        self._stop_reason = reason
        self._stop.set()

    def _now(self) -> float:
        return self._loop.time() if self._loop is not None else 0.0

    def _behaviour_event(self, kind: str, data: dict[str, Any]) -> None:
        self._record_event(BackendEvent(self._now(), kind, data))

    def _arbitrate(self) -> None:
        """The arbiter for ``self.config`` over ``self.behaviours``.

        Only a robot file with wires or commitment gets the wired arbiter: every other robot
        runs the plain priority pick, exactly as before they existed.
        """
        if self.config.strict_priority:
            self.arbiter, self._wired = PriorityArbiter(self.behaviours), None
        else:
            self.arbiter = self._wired = WiredArbiter(self.behaviours, self.config, self._now)
        hook = self._proposal_changed if self._wired is not None or self._on_change else None
        for b in self.behaviours:
            b._changed = hook

    def follow(self, robot_file: Path) -> None:
        """Reload ``robot_file`` whenever it changes (``--watch``); call before :meth:`run`."""
        from subsume.reload import file_digest

        self.watch = Path(robot_file)
        self.watch_digest = file_digest(self.watch.read_bytes())

    def request_reload(self, config: RobotConfig) -> None:
        """Stage a validated ``config``; the next control iteration applies it first.

        Layers whose params changed restart their task with the new params (the same
        object, its RNG going on); added layers start, removed ones stop. The arbitration
        is rebuilt at once, so the motors never see a half-applied stack. The ``reload``
        trace event carries the new config's ``config_sha256``, as the header has the first.
        """
        self._staged = config

    def record_reload_failure(self, file_sha256: str, error: str) -> None:
        """A reload rejected (invalid file, or a change that needs a restart)."""
        self._behaviour_event("reload_failed", {"file_sha256": file_sha256, "error": error})

    def _reloading(self) -> Callable[[float], bool]:
        """The control iteration, applying a staged reload at its start."""
        inner = self._iteration_step()

        def step(now: float) -> bool:
            nonlocal inner
            if self._staged is not None:
                self._apply_reload(now)
                inner = self._iteration_step()  # it holds the arbiter and motor control
            return inner(now)

        return step

    def _apply_reload(self, now: float) -> None:
        assert self._staged is not None and self._loop is not None
        config = self._staged
        self._staged = None
        old = {b.name: b for b in self.behaviours}
        before = {bc.name: bc for bc in self.config.behaviours if bc.enabled}
        built: dict[str, Behaviour] | None = None  # instances for the layers that are new
        stack: list[Behaviour] = []
        added: list[str] = []
        restarted: list[str] = []
        for bc in config.behaviours:
            if not bc.enabled:
                continue
            b, prev = old.get(bc.name), before.get(bc.name)
            if (
                b is not None
                and prev is not None
                and (prev.type, prev.inputs)
                == (
                    bc.type,
                    bc.inputs,
                )
            ):
                b.priority = bc.priority
                if prev.params != bc.params:
                    # Its old command stands until the old task ends and the new one
                    # proposes, both in this instant: the next iteration sees new params.
                    self._stop_layer(b, release=False)
                    b.params = type(b).Params.model_validate(bc.params)
                    self._start_layer(b)
                    restarted.append(b.name)
                stack.append(b)
                continue
            if b is not None:  # another type or other inputs: a new layer of the same name
                self._stop_layer(b)
                del old[bc.name]
            if built is None:
                built = {n.name: n for n in build_stack(config, self.bus, self.seed)}
            b = built[bc.name]
            b._emit = self._behaviour_event
            self._start_layer(b)
            self.wins.setdefault(b.name, 0)
            stack.append(b)
            added.append(b.name)
        kept = {b.name for b in stack}
        removed = [name for name in old if name not in kept]
        for name in removed:
            self._stop_layer(old[name])
        if config.motor.duty != self.config.motor.duty:
            motor = MotorControl(config.motor, on_bad_powers=self._bad_powers)
            motor.iteration = self.motor.iteration  # the count goes on; the duty streak restarts
            self.motor = motor
        self.config = config
        self.behaviours = stack
        self._arbitrate()
        self._record_event(
            BackendEvent(
                now,
                "reload",
                {
                    "config_sha256": config_digest(config.model_dump(mode="json")),
                    "added": added,
                    "removed": removed,
                    "restarted": restarted,
                },
            )
        )

    def _start_layer(self, b: Behaviour) -> None:
        assert self._loop is not None
        previous = self._tasks.get(b.name)
        task = self._loop.create_task(
            self._supervise_after(previous, b), name=f"{BEHAVIOUR_TASK_PREFIX}{b.name}"
        )
        self._tasks[b.name] = task
        self._all_tasks.append(task)

    def _stop_layer(self, b: Behaviour, *, release: bool = True) -> None:
        task = self._tasks.get(b.name)
        if task is not None:
            task.cancel()
        if release:
            b.release()  # silent from this boundary on, not from whenever its task ends

    async def _supervise_after(self, previous: asyncio.Task[None] | None, b: Behaviour) -> None:
        # A restarted layer runs again once its old task has torn down: never two at once.
        if previous is not None:
            await asyncio.gather(previous, return_exceptions=True)
        await self._supervise(b)

    def _proposal_changed(self, b: Behaviour) -> None:
        if self._wired is not None:
            self._wired.changed(b)
        if self._control_loop is not None:
            self._control_loop.changed()

    def _next_deadline(self, now: float) -> float:
        wired = self._wired  # a reload may add wires or take them away
        return math.inf if wired is None else wired.next_deadline(now)

    def _busy(self, task: asyncio.Task[Any], hang: BehaviourHang) -> None:
        # The behaviour awaits, so it can be stopped at its await: cancel it there, and
        # _supervise fails it with ``hang`` (a cancellation of the run still ends it).
        if task not in self._busy_hangs:
            self._busy_hangs[task] = hang
            task.cancel()

    def _stalled(self, task: str | None, stalled_s: float) -> None:
        log.warning(
            "watchdog: the event loop was held for %.2f s by %s, not by a behaviour",
            stalled_s,
            task or "a callback",
        )
        now = self._now()
        self._record_event(BackendEvent(now, "watchdog", {"task": task, "stalled_s": stalled_s}))

    def _record_event(self, event: BackendEvent) -> None:
        kind = event.kind
        count = self.event_counts.get(kind, 0)
        if count == 0:
            self.first_event_s[kind] = event.time_s
        self.event_counts[kind] = count + 1
        if len(self.events) < MAX_KEPT_EVENTS:
            self.events.append(event)
        self.recent_events.append(event)
        if self.mission is not None:
            self.mission.on_event(event)
        if self.trace is not None:
            self.trace.write({**event.data, "type": "event", "t": event.time_s, "kind": event.kind})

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
        self._duration_s = duration_s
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
        self.bus.bind(loop)
        wall0 = time.perf_counter()
        t0 = loop.time()
        tasks: list[asyncio.Task[None]] = []
        previous_factory: Any = _UNSET
        control: asyncio.Task[None] | None = None
        stopper: asyncio.Task[bool] | None = None
        try:
            # Opened first: a serial handshake takes real time and tells the header the
            # firmware version; the episode's clock starts once the robot is there.
            await self.backend.open()
            self._write_header()
            if self.trace is not None:
                self.trace.publish()  # recording has started: the trace takes its path now
            # Only now: on the wall clock, anything slow after t0 (the header imports numpy
            # and pymunk, 0.5 s on a busy machine) made the first iterations late, and then
            # fire in a burst. In virtual time nothing above moves the clock.
            t0 = loop.time()
            previous_factory = loop.get_task_factory()
            loop.set_task_factory(self._task_factory(previous_factory))
            for b in self.behaviours:
                name = f"{BEHAVIOUR_TASK_PREFIX}{b.name}"
                tasks.append(loop.create_task(self._supervise(b), name=name))
                self._descendants.add(tasks[-1])
                self._tasks[b.name] = tasks[-1]
            self._all_tasks = tasks  # a reload adds the tasks of the layers it starts
            if self.watch is not None:
                from subsume.reload import watch_robot_file

                tasks.append(loop.create_task(watch_robot_file(self, self.watch), name="watch"))
            control = loop.create_task(self._control(t0, duration_s), name="control")
            stopper = loop.create_task(self._stop.wait(), name="stop")
            self.watchdog.start(loop)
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
                await self._finish(tasks)  # still watched: a behaviour may hang on cancel
            finally:
                self.watchdog.stop()
                if previous_factory is not _UNSET:
                    loop.set_task_factory(previous_factory)
            try:
                await self.backend.close()
            finally:
                if clock.virtual:
                    clock.set_stepper(None)
                result = self._result(loop.time() - t0, time.perf_counter() - wall0)
                self._write_end(result)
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

    def _task_factory(self, previous: Any) -> Any:
        """A task factory that notes every task a behaviour's task starts (and theirs), so
        that none outlives the run: they are cancelled with the behaviours at the end."""
        descendants = self._descendants

        def factory(loop: asyncio.AbstractEventLoop, coro: Any, **kwargs: Any) -> Any:
            if previous is None:
                task = asyncio.Task(coro, loop=loop, **kwargs)
            else:
                task = previous(loop, coro, **kwargs)
            # A behaviour's own task (those a hot reload starts too), or one it started.
            name = kwargs.get("name")
            root = isinstance(name, str) and name.startswith(BEHAVIOUR_TASK_PREFIX)
            if root or asyncio.current_task(loop) in descendants:
                descendants.add(task)
                task.add_done_callback(descendants.discard)
            return task

        return factory

    async def _finish(self, tasks: list[asyncio.Task[None]]) -> None:
        children = [t for t in self._descendants if t not in tasks and not t.done()]
        for t in (*tasks, *children):
            t.cancel()
        pending = await wait_bounded([*tasks, *children], CANCEL_GRACE_S)
        for child in children:
            if child in pending:
                abandon(child)  # a task a behaviour started that ignores cancellation too
        self._descendants.clear()
        by_task = {name: b for b in self.behaviours for name in (BEHAVIOUR_TASK_PREFIX + b.name,)}
        for task in tasks:
            if task in pending:
                # It caught CancelledError and went on: waiting for it would hang the run
                # (and the host) forever. The motors are already stopped; let it go.
                abandon(task)
                b = by_task.get(task.get_name())
                if b is not None:
                    b.release()
                    self._failed(
                        b, f"ignored cancellation: still running {CANCEL_GRACE_S:g} s later"
                    )
        for ev in self.backend.drain_events():
            self._record_event(ev)

    async def _supervise(self, b: Behaviour) -> None:
        b.state = BehaviourState.RUNNING
        try:
            b.setup()
            await b.run()
            b.state = BehaviourState.DONE
            # A run() that returns ends the layer for good: say so, in the trace too.
            self._behaviour_event("done", {"behaviour": b.name})
        except asyncio.CancelledError as exc:
            task = asyncio.current_task()
            hang = None if task is None else self._busy_hangs.pop(task, None)
            if task is not None and hang is not None and task.uncancel() == 0:
                # Cancelled by the watchdog at its await: fail it there, as if it raised.
                report = describe_failure(hang.with_traceback(exc.__traceback__), type(b))
                self._failed(b, _describe(hang), report)
                return
            if task is None or task.cancelling():
                raise  # the runtime is ending the run
            self._failed(b, f"{_describe(exc)} (raised by the behaviour, not a stop)")
        except KeyboardInterrupt:
            # Ctrl-C landed inside this behaviour's code: a stop request, like SIGINT.
            b.state = BehaviourState.DONE
            self.request_stop("interrupted")
        except BaseException as exc:  # SystemExit and GeneratorExit too: the host goes on
            if b.state is not BehaviourState.RUNNING:
                raise  # abandoned by _finish, and now closed: it failed already
            self._failed(b, _describe(exc), describe_failure(exc, type(b)))
        finally:
            b.release()
            if b.state is not BehaviourState.RUNNING:
                self.arbiter.remove(b)
            try:
                b.teardown()
            except BaseException as exc:
                log.error("behaviour '%s' teardown failed: %s", b.name, _describe(exc))

    def _bad_powers(self, b: Behaviour, powers: tuple[float, float]) -> None:
        # Powers set around propose(): never sent; the behaviour leaves arbitration.
        b.release()
        self.arbiter.remove(b)
        self._failed(b, f"CommandError: powers {powers!r} are not two numbers in [-1, 1]")

    def _failed(self, b: Behaviour, failure: str, report: FailureReport | None = None) -> None:
        """Mark ``b`` failed: logged, recorded as a ``behaviour_failed`` event.

        With a ``report``, the log shows where in the behaviour's code (the whole traceback
        with ``-v``) and the event holds both.
        """
        b.state = BehaviourState.FAILED
        b.failure = failure
        data: dict[str, Any] = {"behaviour": b.name, "error": b.failure}
        shown = failure
        if report is not None:
            data.update(where=report.where, traceback=report.traceback)
            shown = report.message(verbose=log.isEnabledFor(logging.DEBUG))
        log.error("behaviour '%s' failed: %s", b.name, shown)
        self._behaviour_event("behaviour_failed", data)

    async def _control(self, t0: float, duration_s: float | None) -> None:
        period = 1.0 / self.config.motor.rate_hz
        last = math.inf if duration_s is None else round(duration_s / period)
        iterate = self._iteration_step() if self.watch is None else self._reloading()
        assert self._control_loop is not None
        await self._control_loop.run(iterate, t0, last)

    def _late(self, k: int, now: float, late_s: float) -> None:
        self._record_event(BackendEvent(now, "late_iteration", {"iteration": k, "late_s": late_s}))

    def _iteration_step(self) -> Callable[[float], bool]:
        """One control iteration at time ``now``; returns True when the run should end."""
        winner_of = self.arbiter.winner
        command = self.motor.command
        set_motors = self.backend.set_motors
        publish = self.bus["motor"].publish
        wins = self.wins
        drain = self.backend.drain_events
        record = self._record_event
        watchdog = self.watchdog
        stepped = self.stepped
        mission = self.mission
        world_done = stepped.finished if stepped is not None else _never
        mission_done = mission.finished if mission is not None and mission.can_finish else _never
        score_pose = _pose_scorer(stepped, mission)
        # Only the checks that can say yes (not the base classes' "never"): a call each.
        done_checks = tuple(
            f
            for f in (world_done, mission_done)
            if f is not _never
            and getattr(f, "__func__", None) not in (SteppedBackend.finished, Mission.finished)
        )

        def iterate(now: float) -> bool:
            watchdog.beats += 1
            state = command(winner_of(), now)
            set_motors(state.left, state.right)
            publish(state, now)
            wins[state.winner or "none"] += 1
            events = drain()
            if events:
                for ev in events:
                    record(ev)
            if self.trace is not None:
                self._trace_iteration(now, state)
            if score_pose is not None:
                for ev in score_pose(now):
                    record(ev)
            if self.on_iteration is not None:
                self.on_iteration(self, state)
            for done in done_checks:
                if done():
                    self._stop_reason = "finished"
                    return True
            return False

        return iterate

    def _trace_iteration(self, now: float, state: MotorState) -> None:
        assert self.trace is not None
        if self._wired is not None:
            self._trace_wired_iteration(now, state)
            return
        signals = self._traced_signals
        if signals is None:
            bus = self.bus
            signals = self._traced_signals = [(n, bus[n]) for n in self.config.sensors if n in bus]
        self.trace.write_iteration(
            state.iteration,
            now,
            self.stepped.pose() if self.stepped is not None else None,
            signals,
            self.behaviours,
            state.winner,
            state.move,
            (state.left, state.right),
            state.gated,
        )

    def _trace_wired_iteration(self, now: float, state: MotorState) -> None:
        # The generic writer gives the same bytes for the common fields, plus the "arb"
        # note of wired arbitration (sorted first); a strict-priority run never comes here.
        assert self.trace is not None and self._wired is not None
        pose = self.stepped.pose() if self.stepped is not None else None
        record: WiredIterationRecord = {
            "type": "it",
            "k": state.iteration,
            "t": now,
            "pose": list(pose) if pose is not None else None,
            "sensors": {n: self.bus[n].value for n in self.config.sensors if n in self.bus},
            "proposals": {b.name: b.proposal for b in self.behaviours},
            "winner": state.winner,
            "move": state.move,
            "motor": [state.left, state.right],
            "gated": state.gated,
            "arb": self._wired.note,
        }
        self.trace.write(record)

    def _write_header(self) -> None:
        if self.trace is None or self._header_written:
            return
        self._header_written = True
        config = self.config.model_dump(mode="json")
        header: HeaderRecord = {
            "type": "header",
            "format": TRACE_FORMAT,
            "seed": self.seed,
            "robot": self.config.robot,
            "config": config,
            # Lets 'subsume whatif' tell whether the robot file still is what ran.
            "config_sha256": config_digest(config),
            "duration_s": self._duration_s,
            "behaviours": [
                {"name": b.name, "priority": b.priority, "type": type(b).__name__}
                for b in self.arbiter.layers
            ],
            "control_period_s": 1.0 / self.config.motor.rate_hz,
            "backend": self.backend.header(),
            "versions": {
                "subsume": __version__,
                **{name: _version_of(name) for name in ("pymunk", "numpy", "pydantic")},
            },
        }
        self.trace.write({**header, **self._header_extra}, exact=True)

    def _result(self, sim_s: float, wall_s: float) -> RunResult:
        failures = {b.name: b.failure or "" for b in self.behaviours if b.failure}
        return RunResult(
            seed=self.seed,
            sim_time_s=sim_s,
            wall_time_s=wall_s,
            iterations=self.motor.iteration,
            wins=dict(self.wins),
            events=list(self.events),
            event_counts=dict(self.event_counts),
            first_event_s=dict(self.first_event_s),
            failures=failures,
            stopped_by=self._stop_reason,
            backend=self.backend.summary(),
            metrics=self.mission.metrics() if self.mission is not None else {},
            metric_kinds={k: m.kind for k, m in self.mission.METRICS.items()}
            if self.mission is not None
            else {},
        )

    def _write_end(self, result: RunResult) -> None:
        if self.trace is None:
            return
        if not self._header_written:
            # The run never started (the backend did not open): a file already at the
            # trace's path, say a good trace of an earlier run, is left as it was.
            self.trace.discard()
            return
        summary = result.to_json()
        for volatile in ("wall_time_s", "trace", "trace_sha256"):
            summary.pop(volatile, None)
        self.trace.write({"type": "end", **summary})
        self.trace.close()
        result.trace = str(self.trace.path)
        result.trace_sha256 = self.trace.sha256()
