"""A trace loaded into arrays, for every view of a run (plot, animation, explain, HTML).

:func:`load_trace` reads a ``subsume-trace/1`` file (see ``docs/trace.md``) with
:func:`subsume.trace.iter_trace` and returns a :class:`TraceData`: one row per control
iteration (times, poses, winners, proposals, sensors, motor powers, gating), the events,
the behaviour stack in priority order and, for simulated runs, the arena geometry.

>>> data = load_trace("/tmp/t.jsonl")  # doctest: +SKIP
>>> i = data.index_at(41.85)  # doctest: +SKIP
>>> data.winners[i], data.motor[i], data.colours[data.winners[i] or NONE]  # doctest: +SKIP

Only numpy is needed here: no plotting library is imported.
"""

from __future__ import annotations

import bisect
import itertools
import math
import weakref
from array import array
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, TypeVar, overload

import numpy as np
import numpy.typing as npt

from subsume.config.placed import PlacedArena, PlacedBucket, PlacedLamp, PlacedRock, PlacedWall
from subsume.errors import TraceError
from subsume.trace import iter_trace, parse_record, record_problem

__all__ = [
    "NONE",
    "PALETTE",
    "Arena",
    "BehaviourInfo",
    "Bucket",
    "Command",
    "Lamp",
    "Rock",
    "Stretch",
    "TraceData",
    "TraceEvent",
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

#: A proposal as written in a trace: a move name or ``[left, right]`` powers.
Command = str | tuple[float, float]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


def behaviour_colours(names: Sequence[str]) -> dict[str, str]:
    """One fixed colour per behaviour (``names`` highest priority first), plus :data:`NONE`."""
    colours = {name: PALETTE[i % len(PALETTE)] for i, name in enumerate(names)}
    colours[NONE] = NONE_COLOUR
    return colours


@dataclass(frozen=True)
class BehaviourInfo:
    """One layer of the stack, from the header, with its configuration when recorded."""

    name: str
    priority: int
    #: The class name (``ProximityAvoid``).
    type: str
    #: Input slot -> signal name, from the robot file (``{"range": "range"}``).
    inputs: dict[str, str] = field(default_factory=dict)
    #: The behaviour's params as validated (defaults filled in).
    params: dict[str, Any] = field(default_factory=dict)


#: The arena as placed for the run's seed: one definition, shared with the simulator that
#: wrote it (:mod:`subsume.config.placed`); the short names are kept for the views.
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


#: Most behaviours a trace's header may list. Each view draws, lists or explains every
#: layer at every iteration it shows; a header of 100,000 (what no robot file that
#: ``check`` passes in reasonable time declares) made explain, plot and view run for minutes.
MAX_TRACE_BEHAVIOURS = 1_000


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


def _command(value: Any) -> Command | None:
    if value is None or isinstance(value, str):
        return value
    return (float(value[0]), float(value[1]))


def _behaviours(header: dict[str, Any]) -> tuple[BehaviourInfo, ...]:
    configured = {b.get("name"): b for b in header.get("config", {}).get("behaviours", []) or []}
    out = []
    for b in header.get("behaviours", []):
        cfg = configured.get(b["name"], {})
        out.append(
            BehaviourInfo(
                name=str(b["name"]),
                priority=int(b["priority"]),
                type=str(b.get("type", "")),
                inputs=dict(cfg.get("inputs") or {}),
                params=dict(cfg.get("params") or {}),
            )
        )
    out.sort(key=lambda b: b.priority, reverse=True)
    return tuple(out)


class Proposals(Mapping[str, "ProposalColumn"]):
    """Every behaviour's standing proposal per iteration: ``proposals[name][i]``.

    Stored sparse, per behaviour (the iterations at which a proposal stands, and the
    command as a code into a table of the distinct commands), so that memory follows what
    the trace holds, not iterations times layers.
    """

    def __init__(
        self,
        names: Sequence[str],
        n: int,
        row_start: array[int],
        cols: array[int],
        codes: array[int],
        commands: list[Command | None],
    ) -> None:
        starts: IntArray = np.frombuffer(row_start, dtype=np.int64)
        counts: IntArray = starts[1:] - starts[:-1]
        rows = np.repeat(np.arange(n, dtype=np.int64), counts)
        col = np.frombuffer(cols, dtype=np.int32) if cols else np.zeros(0, np.int32)
        code = np.frombuffer(codes, dtype=np.int32) if codes else np.zeros(0, np.int32)
        #: ``(rows, columns)`` of every standing proposal, for :attr:`TraceData.proposing`.
        self.standing = (rows, col.astype(np.int64))
        order = np.argsort(col, kind="stable")
        bounds = np.searchsorted(col[order], np.arange(len(names) + 1))
        rows_by_col, codes_by_col = rows[order], code[order]
        self._columns = {
            name: ProposalColumn(
                n,
                array("q", rows_by_col[bounds[j] : bounds[j + 1]].tobytes()),
                array("i", codes_by_col[bounds[j] : bounds[j + 1]].tobytes()),
                commands,
            )
            for j, name in enumerate(names)
        }

    def __getitem__(self, name: str) -> ProposalColumn:
        return self._columns[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._columns)

    def __len__(self) -> int:
        return len(self._columns)


class ProposalColumn(Sequence[Command | None]):
    """One behaviour's proposals, indexed by iteration (see :class:`Proposals`)."""

    def __init__(
        self, n: int, rows: array[int], codes: array[int], commands: list[Command | None]
    ) -> None:
        self._n = n
        self._rows = rows
        self._codes = codes
        self._commands = commands

    def __len__(self) -> int:
        return self._n

    @overload
    def __getitem__(self, i: int) -> Command | None: ...
    @overload
    def __getitem__(self, i: slice) -> list[Command | None]: ...
    def __getitem__(self, i: int | slice) -> Command | list[Command | None] | None:
        if isinstance(i, slice):
            return [self[x] for x in range(*i.indices(self._n))]
        if i < 0:
            i += self._n
        rows = self._rows
        x = bisect.bisect_left(rows, i)
        if x < len(rows) and rows[x] == i:
            return self._commands[self._codes[x]]
        if not 0 <= i < self._n:
            raise IndexError(i)
        return None

    def __iter__(self) -> Iterator[Command | None]:
        commands, codes = self._commands, self._codes
        last = 0
        for x, row in enumerate(self._rows):
            yield from itertools.repeat(None, row - last)
            yield commands[codes[x]]
            last = row + 1
        yield from itertools.repeat(None, self._n - last)


class IterationRecords(Sequence[dict[str, Any]]):
    """The raw ``it`` records, read from the file when asked for (by byte offset), so that
    a loaded trace does not hold them all. The file must not change meanwhile."""

    def __init__(self, path: Path, offsets: array[int]) -> None:
        self._path = path
        self._offsets = offsets
        self._file: IO[bytes] | None = None

    def __len__(self) -> int:
        return len(self._offsets)

    def _open(self) -> IO[bytes]:
        if self._file is None:
            self._file = self._path.open("rb")
            # Closed with this object, without a ResourceWarning.
            weakref.finalize(self, self._file.close)
        return self._file

    @overload
    def __getitem__(self, i: int) -> dict[str, Any]: ...
    @overload
    def __getitem__(self, i: slice) -> list[dict[str, Any]]: ...
    def __getitem__(self, i: int | slice) -> dict[str, Any] | list[dict[str, Any]]:
        if isinstance(i, slice):
            return [self[x] for x in range(*i.indices(len(self)))]
        f = self._open()
        f.seek(self._offsets[i])
        rec: dict[str, Any] = parse_record(f.readline())
        return rec

    def __iter__(self) -> Iterator[dict[str, Any]]:
        wanted = iter(self._offsets)
        nxt = next(wanted, None)
        offset = 0
        with self._path.open("rb") as f:
            for line in f:
                if nxt is None:
                    return
                if offset == nxt:
                    yield parse_record(line)
                    nxt = next(wanted, None)
                offset += len(line)


class _Sensor:
    """One signal's readings as they stream in: values flat, each row's width (-1: a
    scalar), so that the rows cost 8 bytes a number while loading."""

    def __init__(self, rows_before: int) -> None:
        self.values = array("d", [math.nan] * rows_before)
        self.widths = array("i", [-1] * rows_before)

    def add(self, value: Any) -> None:
        if isinstance(value, list | tuple):
            self.values.extend(_float(v) for v in value)
            self.widths.append(len(value))
        else:
            self.values.append(_float(value))
            self.widths.append(-1)

    def to_array(self) -> FloatArray:
        n = len(self.widths)
        flat = np.frombuffer(self.values, dtype=np.float64) if self.values else np.zeros(0)
        widths = np.frombuffer(self.widths, dtype=np.int32) if n else np.zeros(0, np.int32)
        if n and (widths == widths[0]).all():
            w = int(widths[0])
            return flat if w < 0 else flat.reshape(n, w)
        if not n:
            return np.zeros(0, dtype=np.float64)
        # Ragged (a sensor's count changed): a scalar counts as one value, pad with NaN.
        sizes = np.where(widths < 0, 1, widths)
        out = np.full((n, int(sizes.max())), math.nan, dtype=np.float64)
        starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
        for row in range(n):
            out[row, : sizes[row]] = flat[starts[row] : starts[row] + sizes[row]]
        return out


@dataclass
class _Columns:
    """What :func:`load_trace` keeps of the ``it`` records while it streams them."""

    names: list[str]
    sensor_names: list[str]
    position: dict[str, int] = field(default_factory=dict)
    t: array[float] = field(default_factory=lambda: array("d"))
    k: array[int] = field(default_factory=lambda: array("q"))
    offsets: array[int] = field(default_factory=lambda: array("q"))
    winners: list[str | None] = field(default_factory=list)
    moves: list[str] = field(default_factory=list)
    motor: array[float] = field(default_factory=lambda: array("d"))
    gated: array[int] = field(default_factory=lambda: array("b"))
    pose: array[float] = field(default_factory=lambda: array("d"))
    any_pose: bool = False
    row_start: array[int] = field(default_factory=lambda: array("q", [0]))
    cols: array[int] = field(default_factory=lambda: array("i"))
    codes: array[int] = field(default_factory=lambda: array("i"))
    commands: list[Command | None] = field(default_factory=list)
    command_code: dict[Command, int] = field(default_factory=dict)
    strings: dict[str, str] = field(default_factory=dict)
    sensors: dict[str, _Sensor] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.position = {name: j for j, name in enumerate(self.names)}
        self.sensors = {name: _Sensor(0) for name in self.sensor_names}

    def _intern(self, s: Any) -> Any:
        return self.strings.setdefault(s, s) if isinstance(s, str) else s

    def add(self, offset: int, r: dict[str, Any]) -> None:
        self.offsets.append(offset)
        self.t.append(float(r["t"]))
        self.k.append(int(r["k"]))
        winner = r["winner"]
        self.winners.append(self._intern(winner))
        self.moves.append(self._intern(str(r.get("move", "stop" if winner is None else ""))))
        m = r["motor"]
        self.motor.extend((float(m[0]), float(m[1])))
        self.gated.append(bool(r.get("gated", False)))
        pose = r.get("pose")
        if pose is not None:
            x, y, h = (_float(v) for v in pose)
            self.pose.extend((x, y, h))
            self.any_pose = True
        else:
            self.pose.extend((math.nan, math.nan, math.nan))
        row: list[tuple[int, int]] = []
        for name, value in (r.get("proposals") or {}).items():
            j = self.position.get(name)
            if j is None:  # a behaviour not in the header (should not happen)
                j = self.position[name] = len(self.names)
                self.names.append(name)
            command = _command(value)
            if command is None:
                continue
            code = self.command_code.get(command)
            if code is None:
                code = self.command_code[command] = len(self.commands)
                self.commands.append(command)
            row.append((j, code))
        row.sort()
        self.cols.extend(j for j, _ in row)
        self.codes.extend(c for _, c in row)
        self.row_start.append(len(self.cols))
        readings = r.get("sensors") or {}
        for name in readings:
            if name not in self.sensors:
                self.sensor_names.append(name)
                self.sensors[name] = _Sensor(len(self.t) - 1)
        for name, sensor in self.sensors.items():
            sensor.add(readings.get(name))


_Records = Iterator[tuple[int, int, dict[str, Any]]]
_R = TypeVar("_R")


def _read(path: str | Path, build: Callable[[Path, dict[str, Any], _Records], _R]) -> _R:
    """``build(path, header, records)`` over the streamed trace; a record of a shape this
    version cannot read is a one-line :class:`TraceError`, like a file that is no trace."""
    p = Path(path)
    records = iter_trace(p)
    header = next(records)[2]
    try:
        return build(p, header, records)
    except TraceError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise TraceError(
            f"{p}: not a trace this version can read ({type(exc).__name__}: {exc})"
        ) from None


def load_trace(path: str | Path) -> TraceData:
    """Read a trace into a :class:`TraceData`.

    Raises :class:`~subsume.errors.TraceError` (one line) for a missing, empty, truncated or
    non-trace file, and for a trace whose records lack the fields ``docs/trace.md`` lists.
    A trace without an ``end`` record (cut off between lines) loads, with ``end`` None.

    The file is streamed, one line at a time, into arrays: a trace costs about half its
    size in memory once loaded (robot4), and the raw records are read again from the file
    when asked for (:attr:`TraceData.records`).
    """
    return _read(path, _build)


def _header_parts(
    p: Path, header: dict[str, Any]
) -> tuple[tuple[BehaviourInfo, ...], dict[str, Any], Arena | None]:
    """The stack, the backend's header and the arena, or a one-line error at line 1."""
    try:
        listed = header.get("behaviours", [])
        if isinstance(listed, list) and len(listed) > MAX_TRACE_BEHAVIOURS:
            raise TraceError(
                f"{p}:1: the header lists {len(listed):,} behaviours, more than the"
                f" {MAX_TRACE_BEHAVIOURS:,} a view can show"
            )
        behaviours = _behaviours(header)
        backend = header.get("backend") or {}
        arena = Arena.from_json(backend["arena"]) if backend.get("arena") else None
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise TraceError(f"{p}:1: malformed trace header ({type(exc).__name__}: {exc})") from None
    return behaviours, backend, arena


def _too_many(p: Path, names: Sequence[str]) -> None:
    if len(names) > MAX_TRACE_BEHAVIOURS:
        raise TraceError(
            f"{p}: the records name {len(names):,} behaviours, more than the"
            f" {MAX_TRACE_BEHAVIOURS:,} a view can show"
        )


def _build(
    p: Path,
    header: dict[str, Any],
    records: _Records,
    origin: float | None = None,
) -> TraceData:
    behaviours, backend, arena = _header_parts(p, header)
    config = header.get("config") or {}
    sensor_cfg = config.get("sensors") or {}
    columns = _Columns(names=[b.name for b in behaviours], sensor_names=list(sensor_cfg))
    raw_events: list[dict[str, Any]] = []
    end: dict[str, Any] | None = None
    for line, offset, rec in records:
        kind = rec["type"]
        if kind in ("it", "event"):
            problem = record_problem(rec)
            if problem is not None:
                raise TraceError(f"{p}:{line}: {problem}")
            if kind == "it":
                columns.add(offset, rec)
            else:
                raw_events.append(rec)
        elif kind == "end":
            end = rec
    names = columns.names
    _too_many(p, names)
    for j in range(len(behaviours), len(names)):
        behaviours = (*behaviours, BehaviourInfo(names[j], -(j + 1), ""))
    position = columns.position

    n = len(columns.t)
    # The start of the run: the first iteration is due one period after it. On a serial
    # run the loop's clock is the monotonic clock (1184.08 s); the views show seconds from
    # the start, as for a simulated run (where the start is 0).
    period_s = float(header.get("control_period_s") or 0.0)
    t = np.frombuffer(columns.t, dtype=np.float64)
    k = np.frombuffer(columns.k, dtype=np.int64)
    if not period_s:
        period_s = float(t[1] - t[0]) if n > 1 else 0.05
    if origin is None:
        origin = float(t[0] - k[0] * period_s) if n else 0.0
    if origin != 0.0:
        t -= origin
    winners = columns.winners
    winner_index = np.fromiter(
        (-1 if w is None else position.get(w, -1) for w in winners), dtype=np.int64, count=n
    )
    proposals = Proposals(
        names, n, columns.row_start, columns.cols, columns.codes, columns.commands
    )
    proposing = np.zeros((n, len(names)), dtype=np.bool_)
    proposing[proposals.standing] = True
    motor = np.frombuffer(columns.motor, dtype=np.float64).reshape(n, 2)
    gated = np.frombuffer(columns.gated, dtype=np.int8).astype(np.bool_)
    pose: FloatArray | None = None
    if columns.any_pose:
        pose = np.frombuffer(columns.pose, dtype=np.float64).reshape(n, 3)

    sensors = {name: s.to_array() for name, s in columns.sensors.items()}
    sensor_kinds = {
        name: str((sensor_cfg.get(name) or {}).get("kind", "unknown"))
        for name in columns.sensor_names
    }

    events = tuple(
        TraceEvent(
            t=float(e["t"]) - origin,
            kind=str(e["kind"]),
            data={key: v for key, v in e.items() if key not in ("type", "t", "kind")},
            index=int(np.searchsorted(t, float(e["t"]) - origin - 1e-9, side="left")),
        )
        for e in raw_events
    )

    lit = np.full(n, -1, dtype=np.int64)
    if arena is not None and arena.lit_lamp is not None:
        lit[:] = arena.lit_lamp
        for e in events:
            if e.kind == "bulb_reached":
                nxt = e.data.get("next")
                lit[e.index :] = -1 if nxt is None else int(nxt)

    body = config.get("body") or {}
    radius = body.get("radius_m")
    return TraceData(
        path=p,
        header=header,
        end=end,
        behaviours=behaviours,
        period_s=period_s,
        backend_type=str(backend.get("type", "unknown")),
        arena=arena,
        body_radius_m=None if radius is None else float(radius),
        k=k,
        t=t,
        pose=pose,
        winners=winners,
        moves=columns.moves,
        winner_index=winner_index,
        proposals=proposals,
        proposing=proposing,
        sensors=sensors,
        sensor_kinds=sensor_kinds,
        motor=motor,
        gated=gated,
        lit_lamp=lit,
        events=events,
        records=IterationRecords(p, columns.offsets),
        origin_s=origin,
    )


@dataclass
class TraceStats(TraceHead, _EventQueries):
    """What the summary of a run needs (``subsume explain`` without ``--at``), read from a
    trace in one pass: the memory grows with its hand-overs and events, not its length.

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
    """Read a trace's :class:`TraceStats`, with :func:`load_trace`'s one-line errors."""
    return _read(path, _stats)


def _stats(p: Path, header: dict[str, Any], records: _Records) -> TraceStats:
    behaviours, backend, arena = _header_parts(p, header)
    names = [b.name for b in behaviours]
    position = {name: j for j, name in enumerate(names)}
    period_s = float(header.get("control_period_s") or 0.0)
    raw_events: list[tuple[dict[str, Any], int]] = []
    end: dict[str, Any] | None = None
    n = gated = 0
    won: Counter[int] = Counter()
    # Stretches as (winner index, winner, first iteration, its time, the last one's time).
    runs: list[tuple[int, str | None, int, float, float]] = []
    first: tuple[float, int] | None = None
    second_t: float | None = None
    for line, _, rec in records:
        kind = rec["type"]
        if kind == "end":
            end = rec
            continue
        if kind not in ("it", "event"):
            continue
        problem = record_problem(rec)
        if problem is not None:
            raise TraceError(f"{p}:{line}: {problem}")
        if kind == "event":
            raw_events.append((rec, n))
            continue
        for name in rec.get("proposals") or {}:
            if name not in position:
                position[name] = len(names)
                names.append(name)
        t = float(rec["t"])
        k = int(rec["k"])
        if first is None:
            first = (t, k)
        elif second_t is None:
            second_t = t
        winner = rec["winner"]
        j = -1 if winner is None else position.get(winner, -1)
        won[j] += 1
        gated += bool(rec.get("gated", False))
        if runs and runs[-1][0] == j:
            runs[-1] = (*runs[-1][:4], t)
        else:
            runs.append((j, winner, n, t, t))
        n += 1
    _too_many(p, names)
    for j in range(len(behaviours), len(names)):
        behaviours = (*behaviours, BehaviourInfo(names[j], -(j + 1), ""))
    if not period_s:
        period_s = second_t - first[0] if first is not None and second_t is not None else 0.05
    # As load_trace computes them: seconds from the start of the run.
    origin = first[0] - first[1] * period_s if first is not None else 0.0
    stretches = [
        Stretch(w, a, b[2] if b is not None else n, t0 - origin, t1 - origin + period_s)
        for (_, w, a, t0, t1), b in zip(runs, [*runs[1:], None], strict=True)
    ]
    events = tuple(
        TraceEvent(
            t=float(e["t"]) - origin,
            kind=str(e["kind"]),
            data={key: v for key, v in e.items() if key not in ("type", "t", "kind")},
            index=before,
        )
        for e, before in raw_events
    )
    return TraceStats(
        path=p,
        header=header,
        end=end,
        behaviours=behaviours,
        period_s=period_s,
        backend_type=str(backend.get("type", "unknown")),
        arena=arena,
        n=n,
        t_last=runs[-1][4] - origin if runs else 0.0,
        events=events,
        origin_s=origin,
        gated_total=gated,
        won=dict(won),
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
    """The :class:`TraceWindow` at ``at_s`` (seconds from the start), in one pass that keeps
    the two iterations and the events: memory that does not grow with the run's length."""
    return _read(path, lambda p, header, records: _window(p, header, records, at_s))


def _window(
    p: Path,
    header: dict[str, Any],
    records: _Records,
    at_s: float,
) -> TraceWindow:
    period_s = float(header.get("control_period_s") or 0.0)
    if not period_s:  # never written so: as load_trace, from the first two iterations
        its = (r for _, _, r in iter_trace(p) if r.get("type") == "it")
        first, second = next(its, None), next(its, None)
        period_s = 0.05
        if first is not None and second is not None:
            period_s = float(second["t"]) - float(first["t"])
        header = {**header, "control_period_s": period_s}
    behaviours, _, _ = _header_parts(p, header)
    position = {b.name: j for j, b in enumerate(behaviours)}
    kept: list[tuple[int, int, dict[str, Any]]] = []
    events: list[tuple[int, int, dict[str, Any]]] = []
    end: tuple[int, int, dict[str, Any]] | None = None
    origin: float | None = None
    n = index = streak = 0
    last_j: int | None = None
    t_last = 0.0
    limit = at_s + 1e-9
    for line, offset, rec in records:
        kind = rec["type"]
        if kind == "end":
            end = (line, offset, rec)
            continue
        if kind not in ("it", "event"):
            continue
        problem = record_problem(rec)
        if problem is not None:
            raise TraceError(f"{p}:{line}: {problem}")
        if kind == "event":
            events.append((line, offset, rec))
            continue
        t = float(rec["t"])
        if origin is None:
            origin = t - int(rec["k"]) * period_s
        t_last = t - origin if origin != 0.0 else t
        winner = rec["winner"]
        for name in rec.get("proposals") or {}:
            position.setdefault(name, len(position))
        j = -1 if winner is None else position.get(winner, -1)
        if n == 0 or t_last <= limit:
            streak = streak + 1 if j == last_j else 1
            kept = [*kept[-1:], (line, offset, rec)]
            index = n
        last_j = j
        n += 1
    rows = sorted([*kept, *events, *([end] if end is not None else [])])
    data = _build(p, header, iter(rows), origin=origin if origin is not None else 0.0)
    end_rec = end[2] if end is not None else None
    duration = (
        float(end_rec["sim_time_s"])
        if end_rec is not None and isinstance(end_rec.get("sim_time_s"), int | float)
        else (t_last if n else 0.0)
    )
    return TraceWindow(data, index, n, streak, t_last + period_s if n else 0.0, duration)
