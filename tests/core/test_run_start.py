"""A run's clock starts once everything slow before the first iteration is done.

On the wall clock, work between ``t0`` and the first control iteration makes the first
iterations late and then fire in a burst (10 MOTOR frames within 7 ms on the serial link,
when the trace header imported numpy and pymunk after ``t0``)."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any, ClassVar

from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.runtime import Runtime
from subsume.trace import TraceWriter


class RealTimeFake(FakeBackend):
    """The fake backend on an ordinary loop and the wall clock."""

    virtual_time: ClassVar[bool] = False


def test_the_clock_starts_after_the_trace_header_is_written(tmp_path: Path) -> None:
    cfg = make_config([{"name": "low", "type": "t_scripted", "priority": 10,
                        "params": {"script": [(0.0, "forward")]}}])  # fmt: skip
    runtime = Runtime(cfg, RealTimeFake(), trace=TraceWriter(tmp_path / "run.jsonl"))
    seen: dict[str, float] = {}
    write_header = runtime._write_header
    control = runtime._control

    def timed_header() -> None:
        write_header()
        seen["header_done"] = asyncio.get_running_loop().time()

    async def timed_control(t0: float, duration_s: float | None) -> Any:
        seen["t0"] = t0
        return await control(t0, duration_s)

    runtime._write_header = timed_header  # type: ignore[method-assign]
    runtime._control = timed_control  # type: ignore[method-assign]
    result = asyncio.run(runtime.run(0.2))
    assert result.stopped_by == "duration"
    assert seen["t0"] >= seen["header_done"]
