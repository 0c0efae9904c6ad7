"""What a run reports: its events kept and counted, its figures as JSON, its motors at the end."""

from __future__ import annotations

import asyncio

from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.core.backend import BackendEvent
from subsume.core.motor import MotorState
from subsume.core.observer import Observer, RunView
from subsume.core.result import MAX_KEPT_EVENTS, RunResult
from subsume.core.session import Session
from subsume.core.vtime import run_virtual

FORWARD = [{"name": "low", "type": "t_scripted", "priority": 10,
            "params": {"script": [(0.0, "forward")]}}]  # fmt: skip


def test_a_run_keeps_its_first_5000_events_and_counts_every_one() -> None:
    class Chatty(Observer):
        def start(self, run: RunView) -> None:
            self.run = run

        def iteration(self, now: float, state: MotorState) -> None:
            if state.iteration == 1:
                for n in range(5001):
                    self.run.record_event(BackendEvent(now, "tick", {"n": n}))

    session = Session(make_config(FORWARD), backend=FakeBackend(), duration_s=0.2,
                      observers=[Chatty()])  # fmt: skip
    result = run_virtual(session.run())
    assert MAX_KEPT_EVENTS == len(result.events) == 5000
    assert result.count("tick") == 5001 and result.count("never") == 0
    assert result.events[-1].data == {"n": 4999}
    assert result.first("tick") == 0.05 and result.first("never") is None


def test_a_run_ends_with_its_motors_and_its_motor_signal_at_zero() -> None:
    backend = FakeBackend()
    session = Session(make_config(FORWARD), backend=backend, duration_s=0.5)
    run_virtual(session.run())
    final = session.runtime.bus["motor"].value
    assert (final.left, final.right, final.move, final.winner) == (0.0, 0.0, "stop", None)
    assert final.iteration == 10 and backend.last_motors == (0.0, 0.0)


def test_the_result_as_json_rounds_times_to_the_microsecond_and_shares_too() -> None:
    result = RunResult(
        seed=3,
        sim_time_s=1.23456789,
        wall_time_s=0.1234567,
        iterations=3,
        wins={"low": 2, "none": 1},
        events=[],
        failures={},
        stopped_by="duration",
        metrics={"reached": 2, "seed": 99},
        backend={"distance_m": 1.5, "reached": 0},
    )
    out = result.to_json()
    assert (out["sim_time_s"], out["wall_time_s"]) == (1.234568, 0.123457)
    assert out["control_share"] == {"low": 0.666667, "none": 0.333333}
    # Each metric and backend figure at the top level too, unless the name is taken.
    assert (out["seed"], out["reached"], out["distance_m"]) == (3, 2, 1.5)
    assert out["metrics"] == {"reached": 2, "seed": 99}
    assert RunResult(0, 0.0, 0.0, 0, {}, [], {}, "duration").control_share == {}


def test_a_virtual_run_cancels_the_tasks_it_left_behind() -> None:
    ended: list[str] = []

    async def background() -> None:
        try:
            await asyncio.sleep(1e6)
        finally:
            ended.append("background")

    async def main() -> None:
        asyncio.get_running_loop().create_task(background())
        await asyncio.sleep(0)

    run_virtual(main())
    assert ended == ["background"]
