"""A trace loaded into arrays, for every view of a run (plot, animation, explain, HTML).

:func:`load_trace` reads a ``subsume-trace/1`` file (see ``docs/trace.md``) in one pass of
the fold :class:`TraceArrays` over :mod:`subsume.observe.reader`'s checked records, and
returns a :class:`TraceData`: one row per control
iteration (times, poses, winners, proposals, sensors, motor powers, gating), the events,
the behaviour stack in priority order and, for simulated runs, the arena geometry.

>>> data = load_trace("/tmp/t.jsonl")  # doctest: +SKIP
>>> i = data.index_at(41.85)  # doctest: +SKIP
>>> data.winners[i], data.motor[i], data.colours[data.winners[i] or NONE]  # doctest: +SKIP

Only numpy is needed here: no plotting library is imported.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from subsume.observe.columns import Columns, IterationRecords, Proposals
from subsume.observe.reader import (
    MAX_TRACE_BEHAVIOURS,
    BehaviourInfo,
    Command,
    End,
    Event,
    Head,
    Iteration,
    Record,
    header_seed,
    read,
)
from subsume.schema.placed import PlacedArena, PlacedBucket, PlacedLamp, PlacedRock, PlacedWall

__all__ = [
    "MAX_TRACE_BEHAVIOURS",
    "NONE",
    "PALETTE",
    "Arena",
    "BehaviourInfo",
    "Bucket",
    "Command",
    "Lamp",
    "Rock",
    "Stretch",
    "TraceArrays",
    "TraceData",
    "TraceEvent",
    "TraceHead",
    "Wall",
    "behaviour_colours",
    "load_trace",
]

#: The key of "nobody proposed" in winner counts and colours (as in the ``end`` record).
NONE = "none"
#: Colours of the behaviours, highest priority first (hex RGB); repeats past ten layers.
PALETTE: tuple[str, ...] = (
    "#d62728",  # red: the top layer (robot4: bucket avoidance)
    "#ff7f0e",  # orange
    "#2ca02c",  # green
    "#1f77b4",  # blue
    "#9467bd",  # purple
    "#8c564b",  # brown
    "#e377c2",  # pink
    "#17becf",  # cyan
    "#bcbd22",  # olive
    "#393b79",  # indigo
)
#: The colour of iterations in which nobody proposed.
NONE_COLOUR = "#7f7f7f"

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


def behaviour_colours(names: Sequence[str]) -> dict[str, str]:
    """One fixed colour per behaviour (``names`` highest priority first), plus :data:`NONE`."""
    colours = {name: PALETTE[i % len(PALETTE)] for i, name in enumerate(names)}
    colours[NONE] = NONE_COLOUR
    return colours


#: The arena as placed for the run's seed: one definition, shared with the simulator that
#: wrote it (:mod:`subsume.schema.placed`); the short names are kept for the views.
Arena = PlacedArena
Wall = PlacedWall
Lamp = PlacedLamp
Bucket = PlacedBucket
Rock = PlacedRock


@dataclass(frozen=True)
class TraceEvent:
    """An ``event`` record: its time, kind, and the rest of its fields."""

    t: float
    kind: str
    data: dict[str, Any]
    #: Index of the first iteration at or after the event (``len(data)`` if after the last).
    index: int

    def describe(self) -> str:
        """The fields as ``key value`` pairs, for one-line listings."""
        return ", ".join(f"{k} {v}" for k, v in self.data.items())


@dataclass(frozen=True)
class Stretch:
    """A maximal run of iterations ``[start, stop)`` with the same winner (None: nobody)."""

    winner: str | None
    start: int
    stop: int
    #: Time of the first iteration and the end of the last one (``t[stop - 1] + period``).
    t_start: float
    t_end: float

    @property
    def iterations(self) -> int:
        return self.stop - self.start

    @property
    def duration_s(self) -> float:
        return self.t_end - self.t_start


@dataclass
class TraceHead:
    """What every reader of a trace knows from its header and its ``end`` record."""

    path: Path
    #: The header record as written.
    header: dict[str, Any]
    #: The ``end`` record, or None when the trace was cut off before it.
    end: dict[str, Any] | None
    #: The stack, highest priority first.
    behaviours: tuple[BehaviourInfo, ...]
    #: Seconds between control iterations (``header["control_period_s"]``).
    period_s: float
    #: ``sim``, ``serial`` or ``fake``.
    backend_type: str
    #: The arena (sim runs), or None.
    arena: Arena | None

    @property
    def names(self) -> tuple[str, ...]:
        """Behaviour names, highest priority first."""
        return tuple(b.name for b in self.behaviours)

    @property
    def seed(self) -> int:
        """The run's seed; a one-line :class:`~subsume.errors.TraceError` for one past 64
        bits, which reads back as a float (and would place another arena)."""
        return header_seed(self.path, self.header)

    @property
    def duration_s(self) -> float:
        """Seconds of run the trace covers (the ``end`` record's ``sim_time_s`` if any)."""
        if self.end is not None and isinstance(self.end.get("sim_time_s"), int | float):
            return float(self.end["sim_time_s"])
        return self._last_t()

    def _last_t(self) -> float:
        """Time of the last iteration (0.0 when there is none)."""
        raise NotImplementedError


class _EventQueries:
    """The questions about a trace's events that :class:`TraceData` and :class:`TraceStats`
    both answer, from their ``events``."""

    events: tuple[TraceEvent, ...]

    def events_of(self, *kinds: str) -> list[TraceEvent]:
        """The events of these kinds (all events when none are given)."""
        if not kinds:
            return list(self.events)
        return [e for e in self.events if e.kind in kinds]

    def event_counts(self) -> dict[str, int]:
        """Number of events of each kind, most frequent first."""
        return dict(Counter(e.kind for e in self.events).most_common())


@dataclass
class TraceData(TraceHead, _EventQueries):
    """A whole trace as arrays indexed by iteration ``i`` (0 .. ``n - 1``).

    Iteration ``i`` is the trace's ``it`` record with ``k == i + 1`` in a normal trace; it
    holds from ``t[i]`` until the next iteration. Per-iteration arrays all have length ``n``.
    """

    #: The robot's body radius from the robot file, or None.
    body_radius_m: float | None
    #: Iteration numbers ``k`` (from 1) and times ``t`` (seconds).
    k: IntArray
    t: FloatArray
    #: ``(n, 3)`` poses ``x_m, y_m, heading_rad``; None when the backend knew no pose.
    pose: FloatArray | None
    #: The winner of each iteration (None: nobody proposed) and its move name.
    winners: list[str | None]
    moves: list[str]
    #: Index of each iteration's winner in :attr:`names`, -1 when nobody proposed.
    winner_index: IntArray
    #: Every behaviour's standing proposal per iteration, by name: ``proposals[name][i]``.
    proposals: Mapping[str, Sequence[Command | None]]
    #: ``(n, len(names))``: True where that behaviour had a proposal standing.
    proposing: BoolArray
    #: Sensor readings per iteration, by signal name: ``(n, count)`` for light sensors and
    #: rangefinders, ``(n,)`` for scalar signals (encoder ticks).
    sensors: dict[str, FloatArray]
    #: Sensor kinds from the robot file (``light``, ``rangefinder``, ``wheel_encoder``).
    sensor_kinds: dict[str, str]
    #: ``(n, 2)`` motor powers as sent (zero on gated iterations).
    motor: FloatArray
    #: True where a duty rule switched the motors off.
    gated: BoolArray
    #: The lamp lit during each iteration (-1: none, or not a sim run).
    lit_lamp: IntArray
    #: Every event, in trace order.
    events: tuple[TraceEvent, ...]
    #: The raw ``it`` records, for anything not in the arrays (read from the file again).
    records: Sequence[dict[str, Any]] = field(repr=False)
    #: Where the run's clock stood at its start; :attr:`t` and the events' times are
    #: seconds from then (0 for a simulated run; the monotonic clock on serial).
    origin_s: float = 0.0
    #: ``(from_s, to_s)`` when only that stretch of the run was loaded (``load_trace``'s
    #: ``window``); None: the whole run.
    window: tuple[float, float] | None = None

    # -- the stack -------------------------------------------------------------------------

    @property
    def colours(self) -> dict[str, str]:
        """The colour of each behaviour and of :data:`NONE` (see :func:`behaviour_colours`)."""
        return behaviour_colours(self.names)

    def behaviour(self, name: str) -> BehaviourInfo:
        """The layer called ``name``; KeyError if there is none."""
        for b in self.behaviours:
            if b.name == name:
                return b
        raise KeyError(name)

    @property
    def duty(self) -> dict[str, int]:
        """Duty rules from the robot file: behaviour -> ``off_every``."""
        motor = self.header.get("config", {}).get("motor", {})
        return {str(r["behaviour"]): int(r["off_every"]) for r in motor.get("duty", [])}

    # -- time ------------------------------------------------------------------------------

    @property
    def n(self) -> int:
        """Number of control iterations."""
        return len(self.t)

    def __len__(self) -> int:
        return self.n

    def gated_count(self) -> int:
        """Iterations in which a duty rule switched the motors off."""
        return int(self.gated.sum())

    @property
    def t_start(self) -> float:
        """Time of the first iteration (0.0 when there is none)."""
        return float(self.t[0]) if self.n else 0.0

    @property
    def t_end(self) -> float:
        """End of the last iteration: its time plus one period."""
        return float(self.t[-1]) + self.period_s if self.n else 0.0

    def _last_t(self) -> float:
        return float(self.t[-1]) if self.n else 0.0

    def index_at(self, t: float) -> int:
        """The iteration in effect at time ``t``: the last one with ``t[i] <= t``.

        Times before the first iteration give 0, after the last give ``n - 1``; an empty
        trace raises IndexError.
        """
        if not self.n:
            raise IndexError("the trace has no control iterations")
        i = int(np.searchsorted(self.t, t + 1e-9, side="right")) - 1
        return min(max(i, 0), self.n - 1)

    # -- derived views ---------------------------------------------------------------------

    def failed_by(self, t: float) -> dict[str, str]:
        """Behaviours that failed at or before ``t``: name -> ``"ExceptionType: message"``."""
        return {
            str(e.data.get("behaviour")): str(e.data.get("error", ""))
            for e in self.events
            if e.kind == "behaviour_failed" and e.t <= t + 1e-9
        }

    def finished_by(self, t: float) -> dict[str, float]:
        """Behaviours whose ``run()`` returned at or before ``t``: name -> when."""
        return {
            str(e.data.get("behaviour")): e.t
            for e in self.events
            if e.kind == "done" and e.t <= t + 1e-9
        }

    def stretches(self) -> list[Stretch]:
        """Maximal runs of the same winner, in order."""
        out: list[Stretch] = []
        if not self.n:
            return out
        idx = self.winner_index
        cuts = np.flatnonzero(idx[1:] != idx[:-1]) + 1
        starts = [0, *cuts.tolist()]
        stops = [*cuts.tolist(), self.n]
        for a, b in zip(starts, stops, strict=True):
            out.append(
                Stretch(
                    self.winners[a], a, b, float(self.t[a]), float(self.t[b - 1]) + self.period_s
                )
            )
        return out

    def handovers(self) -> int:
        """How often the winner changed from one iteration to the next (None counts too)."""
        return max(len(self.stretches()) - 1, 0)

    def wins(self) -> dict[str, int]:
        """Iterations won per behaviour (stack order) and by :data:`NONE`."""
        counts = np.bincount(self.winner_index + 1, minlength=len(self.names) + 1)
        out = {name: int(counts[j + 1]) for j, name in enumerate(self.names)}
        out[NONE] = int(counts[0])
        return out

    def control_share(self) -> dict[str, float]:
        """Fraction of iterations won per behaviour and by :data:`NONE` (as in ``end``)."""
        total = max(self.n, 1)
        return {name: count / total for name, count in self.wins().items()}

    def streak(self, i: int) -> int:
        """How many iterations in a row, ending at ``i``, the winner of ``i`` has won."""
        w = self.winner_index[i]
        j = i
        while j > 0 and self.winner_index[j - 1] == w:
            j -= 1
        return i - j + 1


# -- loading ---------------------------------------------------------------------------------


def load_trace(path: str | Path, *, window: tuple[float, float] | None = None) -> TraceData:
    """Read a trace into a :class:`TraceData` (one pass of :class:`TraceArrays`).

    ``window``: ``(from_s, to_s)``, only the iterations and events from ``from_s`` to
    ``to_s`` (both included), as if the run had been those seconds; the header and the
    ``end`` record are the whole run's.

    Raises :class:`~subsume.errors.TraceError` (one line) for a missing, empty, truncated or
    non-trace file, and for a record that does not read as ``docs/trace.md`` defines it.
    A trace without an ``end`` record (cut off between lines) loads, with ``end`` None.

    The file is streamed, one line at a time, into arrays: a trace costs about its size
    in memory once loaded (robot4), and the raw records are read again from the file when
    asked for (:attr:`TraceData.records`).
    """
    return read(path, TraceArrays(window))


class TraceArrays:
    """The fold that loads a trace into a :class:`TraceData`: every iteration as a row of
    arrays, every event, the ``end`` record (``window``: only those of that stretch)."""

    def __init__(self, window: tuple[float, float] | None = None) -> None:
        self.window = window

    def _outside(self, t: float) -> bool:
        # The trace's times are rounded (docs/trace.md): allow for it at both ends.
        w = self.window
        return w is not None and not (w[0] - 1e-6 <= t <= w[1] + 1e-6)

    def start(self, head: Head) -> None:
        self._head = head
        sensor_cfg = (head.header.get("config") or {}).get("sensors") or {}
        self._sensor_cfg: dict[str, Any] = sensor_cfg
        self._columns = Columns(head.names, head.position, sensor_names=list(sensor_cfg))
        self._events: list[Event] = []
        self._lamps: list[Event] = []
        self._end: End | None = None

    def add(self, record: Record) -> None:
        if isinstance(record, Iteration):
            if not self._outside(record.t):
                self._columns.add(record)
        elif isinstance(record, Event):
            if not self._outside(record.t):
                self._events.append(record)
            elif record.kind == "bulb_reached":
                self._lamps.append(record)  # before a window: which lamp is lit in it
        else:
            self._end = record

    def finish(self) -> TraceData:
        head, columns = self._head, self._columns
        n = len(columns.t)
        t = np.frombuffer(columns.t, dtype=np.float64)
        names = head.names
        proposals = Proposals(
            names, n, columns.row_start, columns.cols, columns.codes, columns.commands
        )
        proposing = np.zeros((n, len(names)), dtype=np.bool_)
        proposing[proposals.standing] = True
        pose: FloatArray | None = None
        if columns.any_pose:
            pose = np.frombuffer(columns.pose, dtype=np.float64).reshape(n, 3)
        events = tuple(
            TraceEvent(
                t=e.t,
                kind=e.kind,
                data=e.data,
                index=int(np.searchsorted(t, e.t - 1e-9, side="left")),
            )
            for e in self._events
        )
        arena = head.arena
        lit = np.full(n, -1, dtype=np.int64)
        if arena is not None and arena.lit_lamp is not None:
            lit[:] = arena.lit_lamp
            # Those before the window first (those after it light nothing in it).
            reached: list[tuple[int, Mapping[str, Any]]] = [
                (int(np.searchsorted(t, e.t - 1e-9, side="left")), e.data) for e in self._lamps
            ]
            reached += [(e.index, e.data) for e in events if e.kind == "bulb_reached"]
            for i, data in reached:
                nxt = data.get("next")
                lit[i:] = -1 if nxt is None else int(nxt)
        body = (head.header.get("config") or {}).get("body") or {}
        radius = body.get("radius_m")
        return TraceData(
            path=head.path,
            header=head.header,
            end=None if self._end is None else self._end.record,
            behaviours=head.behaviours,
            period_s=head.period_s,
            backend_type=head.backend_type,
            arena=arena,
            body_radius_m=None if radius is None else float(radius),
            k=np.frombuffer(columns.k, dtype=np.int64),
            t=t,
            pose=pose,
            winners=columns.winners,
            moves=columns.moves,
            winner_index=np.frombuffer(columns.winner_index, dtype=np.int64),
            proposals=proposals,
            proposing=proposing,
            sensors={name: s.to_array() for name, s in columns.sensors.items()},
            sensor_kinds={
                name: str((self._sensor_cfg.get(name) or {}).get("kind", "unknown"))
                for name in columns.sensor_names
            },
            motor=np.frombuffer(columns.motor, dtype=np.float64).reshape(n, 2),
            gated=np.frombuffer(columns.gated, dtype=np.int8).astype(np.bool_),
            lit_lamp=lit,
            events=events,
            records=IterationRecords(head.path, columns.offsets),
            origin_s=head.origin_s,
            window=self.window,
        )
