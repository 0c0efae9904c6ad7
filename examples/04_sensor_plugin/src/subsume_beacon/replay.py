"""The ``replay`` backend: feed a recorded run's sensor readings to a stack, in virtual time.

Every ``it`` record of a subsume trace holds each sensor's reading at that control
iteration; this backend publishes them again at the recorded times (from the run's start),
so a changed stack can be tried against the very readings a robot saw. It is open loop: the
motors are logged, not applied, so the world does not answer the new stack's moves.
"""

from __future__ import annotations

import asyncio
import math
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import Field

import subsume
from subsume.backends.base import SteppedBackend
from subsume.core.trace import read_trace

__all__ = ["ReplayBackend", "ReplayBackendConfig"]


class ReplayBackendConfig(subsume.BackendConfig):
    """``backend: {type: replay, recording: FILE}``: a trace, relative to the robot file."""

    type: Literal["replay"] = "replay"
    recording: str | None = Field(None, description="a subsume trace (JSON Lines) to replay")

    virtual_time: ClassVar[bool] = True

    def create(self, robot: Any, context: subsume.RunContext) -> subsume.Backend:
        given = context.option("recording") or self.recording
        if not given:
            raise subsume.UsageError(
                "the replay backend needs a recording: set backend.recording to a trace file"
            )
        path = Path(given)
        if not path.is_absolute() and context.robot_file is not None and given == self.recording:
            path = context.robot_file.parent / path
        return ReplayBackend(path)


def _tuple(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


class ReplayBackend(SteppedBackend):
    """Publishes a trace's recorded readings at their times; logs the motors."""

    kind: ClassVar[str] = "replay"

    def __init__(self, trace: Path) -> None:
        super().__init__()
        header, records = read_trace(trace)
        first = next((r for r in records if r.get("type") == "it"), None)
        start = float(first["t"]) if first is not None else 0.0
        # The trace's first iteration is one control period after its start.
        period = float(header.get("control_period_s") or 0.0)
        self._frames = [
            (float(r["t"]) - start + period, r.get("sensors") or {})
            for r in records
            if r.get("type") == "it"
        ]
        self._index = 0
        self._t0 = 0.0
        self.motor_log: list[tuple[float, float, float]] = []

    async def open(self) -> None:
        self._t0 = asyncio.get_running_loop().time()
        self._index = 0
        self.advance_to(self._t0)

    def next_event_time(self) -> float:
        if self._index >= len(self._frames):
            return math.inf
        return self._t0 + self._frames[self._index][0]

    def advance_to(self, t: float) -> None:
        bus = self.bus
        frames = self._frames
        while self._index < len(frames) and self._t0 + frames[self._index][0] <= t + 1e-9:
            _, readings = frames[self._index]
            self._index += 1
            if bus is None:
                continue
            for name, value in readings.items():
                if name in bus:
                    bus[name].publish(_tuple(value), t)

    def set_motors(self, left: float, right: float) -> None:
        self.last_motors = (left, right)
        self.motor_log.append((self._t0, left, right))

    async def close(self) -> None:
        self.stop_motors()

    def finished(self) -> bool:
        return self._index >= len(self._frames)
