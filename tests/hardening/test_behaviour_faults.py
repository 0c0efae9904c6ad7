"""A faulty behaviour fails alone: logged by name, marked in the trace, the rest go on.

Raising, hanging without an await, and proposing malformed commands are each tried against
a healthy low layer that always proposes ``forward``. Hangs are CPU loops on the wall clock
(``perf_counter``), bounded so that a broken watchdog fails the test instead of hanging it.
"""

from __future__ import annotations

import asyncio
import logging
import math
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import pytest
import yaml
from conftest import MOVES, make_config

from subsume.backends.fake import FakeBackend
from subsume.core.behaviour import Behaviour, BehaviourState
from subsume.core.motor import MotorState
from subsume.core.registry import register
from subsume.core.result import RunResult
from subsume.core.runtime import Runtime
from subsume.core.session import Session
from subsume.core.trace import TraceWriter, read_trace
from subsume.core.vtime import VirtualTimeLoop, run_virtual
from subsume.core.watchdog import BehaviourHang, Watchdog
from subsume.schema.base import StrictModel
from subsume.schema.robot import RobotConfig

#: A hang that the watchdog fails to stop ends by itself after this long (wall clock).
HANG_BOUND_S = 20.0


def _spin_until(deadline: float) -> None:
    """Hold the CPU (and the event loop) until ``deadline`` on the wall clock."""
    while time.perf_counter() < deadline:
        pass


class FaultParams(StrictModel):
    #: Virtual (or real) seconds after the start at which the fault happens.
    at_s: float = 1.0
    #: For hangs: hang inside setup() instead of run().
    in_setup: bool = False
    #: For malformed proposals: a key of MALFORMED.
    case: str = "unknown_move"
    #: For blocks: how long to hold the loop, wall-clock seconds.
    block_s: float = 0.3
    #: For hangs: how many BehaviourHang exceptions to swallow before giving in.
    swallow: int = 0


class _Fault(Behaviour):
    Params = FaultParams

    @property
    def p(self) -> FaultParams:
        return self.params  # type: ignore[return-value]

    async def idle(self) -> None:
        while True:
            await asyncio.sleep(0.1)


@register("t_fault_setup_raises")
class SetupRaises(_Fault):
    def setup(self) -> None:
        raise RuntimeError("broken in setup")

    async def run(self) -> None:
        self.propose("spin_left")
        await self.idle()


@register("t_fault_raises_at_start")
class RaisesAtStart(_Fault):
    async def run(self) -> None:
        self.propose("spin_left")
        raise ValueError("broken at start")


@register("t_fault_raises_later")
class RaisesLater(_Fault):
    async def run(self) -> None:
        self.propose("spin_left")
        await asyncio.sleep(self.p.at_s)
        raise KeyError("broken later")


@register("t_fault_hangs")
class Hangs(_Fault):
    """Proposes a spin, then holds the loop in a CPU loop that never awaits."""

    def setup(self) -> None:
        self.interrupted_after_s: list[float] = []
        if self.p.in_setup:
            self._hang()

    def _hang(self) -> None:
        start = time.perf_counter()
        swallowed = 0
        while True:
            try:
                _spin_until(start + HANG_BOUND_S)
                return
            except BehaviourHang:
                self.interrupted_after_s.append(time.perf_counter() - start)
                if swallowed >= self.p.swallow:
                    raise
                swallowed += 1

    async def run(self) -> None:
        self.propose("spin_left")
        await asyncio.sleep(self.p.at_s)
        self._hang()
        await self.idle()


@register("t_fault_spins")
class Spins(_Fault):
    """Proposes again and again with ``await asyncio.sleep(0)`` between: it awaits, but
    only what is ready at once (bounded on the wall clock, like the hangs)."""

    async def run(self) -> None:
        await asyncio.sleep(self.p.at_s)
        deadline = time.perf_counter() + HANG_BOUND_S
        while time.perf_counter() < deadline:
            self.propose("spin_left")
            await asyncio.sleep(0)
        await self.idle()


@register("t_fault_blocks")
class BlocksOnce(_Fault):
    """Holds the loop once for ``block_s`` (a behaviour bug: a blocking call), then idles."""

    async def run(self) -> None:
        await asyncio.sleep(self.p.at_s)
        _spin_until(time.perf_counter() + self.p.block_s)
        await self.idle()


