"""A run's clock starts once everything slow before the first iteration is done.

On the wall clock, work between ``t0`` and the first control iteration makes the first
iterations late and then fire in a burst (10 MOTOR frames within 7 ms on the serial link,
when the trace header imported numpy and pymunk after ``t0``)."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.core.observer import Observer, RunView
from subsume.core.session import Session
from subsume.motor import MotorState


class RealTimeFake(FakeBackend):
    """The fake backend on an ordinary loop and the wall clock."""

    virtual_time: ClassVar[bool] = False


class Timing(Observer):
    """When the run started (after the trace's header, which comes first) and when the
    first control iteration ran."""

    def __init__(self) -> None:
        self.run: RunView | None = None
        self.started = self.first = -1.0

    def start(self, run: RunView) -> None:
        self.run = run
        self.started = run.time()

    def iteration(self, now: float, state: MotorState) -> None:
        if self.first < 0:
            self.first = now


def test_the_clock_starts_after_the_trace_header_is_written(tmp_path: Path) -> None:
    cfg = make_config([{"name": "low", "type": "t_scripted", "priority": 10,
                        "params": {"script": [(0.0, "forward")]}}])  # fmt: skip
    timing = Timing()
    session = Session(
        cfg,
        backend=RealTimeFake(),
        trace=tmp_path / "run.jsonl",
        duration_s=0.2,
        observers=[timing],
    )
    result = session.run_sync()
    assert result.stopped_by == "duration"
    period = 1.0 / cfg.motor.rate_hz
    # The first iteration is due one period after the clock started, and the clock started
    # once the header was written: not a period after some earlier instant.
    assert timing.first >= timing.started + period - 1e-6
