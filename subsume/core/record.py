"""The trace as an observer of the run: the header when it starts, an ``it`` record per
control iteration, every event, and the end record (see docs/trace.md).

It wraps a :class:`~subsume.core.trace.TraceWriter`, whose file handling stays its own: a run
that never started discards the writer, so a file already at the trace's path stays as it was.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from subsume.core.observer import Observer, RunView
from subsume.core.trace import TRACE_FORMAT, HeaderRecord, TraceWriter, config_digest
from subsume.version import versions

if TYPE_CHECKING:
    from subsume.core.backend import BackendEvent
    from subsume.core.motor import MotorState
    from subsume.core.result import RunResult
    from subsume.core.signals import Signal

__all__ = ["TraceRecorder", "header_record"]


def header_record(run: RunView) -> dict[str, Any]:
    """The header of ``run``'s trace: what ran, with which seed, on which backend."""
    config = run.config.model_dump(mode="json")
    header: HeaderRecord = {
        "type": "header",
        "format": TRACE_FORMAT,
        "seed": run.seed,
        "robot": run.config.robot,
        "config": config,
        # Lets 'subsume whatif' tell whether the robot file still is what ran.
        "config_sha256": config_digest(config),
        "duration_s": run.duration_s,
        "behaviours": [
            {"name": b.name, "priority": b.priority, "type": type(b).__name__}
            for b in run.arbiter.layers
        ],
        "control_period_s": 1.0 / run.config.motor.rate_hz,
        "backend": run.backend.header(),
        "versions": versions(),
    }
    return {**header, **run.header}


class TraceRecorder(Observer):
    """Writes the run to ``writer``."""

    def __init__(self, writer: TraceWriter) -> None:
        self.writer = writer
        self._run: RunView | None = None
        #: The sensor signals an ``it`` record shows, looked up on the first iteration.
        self._signals: list[tuple[str, Signal[Any]]] | None = None

    def start(self, run: RunView) -> None:
        self._run = run
        self.writer.write(header_record(run), exact=True)
        self.writer.publish()  # recording has started: the trace takes its path now

    def iteration(self, now: float, state: MotorState) -> None:
        run = self._run
        assert run is not None
        signals = self._signals
        if signals is None:
            bus = run.bus
            signals = self._signals = [(n, bus[n]) for n in run.config.sensors if n in bus]
        stepped = run.stepped
        arbiter = run.arbiter
        self.writer.write_iteration(
            state.iteration,
            now,
            stepped.pose() if stepped is not None else None,
            signals,
            run.behaviours,
            state.winner,
            state.move,
            (state.left, state.right),
            state.gated,
            {"arb": arbiter.note} if arbiter.notes else None,
        )

    def event(self, event: BackendEvent) -> None:
        self.writer.write({**event.data, "type": "event", "t": event.time_s, "kind": event.kind})

    def end(self, result: RunResult) -> None:
        writer = self.writer
        if self._run is None:
            # The run never started (the backend did not open): a file already at the
            # trace's path, say a good trace of an earlier run, is left as it was.
            writer.discard()
            return
        summary = result.to_json()
        for volatile in ("wall_time_s", "trace", "trace_sha256"):
            summary.pop(volatile, None)
        writer.write({"type": "end", **summary})
        writer.close()
        result.trace = str(writer.path)
        result.trace_sha256 = writer.sha256()