#: Malformed commands, by case name: none of them may ever reach the motors.
MALFORMED: dict[str, Any] = {
    "unknown_move": "moonwalk",
    "not_a_move": "full speed ahead",
    "empty_move": "",
    "nan_powers": (math.nan, 0.5),
    "infinite_powers": (math.inf, -math.inf),
    "out_of_range": (2, 0),
    "negative_out_of_range": (0.5, -1.5),
    "a_list": [0.5, 0.5],
    "three_powers": (0.5, 0.5, 0.5),
    "one_power": (0.5,),
    "strings_as_powers": ("0.5", "0.5"),
    "bools_as_powers": (True, False),
    "none": None,
    "a_number": 0.5,
    "a_dict": {"left": 0.5, "right": 0.5},
    "bytes": b"forward",
}


@register("t_fault_malformed")
class ProposesMalformed(_Fault):
    async def run(self) -> None:
        self.propose("spin_left")
        await asyncio.sleep(self.p.at_s)
        self.propose(MALFORMED[self.p.case])
        await self.idle()


class RealTimeFake(FakeBackend):
    """The fake backend on an ordinary loop and the wall clock."""

    virtual_time: ClassVar[bool] = False


def layer(name: str, type_name: str, priority: int, **params: Any) -> dict[str, Any]:
    return {"name": name, "type": type_name, "priority": priority, "params": params}


LOW = layer("low", "t_scripted", 10, script=[(0.0, "forward")])


def stack(*faulty: dict[str, Any], late_after_periods: float | None = None) -> RobotConfig:
    cfg = make_config([LOW, *faulty])
    if late_after_periods is None:
        return cfg
    motor = cfg.motor.model_copy(update={"late_after_periods": late_after_periods})
    return cfg.model_copy(update={"motor": motor})


def powers_at(backend: FakeBackend, t: float) -> tuple[float, float]:
    sent = [(lt, left, right) for lt, left, right in backend.motor_log if lt <= t + 1e-9]
    return (sent[-1][1], sent[-1][2])


def assert_never_out_of_range(backend: FakeBackend) -> None:
    assert backend.motor_log
    for _, left, right in backend.motor_log:
        assert math.isfinite(left) and math.isfinite(right) and -1 <= left <= 1 and -1 <= right <= 1


def run_traced(
    cfg: RobotConfig, duration: float, tmp_path: Path, **kwargs: Any
) -> tuple[RunResult, FakeBackend, Runtime, list[dict[str, Any]]]:
    backend = FakeBackend()
    session = Session(
        cfg, backend=backend, trace=tmp_path / "run.jsonl", duration_s=duration, **kwargs
    )
    runtime = session.runtime
    result = run_virtual(session.run())
    _, records = read_trace(tmp_path / "run.jsonl")
    assert records[-1]["type"] == "end"
    return result, backend, runtime, records


def run_real_time(cfg: RobotConfig, duration: float) -> tuple[RunResult, FakeBackend]:
    backend = RealTimeFake()
    result = asyncio.run(Session(cfg, backend=backend, duration_s=duration).run())
    return result, backend


def failed_in_trace(records: list[dict[str, Any]]) -> dict[str, str]:
    return {
        r["behaviour"]: r["error"]
        for r in records
        if r["type"] == "event" and r["kind"] == "behaviour_failed"
    }


def behaviour(runtime: Runtime, name: str) -> Behaviour:
    return next(b for b in runtime.behaviours if b.name == name)


def assert_failed_alone(
    name: str,
    result: RunResult,
    backend: FakeBackend,
    runtime: Runtime,
    records: list[dict[str, Any]],
    caplog: pytest.LogCaptureFixture,
    *,
    after_s: float,
) -> str:
    """``name`` failed, and says so in the log and the trace; ``low`` drove on; powers sane."""
    bad = behaviour(runtime, name)
    assert bad.state is BehaviourState.FAILED
    assert bad not in runtime.arbiter.layers
    assert set(result.failures) == {name}
    assert failed_in_trace(records) == result.failures
    assert records[-1]["failures"] == result.failures
    logged = [r.getMessage() for r in caplog.records if r.levelno == logging.ERROR]
    # The one-line error first; then where in the behaviour's code it was raised.
    assert any(m.startswith(f"behaviour '{name}' failed: {result.failures[name]}") for m in logged)
    assert behaviour(runtime, "low").state is BehaviourState.RUNNING
    assert powers_at(backend, after_s) == MOVES["forward"]
    assert result.stopped_by == "duration"
    assert_never_out_of_range(backend)
    return result.failures[name]


