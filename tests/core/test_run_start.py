"""A run's clock starts once everything slow before the first iteration is done.

On the wall clock, work between the start and the first control iteration makes the first
iterations late and then fire in a burst (10 MOTOR frames within 7 ms on the serial link,
when the trace header imported numpy and pymunk after the clock had started)."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any, ClassVar

from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.core.session import Session
from subsume.core.trace import TraceWriter

#: How long writing the header takes in this test, in seconds of the loop's clock.
SLOW_HEADER_S = 0.5


class RealTimeFake(FakeBackend):
    """The fake backend on an ordinary loop and the wall clock."""

    virtual_time: ClassVar[bool] = False


class SkippingLoop(asyncio.SelectorEventLoop):
    """An ordinary loop whose clock a test can move on, as slow work moves the wall clock
    (without the test having to wait for it)."""

    skipped_s = 0.0

    def time(self) -> float:
        return super().time() + self.skipped_s


class SlowHeaderTrace(TraceWriter):
    """A trace whose header takes :data:`SLOW_HEADER_S` to write."""

    def __init__(self, path: Path, loop: SkippingLoop) -> None:
        super().__init__(path)
        self.loop = loop
        self.header_written_at: float | None = None

    def write(self, record: Any, *, exact: bool = False) -> None:
        super().write(record, exact=exact)
        if record.get("type") == "header":
            self.loop.skipped_s += SLOW_HEADER_S
            self.header_written_at = self.loop.time()


def test_the_clock_starts_after_the_trace_header_is_written(tmp_path: Path) -> None:
    cfg = make_config([{"name": "low", "type": "t_scripted", "priority": 10,
                        "params": {"script": [(0.0, "forward")]}}])  # fmt: skip
    loop = SkippingLoop()
    trace = SlowHeaderTrace(tmp_path / "run.jsonl", loop)
    backend = RealTimeFake()
    try:
        result = loop.run_until_complete(
            Session(cfg, backend=backend, trace=trace, duration_s=0.5).run()
        )
    finally:
        loop.close()
    assert result.stopped_by == "duration" and result.iterations == 10
    assert [e.kind for e in result.events if e.kind == "late_iteration"] == []
    assert trace.header_written_at is not None
    commands = [t for t, left, right in backend.motor_log if (left, right) != (0.0, 0.0)]
    assert len(commands) == 10
    # The first iteration comes a whole period after the header, not in a burst with the
    # others the moment it is written.
    period = 1 / cfg.motor.rate_hz
    assert commands[0] >= trace.header_written_at + period - 1e-6
    assert commands[-1] >= trace.header_written_at + 10 * period - 1e-6
