"""What ``explain`` needs of a trace, as folds that keep only that: the run's statistics
(:class:`RunStats`, for the summary and ``check --trace``) and the window at one instant
(:class:`WindowAt`, for ``explain --at``). Each answers as the loaded trace would
(:func:`subsume.observe.trace_data.load_trace`), in memory that grows with the run's
hand-overs and events, not its length; both can share one pass (:func:`~subsume.observe.
reader.read`).

>>> stats, window = read("/tmp/t.jsonl", RunStats(), WindowAt(12.5))  # doctest: +SKIP
>>> stats.handovers(), window.index  # doctest: +SKIP
(41, 249)
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from subsume.observe.reader import End, Event, Head, Iteration, Record, read
from subsume.observe.trace_data import (
    NONE,
    Stretch,
    TraceArrays,
    TraceData,
    TraceEvent,
    TraceHead,
    _EventQueries,
)

__all__ = ["RunStats", "TraceStats", "TraceWindow", "WindowAt", "load_stats", "load_window"]


@dataclass
class TraceStats(TraceHead, _EventQueries):
    """What the summary of a run needs (``subsume explain`` without ``--at``).

    It answers what :func:`subsume.observe.explain.summarize` asks of a :class:`TraceData`
    (``wins``, ``stretches``, ``events``, ...), with the same values. The events' ``index``
    is the number of iterations before them in the file.
    """

    #: Number of control iterations, and the time of the last one (from the start).
    n: int
    t_last: float
    events: tuple[TraceEvent, ...]
    origin_s: float
    gated_total: int
    #: Iterations won, by index in :attr:`names` (-1: nobody).
    won: dict[int, int]
    runs: list[Stretch] = field(repr=False)

    def _last_t(self) -> float:
        return self.t_last if self.n else 0.0

    def gated_count(self) -> int:
        return self.gated_total

    def stretches(self) -> list[Stretch]:
        return list(self.runs)

    def handovers(self) -> int:
        return max(len(self.runs) - 1, 0)

    def wins(self) -> dict[str, int]:
        out = {name: self.won.get(j, 0) for j, name in enumerate(self.names)}
        out[NONE] = self.won.get(-1, 0)
        return out


def load_stats(path: str | Path) -> TraceStats:
    """A trace's :class:`TraceStats` (one pass of :class:`RunStats`), with
    :func:`~subsume.observe.trace_data.load_trace`'s one-line errors."""
    return read(path, RunStats())


class RunStats:
    """The fold that counts a run: wins, stretches of control, gated iterations, events."""

    def start(self, head: Head) -> None:
        self._head = head
        self._events: list[TraceEvent] = []
        self._end: End | None = None
        self._n = self._gated = 0
        self._won: Counter[int] = Counter()
        # Stretches as [winner index, winner, first iteration, its time, the last one's].
        self._runs: list[tuple[int, str | None, int, float, float]] = []

    def add(self, record: Record) -> None:
        if isinstance(record, Iteration):
            j, t = record.winner_index, record.t
            self._won[j] += 1
            self._gated += record.gated
            runs = self._runs
            if runs and runs[-1][0] == j:
                runs[-1] = (*runs[-1][:4], t)
            else:
                runs.append((j, record.winner, self._n, t, t))
            self._n += 1
        elif isinstance(record, Event):
            self._events.append(TraceEvent(record.t, record.kind, record.data, record.before))
        else:
            self._end = record

    def finish(self) -> TraceStats:
        head, n, runs, period = self._head, self._n, self._runs, self._head.period_s
        stretches = [
            Stretch(w, a, b[2] if b is not None else n, t0, t1 + period)
            for (_, w, a, t0, t1), b in zip(runs, [*runs[1:], None], strict=True)
        ]
        return TraceStats(
            path=head.path,
            header=head.header,
            end=None if self._end is None else self._end.record,
            behaviours=head.behaviours,
            period_s=period,
            backend_type=head.backend_type,
            arena=head.arena,
            n=n,
            t_last=runs[-1][4] if runs else 0.0,
            events=tuple(self._events),
            origin_s=head.origin_s,
            gated_total=self._gated,
            won=dict(self._won),
            runs=stretches,
        )


@dataclass(frozen=True)
class TraceWindow:
    """The iteration in effect at one instant and the one before it, as a two-row
    :class:`TraceData` with every event, and what ``explain --at`` needs of the rest."""

    data: TraceData
    #: The iteration's index in the whole trace, and the number of iterations there.
    index: int
    iterations: int
    #: Iterations in a row its winner has won, this one included (:meth:`TraceData.streak`).
    streak: int
    t_end: float
    duration_s: float


def load_window(path: str | Path, at_s: float) -> TraceWindow:
    """The :class:`TraceWindow` at ``at_s`` (seconds from the start): one pass of
    :class:`WindowAt`."""
    return read(path, WindowAt(at_s))


class WindowAt:
    """The fold that keeps the iteration in effect at ``at_s``, the one before it, and the
    events: memory that does not grow with the run's length."""

    def __init__(self, at_s: float) -> None:
        self.at_s = at_s

    def start(self, head: Head) -> None:
        self._head = head
        self._kept: list[Iteration] = []
        self._others: list[Event | End] = []
        self._end: End | None = None
        self._n = self._index = self._streak = 0
        self._last_j: int | None = None
        self._t_last = 0.0

    def add(self, record: Record) -> None:
        if not isinstance(record, Iteration):
            self._others.append(record)
            if isinstance(record, End):
                self._end = record
            return
        j = record.winner_index
        self._t_last = record.t
        if self._n == 0 or record.t <= self.at_s + 1e-9:
            self._streak = self._streak + 1 if j == self._last_j else 1
            self._kept = [*self._kept[-1:], record]
            self._index = self._n
        self._last_j = j
        self._n += 1

    def finish(self) -> TraceWindow:
        rows = TraceArrays()
        rows.start(self._head)
        for record in sorted([*self._kept, *self._others], key=lambda r: r.line):
            rows.add(record)
        data = rows.finish()
        n, t_last = self._n, self._t_last
        end = self._end.record if self._end is not None else None
        duration = (
            float(end["sim_time_s"])
            if end is not None and isinstance(end.get("sim_time_s"), int | float)
            else (t_last if n else 0.0)
        )
        t_end = t_last + self._head.period_s if n else 0.0
        return TraceWindow(data, self._index, n, self._streak, t_end, duration)