@pytest.fixture(autouse=True)
def _errors_logged(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="subsume")


# Raising ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("type_name", "message"),
    [
        ("t_fault_setup_raises", "RuntimeError: broken in setup"),
        ("t_fault_raises_at_start", "ValueError: broken at start"),
        ("t_fault_raises_later", "KeyError: 'broken later'"),
    ],
)
def test_a_behaviour_that_raises_fails_alone_and_is_named_in_the_log_and_the_trace(
    type_name: str, message: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", type_name, 20, at_s=1.0))
    result, backend, runtime, records = run_traced(cfg, 3.0, tmp_path)
    error = assert_failed_alone("bad", result, backend, runtime, records, caplog, after_s=2.0)
    assert error == message
    assert result.iterations == 60


def test_a_behaviour_that_raises_later_was_in_control_until_then(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", "t_fault_raises_later", 20, at_s=1.0))
    _, backend, _, records = run_traced(cfg, 3.0, tmp_path)
    assert powers_at(backend, 0.95) == MOVES["spin_left"]
    [failed] = [r for r in records if r["type"] == "event"]
    assert failed["t"] == pytest.approx(1.0)


# Hanging ------------------------------------------------------------------------------------


@pytest.mark.timeout(30)
def test_a_behaviour_that_hangs_is_failed_by_the_watchdog_after_one_wall_second(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", "t_fault_hangs", 20, at_s=1.0))
    result, backend, runtime, records = run_traced(cfg, 3.0, tmp_path)
    error = assert_failed_alone("bad", result, backend, runtime, records, caplog, after_s=2.0)
    assert error == "BehaviourHang: hung: no await for 1 s"
    [interrupted] = behaviour(runtime, "bad").interrupted_after_s  # type: ignore[attr-defined]
    assert interrupted >= 1.0 and interrupted < 3.0
    # Virtual time stood still while the loop was held: the hang is at the instant it began.
    assert [r["t"] for r in records if r["type"] == "event"] == [pytest.approx(1.0)]
    assert result.iterations == 60
    assert result.wins["low"] == 41  # the iteration at 1.0 runs after the failure


@pytest.mark.timeout(30)
def test_a_behaviour_that_awaits_only_sleep_0_is_failed_for_stopping_virtual_time(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", "t_fault_spins", 20, at_s=1.0))
    result, backend, runtime, records = run_traced(cfg, 3.0, tmp_path, hang_after_s=0.3)
    error = assert_failed_alone("bad", result, backend, runtime, records, caplog, after_s=2.0)
    # Not "no await": it awaited all along, but never let the clock move.
    assert error == (
        "BehaviourHang: never let virtual time advance for 0.3 s: each await was ready at"
        " once (asyncio.sleep(0) in a loop?); await a reading or asyncio.sleep(period) instead"
    )
    [failed] = [r for r in records if r["type"] == "event"]  # no watchdog warning besides
    assert failed["t"] == pytest.approx(1.0)
    assert failed["where"].endswith(": await asyncio.sleep(0)")  # the line it kept awaiting


@pytest.mark.timeout(30)
def test_a_behaviour_that_awaits_only_sleep_0_runs_on_the_wall_clock() -> None:
    # Real time passes while it spins, so control iterations go on and nothing fails.
    cfg = stack(layer("bad", "t_fault_spins", 20, at_s=0.1))
    result, backend = run_real_time(cfg, 1.0)
    assert result.failures == {}
    assert result.iterations >= 5  # about 20, fewer on a loaded machine
    assert MOVES["spin_left"] in [(left, right) for _, left, right in backend.motor_log]


@pytest.mark.timeout(30)
def test_a_behaviour_that_hangs_in_setup_is_failed_too(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", "t_fault_hangs", 20, in_setup=True))
    result, backend, runtime, records = run_traced(cfg, 2.0, tmp_path, hang_after_s=0.2)
    error = assert_failed_alone("bad", result, backend, runtime, records, caplog, after_s=1.0)
    assert error == "BehaviourHang: hung: no await for 0.2 s"
    assert result.wins["low"] == result.iterations


@pytest.mark.timeout(30)
def test_a_behaviour_that_swallows_the_hang_is_interrupted_again(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", "t_fault_hangs", 20, at_s=0.5, swallow=1))
    result, backend, runtime, records = run_traced(cfg, 2.0, tmp_path, hang_after_s=0.2)
    assert_failed_alone("bad", result, backend, runtime, records, caplog, after_s=1.0)
    first, second = behaviour(runtime, "bad").interrupted_after_s  # type: ignore[attr-defined]
    assert 0.2 <= first < second < HANG_BOUND_S / 2


@pytest.mark.timeout(30)
def test_a_loop_held_outside_any_behaviour_is_only_reported(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("walk", "t_scripted", 20, script=[(0.0, "spin_left")]))
    blocked = []

    def slow_hook(rt: Runtime, state: object) -> None:
        if rt.motor.iteration == 10:
            blocked.append(time.perf_counter())
            _spin_until(time.perf_counter() + 0.5)

    result, backend, _, records = run_traced(
        cfg, 2.0, tmp_path, hang_after_s=0.2, on_iteration=slow_hook
    )
    assert blocked
    assert result.failures == {}
    warnings = [r for r in records if r["type"] == "event" and r["kind"] == "watchdog"]
    assert warnings
    assert all(w["task"] is None and w["stalled_s"] >= 0.2 for w in warnings)
    assert any("watchdog: the event loop was held" in r.getMessage() for r in caplog.records)
    assert result.iterations == 40
    assert_never_out_of_range(backend)


@pytest.mark.timeout(30)
def test_a_hang_in_real_time_is_failed_and_the_late_iteration_reported(
    caplog: pytest.LogCaptureFixture,
) -> None:
    cfg = stack(layer("bad", "t_fault_hangs", 20, at_s=0.2))
    wall = time.perf_counter()
    result, backend = run_real_time(cfg, 1.5)
    assert time.perf_counter() - wall < 5.0
    assert set(result.failures) == {"bad"}
    # Real time: the default is a few control periods (10 at 20 Hz: 0.5 s).
    assert result.failures["bad"] == "BehaviourHang: hung: no await for 0.5 s"
    assert result.count("behaviour_failed") == 1
    late = [e.data["late_s"] for e in result.events if e.kind == "late_iteration"]
    assert late and max(late) >= 0.4
    assert powers_at(backend, math.inf) == (0.0, 0.0)  # the final stop
    assert MOVES["forward"] in [(left, right) for _, left, right in backend.motor_log[-10:]]
    assert_never_out_of_range(backend)


@pytest.mark.timeout(30)
def test_a_behaviour_that_blocks_in_real_time_gives_late_iterations_not_a_failure() -> None:
    cfg = stack(layer("slow", "t_fault_blocks", 20, at_s=0.2, block_s=0.3), late_after_periods=2)
    result, backend = run_real_time(cfg, 1.0)
    assert result.failures == {}
    late = [e for e in result.events if e.kind == "late_iteration"]
    assert late
    assert max(e.data["late_s"] for e in late) >= 0.2
    assert result.count("watchdog") == 0
    assert_never_out_of_range(backend)


# Malformed commands -------------------------------------------------------------------------


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_proposal_fails_the_behaviour_and_never_reaches_the_motors(
    case: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", "t_fault_malformed", 20, at_s=1.0, case=case))
    result, backend, runtime, records = run_traced(cfg, 2.0, tmp_path)
    error = assert_failed_alone("bad", result, backend, runtime, records, caplog, after_s=1.5)
    assert error.startswith("CommandError: behaviour 'bad' proposed")
    assert powers_at(backend, 0.95) == MOVES["spin_left"]
    sent = {(left, right) for _, left, right in backend.motor_log}
    assert sent <= {MOVES["spin_left"], MOVES["forward"], (0.0, 0.0)}


# The watchdog itself ------------------------------------------------------------------------


def test_the_previous_sigusr1_handler_is_back_after_a_run() -> None:
    def mine(signum: int, frame: object) -> None:
        pass

    before = signal.signal(signal.SIGUSR1, mine)
    try:
        cfg = stack()
        armed = []
        session = Session(
            cfg,
            backend=FakeBackend(),
            duration_s=1.0,
            on_iteration=lambda rt, s: armed.append(rt.watchdog.armed),
        )
        runtime = session.runtime
        run_virtual(session.run())
        assert armed and all(armed)
        assert not runtime.watchdog.armed
        assert signal.getsignal(signal.SIGUSR1) is mine
    finally:
        signal.signal(signal.SIGUSR1, before)


def _in_a_thread(work: Callable[[], object]) -> object:
    outcome: list[object] = []

    def run() -> None:
        try:
            outcome.append(work())
        except BaseException as exc:  # reported to the test
            outcome.append(exc)

    thread = threading.Thread(target=run)
    thread.start()
    thread.join(timeout=HANG_BOUND_S + 10)
    assert outcome, "the thread did not finish"
    return outcome[0]


def test_off_the_main_thread_the_watchdog_leaves_sigusr1_alone() -> None:
    def work() -> object:
        loop = VirtualTimeLoop()
        try:
            dog = Watchdog()
            started = dog.start(loop)
            dog.stop()
        finally:
            loop.close()
        session = Session(stack(), backend=FakeBackend(), duration_s=1.0)
        return started, run_virtual(session.run()).iterations

    before = signal.getsignal(signal.SIGUSR1)
    assert _in_a_thread(work) == (True, 20)
    assert signal.getsignal(signal.SIGUSR1) is before


@pytest.mark.timeout(60)
def test_a_behaviour_that_hangs_off_the_main_thread_is_failed_too() -> None:
    # As in a Dask worker, which runs each episode on a thread of its own.
    cfg = stack(layer("bad", "t_fault_hangs", 20, at_s=1.0))

    def work() -> object:
        session = Session(cfg, backend=FakeBackend(), duration_s=3.0)
        return run_virtual(session.run()), session.runtime

    result, runtime = _in_a_thread(work)  # type: ignore[misc]
    assert result.failures == {"bad": "BehaviourHang: hung: no await for 1 s"}
    assert result.iterations == 60
    [interrupted] = behaviour(runtime, "bad").interrupted_after_s  # type: ignore[attr-defined]
    assert interrupted >= 1.0 and interrupted < HANG_BOUND_S


def test_off_the_main_thread_a_thread_held_outside_any_behaviour_is_not_interrupted() -> None:
    # The watchdog fires at a loop held outside any behaviour's task: nothing is sent, and
    # nothing lands in the code that runs after stop().
    stalls: list[object] = []

    def work() -> object:
        loop = VirtualTimeLoop()
        try:
            dog = Watchdog(hang_after_s=0.05, on_stall=lambda *a: stalls.append(a))
            assert dog.start(loop)
            deadline = time.perf_counter() + 0.3
            while time.perf_counter() < deadline:  # held, but not by a behaviour
                pass
            dog.stop()
            after = 0
            for _ in range(100_000):  # bytecodes after stop: a stray exception would land
                after += 1
            return after
        finally:
            loop.close()

    assert _in_a_thread(work) == 100_000


# Base exceptions ----------------------------------------------------------------------------


class _Custom(BaseException):
    """A BaseException of a behaviour's own."""


#: What a behaviour may raise that is not an Exception, by case name.
BASE_EXCEPTIONS: dict[str, Callable[[], BaseException]] = {
    "sys_exit": lambda: SystemExit(),
    "sys_exit_0": lambda: SystemExit(0),
    "generator_exit": GeneratorExit,
    "custom": lambda: _Custom("mine"),
    "cancelled_by_itself": asyncio.CancelledError,
}


@register("t_fault_base_exception")
class RaisesBase(_Fault):
    async def run(self) -> None:
        self.propose("spin_left")
        await asyncio.sleep(self.p.at_s)
        raise BASE_EXCEPTIONS[self.p.case]()


@register("t_fault_base_exception_in_setup")
class RaisesBaseInSetup(_Fault):
    def setup(self) -> None:
        raise SystemExit(3)

    async def run(self) -> None:
        self.propose("spin_left")
        await self.idle()


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("sys_exit", "SystemExit"),
        ("sys_exit_0", "SystemExit: 0"),
        ("generator_exit", "GeneratorExit"),
        ("custom", "_Custom: mine"),
        ("cancelled_by_itself", "CancelledError (raised by the behaviour, not a stop)"),
    ],
)
def test_a_base_exception_out_of_a_behaviour_fails_it_alone_and_the_run_ends_whole(
    case: str, message: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", "t_fault_base_exception", 20, at_s=1.0, case=case))
    result, backend, runtime, records = run_traced(cfg, 3.0, tmp_path)
    error = assert_failed_alone("bad", result, backend, runtime, records, caplog, after_s=2.0)
    assert error == message
    assert result.iterations == 60
    assert backend.last_motors == (0.0, 0.0)
    assert backend.closed


def test_sys_exit_in_setup_fails_the_behaviour_too(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", "t_fault_base_exception_in_setup", 20))
    result, backend, runtime, records = run_traced(cfg, 1.0, tmp_path)
    error = assert_failed_alone("bad", result, backend, runtime, records, caplog, after_s=0.5)
    assert error == "SystemExit: 3"


@register("t_fault_keyboard_interrupt")
class RaisesKeyboardInterrupt(_Fault):
    async def run(self) -> None:
        self.propose("spin_left")
        await asyncio.sleep(self.p.at_s)
        raise KeyboardInterrupt


def test_a_keyboard_interrupt_in_a_behaviour_is_a_stop_request(tmp_path: Path) -> None:
    cfg = stack(layer("bad", "t_fault_keyboard_interrupt", 20, at_s=1.0))
    result, backend, _, records = run_traced(cfg, 10.0, tmp_path)
    assert result.stopped_by == "interrupted"
    assert result.failures == {}
    assert result.sim_time_s == pytest.approx(1.0, abs=0.06)
    assert records[-1]["stopped_by"] == "interrupted"
    assert backend.last_motors == (0.0, 0.0)
    assert backend.closed


# Ignoring cancellation -----------------------------------------------------------------------


@register("t_fault_ignores_cancel")
class IgnoresCancel(_Fault):
    """Drives, and swallows every CancelledError: waiting for it to end would be forever."""

    async def run(self) -> None:
        self.propose("spin_left")
        pause_s = 0.1
        while True:
            try:
                await asyncio.sleep(pause_s)
            except asyncio.CancelledError:
                self.propose("spin_right")  # after the stop: must never reach the motors
                if self.p.case == "busy":
                    pause_s = 0.0  # from now on the loop is never idle: virtual time stands


@pytest.mark.timeout(60)
@pytest.mark.parametrize("case", ["sleeps", "busy"])
def test_a_behaviour_that_ignores_cancellation_is_abandoned_and_the_run_ends(
    case: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("deaf", "t_fault_ignores_cancel", 20, case=case))
    t0 = time.perf_counter()
    result, backend, runtime, records = run_traced(cfg, 2.0, tmp_path)
    assert time.perf_counter() - t0 < 20.0  # before: never
    assert result.stopped_by == "duration"
    assert result.iterations == 40
    error = "ignored cancellation: still running 0.5 s later"
    assert result.failures == {"deaf": error}
    assert failed_in_trace(records) == {"deaf": error}
    assert records[-1]["type"] == "end"
    assert behaviour(runtime, "deaf").state is BehaviourState.FAILED
    assert backend.motor_log[-1][1:] == (0.0, 0.0)
    assert backend.last_motors == (0.0, 0.0)
    assert backend.closed
    assert f"behaviour 'deaf' failed: {error}" in caplog.messages


@pytest.mark.timeout(60)
def test_a_behaviour_that_ignores_cancellation_does_not_hang_a_real_time_run() -> None:
    cfg = stack(layer("deaf", "t_fault_ignores_cancel", 20))
    backend = RealTimeFake()
    session = Session(cfg, backend=backend, duration_s=0.3)
    loop = asyncio.new_event_loop()
    try:
        result = loop.run_until_complete(session.run())
    finally:
        loop.close()
    assert result.failures == {"deaf": "ignored cancellation: still running 0.5 s later"}
    assert backend.last_motors == (0.0, 0.0)


@register("t_fault_sets_powers")
class SetsPowers(_Fault):
    """Goes around propose(): sets its powers (and its proposal) to NaN by hand."""

    async def run(self) -> None:
        self.propose("spin_left")
        await asyncio.sleep(self.p.at_s)
        self._powers = (math.nan, 0.5)
        self.proposal = (math.nan, 0.5)
        await self.idle()


def test_powers_set_by_hand_never_reach_the_motors_or_break_the_trace(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("bad", "t_fault_sets_powers", 20, at_s=1.0))
    result, backend, runtime, records = run_traced(cfg, 3.0, tmp_path)
    error = assert_failed_alone("bad", result, backend, runtime, records, caplog, after_s=2.0)
    assert error == "CommandError: powers (nan, 0.5) are not two numbers in [-1, 1]"
    # read_trace (in run_traced) refuses NaN: the whole trace is valid JSON.
    assert all(r["motor"] != [None, 0.5] for r in records if r["type"] == "it")


def test_powers_set_by_hand_still_fail_the_behaviour_after_a_reload_of_the_duty_rules(
    tmp_path: Path,
) -> None:
    # A reload that changes the duty rules rebuilds motor control: it must still report
    # (and fail) a behaviour whose powers are not two numbers in [-1, 1].
    data = stack(layer("bad", "t_fault_sets_powers", 20, at_s=2.0)).model_dump(mode="json")
    path = tmp_path / "bot.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    edited = {**data, "motor": {**data["motor"], "duty": [{"behaviour": "bad", "off_every": 5}]}}

    def edit(rt: Runtime, state: MotorState) -> None:
        if state.iteration == 10:  # 0.5 s: reloaded by 1.5 s, before the bad powers at 2 s
            path.write_text(yaml.safe_dump(edited, sort_keys=False))

    backend = FakeBackend()
    session = Session(path, backend=backend, on_iteration=edit, watch=True, duration_s=3.0)
    runtime = session.runtime
    result = run_virtual(session.run())
    assert [e.kind for e in runtime.events].count("reload") == 1
    assert runtime.config.motor.duty[0].off_every == 5
    assert result.failures == {
        "bad": "CommandError: powers (nan, 0.5) are not two numbers in [-1, 1]"
    }
    assert all(math.isfinite(left) and math.isfinite(right) for _, left, right in backend.motor_log)
    assert powers_at(backend, 2.5) == MOVES["forward"]  # the layer below drives on


def test_the_trace_writes_a_non_finite_number_as_null(tmp_path: Path) -> None:
    writer = TraceWriter(tmp_path / "t.jsonl")
    writer.write({"type": "it", "t": 0.0, "proposals": {"b": [math.nan, math.inf]}})
    writer.close()
    assert (tmp_path / "t.jsonl").read_text() == (
        '{"proposals":{"b":[null,null]},"t":0.0,"type":"it"}\n'
    )


# Tasks a behaviour starts --------------------------------------------------------------------


@register("t_fault_starts_children")
class StartsChildren(_Fault):
    """Starts a helper task (which starts one of its own) and keeps no handle on them."""

    async def run(self) -> None:
        self.propose("spin_left")
        self.children_cancelled = 0

        async def helper(depth: int) -> None:
            if depth:
                asyncio.get_running_loop().create_task(helper(depth - 1))
            try:
                while True:
                    await asyncio.sleep(0.1)
            except asyncio.CancelledError:
                self.children_cancelled += 1
                raise

        self.helper = asyncio.ensure_future(helper(1))  # the runtime holds no handle on it
        await self.idle()


def test_tasks_a_behaviour_starts_end_with_it(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = stack(layer("parent", "t_fault_starts_children", 20))
    backend = FakeBackend()
    session = Session(cfg, backend=backend, duration_s=2.0)
    runtime = session.runtime
    caplog.set_level(logging.ERROR, logger="asyncio")
    loop = VirtualTimeLoop()
    try:
        result = loop.run_until_complete(session.run())
        left = [t for t in asyncio.all_tasks(loop) if not t.done()]
    finally:
        loop.close()
    assert result.failures == {}
    assert left == []  # before: two helpers still pending ("Task was destroyed but ...")
    assert behaviour(runtime, "parent").children_cancelled == 2  # type: ignore[attr-defined]
    assert loop.get_task_factory() is None
