"""What a run checks before it starts, and when it counts an iteration as late."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import ClassVar

import pytest
from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.core.clock import new_loop
from subsume.core.mission import MetricValue, Mission
from subsume.core.motor import MotorState
from subsume.core.observer import Observer
from subsume.core.runtime import make_bus
from subsume.core.session import Session
from subsume.core.trace import TraceWriter
from subsume.core.vtime import run_virtual
from subsume.errors import UsageError

FORWARD = [{"name": "low", "type": "t_scripted", "priority": 10,
            "params": {"script": [(0.0, "forward")]}}]  # fmt: skip


def test_the_motor_signal_is_due_once_a_control_period_and_each_sensor_at_its_rate() -> None:
    bus = make_bus(make_config(FORWARD, rate_hz=40.0))
    assert bus["motor"].period_s == pytest.approx(1 / 40)
    assert bus["motor"].stale_after_s == pytest.approx(3 / 40)
    assert bus["light"].period_s == pytest.approx(1 / 20)  # the sensors' default rate


@pytest.mark.parametrize("duration_s", [-1.0, 1e9 + 1e3])
def test_a_duration_out_of_bounds_is_refused_and_leaves_the_trace_path_alone(
    tmp_path: Path, duration_s: float
) -> None:
    path = tmp_path / "run.jsonl"
    session = Session(
        make_config(FORWARD), backend=FakeBackend(), trace=TraceWriter(path), duration_s=duration_s
    )
    with pytest.raises(UsageError, match="a run's duration must be between 0 and 1e\\+09 s"):
        run_virtual(session.run())
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("duration_s", [0.0, 1e9])  # 1e9 s: MAX_DURATION_S, about 32 years
def test_a_duration_at_either_bound_is_taken(duration_s: float) -> None:
    class StopAtOnce(Observer):
        def iteration(self, now: float, state: MotorState) -> None:
            session.request_stop()

    session = Session(
        make_config(FORWARD), backend=FakeBackend(), duration_s=duration_s, observers=[StopAtOnce()]
    )
    result = run_virtual(session.run())
    assert result.iterations <= 1


class RealTimeFake(FakeBackend):
    virtual_time: ClassVar[bool] = False


class SkippingLoop(asyncio.SelectorEventLoop):
    """An ordinary loop whose clock a test moves on, as a held loop moves the wall clock."""

    skipped_s = 0.0

    def time(self) -> float:
        return super().time() + self.skipped_s


def test_an_iteration_is_late_only_past_late_after_periods_control_periods() -> None:
    # 20 Hz and late after 4 periods: late past 0.2 s. The clock jumps 0.1 s after
    # iteration 2 (half the bound) and 0.6 s after iteration 7 (0.55 s past 8's time).
    plain = make_config(FORWARD)
    config = plain.model_copy(
        update={"motor": plain.motor.model_copy(update={"late_after_periods": 4.0})}
    )
    loop = SkippingLoop()

    class Jumps(Observer):
        def iteration(self, now: float, state: MotorState) -> None:
            loop.skipped_s += {2: 0.1, 7: 0.6}.get(state.iteration, 0.0)

    try:
        result = loop.run_until_complete(
            Session(config, backend=RealTimeFake(), duration_s=0.6, observers=[Jumps()]).run()
        )
    finally:
        loop.close()
    late = [e.data for e in result.events if e.kind == "late_iteration"]
    # The first late one is 8 (and the run catches up in a burst after it), not 3.
    assert late[0]["iteration"] == 8 and late[0]["late_s"] >= 0.55 - 1e-6


def test_a_world_that_needs_virtual_time_is_refused_on_the_wall_clock() -> None:
    loop = new_loop(virtual=False)
    session = Session(make_config(FORWARD), backend=FakeBackend(), duration_s=1.0)
    try:
        with pytest.raises(RuntimeError, match="the fake backend needs virtual time"):
            loop.run_until_complete(session.run())
    finally:
        loop.close()


class EndsAt(FakeBackend):
    """A world whose episode is over at ``end_s``."""

    end_s = 0.5

    def finished(self) -> bool:
        return self.loop_time() >= self.end_s - 1e-9

    def loop_time(self) -> float:
        return asyncio.get_running_loop().time()


class Goal(Mission):
    def __init__(self, end_s: float, *, can_finish: bool = True) -> None:
        self.end_s, self.can_finish = end_s, can_finish

    def finished(self) -> bool:
        return asyncio.get_running_loop().time() >= self.end_s - 1e-9

    def metrics(self) -> dict[str, MetricValue]:
        return {}


def test_the_run_ends_as_finished_when_the_world_or_the_mission_says_so() -> None:
    def run(backend: FakeBackend, mission: Mission | None = None) -> tuple[str, float]:
        session = Session(make_config(FORWARD), backend=backend, duration_s=2.0, mission=mission)
        result = run_virtual(session.run())
        return result.stopped_by, round(result.sim_time_s, 6)

    assert run(EndsAt()) == ("finished", 0.5)
    assert run(FakeBackend(), Goal(0.75)) == ("finished", 0.75)
    # A mission that cannot finish in this run is not asked.
    assert run(FakeBackend(), Goal(0.75, can_finish=False)) == ("duration", 2.0)
