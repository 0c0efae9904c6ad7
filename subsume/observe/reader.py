"""One pass over a trace: every record parsed and checked once, handed on typed, to folds.

:class:`TraceReader` streams a ``subsume-trace/1`` file (see ``docs/trace.md``) with
:func:`subsume.core.trace.iter_trace`. It reads the header into a :class:`Head`, checks each
record against what the views rely on (a bad field is one located line,
``TRACE:LINE: field: message``), and yields :class:`Iteration`, :class:`Event` and
:class:`End` records, their times in seconds from the run's start. What a command needs
of a trace is a :class:`Fold`: it takes the records one by one and gives its result at the
end; :func:`read` runs several folds over one pass, so a trace is read once, and memory
follows what the folds keep, not the trace's length.

>>> class Count:
...     def start(self, head: Head) -> None: self.n = 0
...     def add(self, record: Record) -> None: self.n += isinstance(record, Iteration)
...     def finish(self) -> int: return self.n
>>> read("/tmp/t.jsonl", Count())  # doctest: +SKIP
600
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, NoReturn, Protocol, TypeVar, overload

from subsume.core.trace import RECORD_TYPES, iter_trace, record_problem
from subsume.errors import TraceError
from subsume.schema.placed import PlacedArena

__all__ = [
    "MAX_TIME_S",
    "MAX_TRACE_BEHAVIOURS",
    "BehaviourInfo",
    "Command",
    "End",
    "Event",
    "Fold",
    "Head",
    "Iteration",
    "Record",
    "TraceReader",
    "header_seed",
    "read",
]

#: A proposal as written in a trace: a move name or ``[left, right]`` powers.
Command = str | tuple[float, float]

#: Most behaviours a trace may name. Each view draws, lists or explains every layer at
#: every iteration it shows; a header of 100,000 (what no robot file that ``check`` passes
#: in reasonable time declares) made explain, plot and view run for minutes.
MAX_TRACE_BEHAVIOURS = 1_000
#: Largest time a record may give, either side of zero (about 31,700 years): a serial
#: run's clock is the host's monotonic clock, far below it; times of 1e308 overflowed.
MAX_TIME_S = 1e12
#: Largest iteration number ``k``: integers a float time still tells apart.
MAX_K = 2**53
#: The seeds a header can give exactly: JSON integers past 64 bits read back as floats
#: (orjson), a seed that would place another arena and run another run.
SEEDS = range(-(2**63), 2**64)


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


class Iteration(NamedTuple):
    """An ``it`` record, checked: one control iteration (a tuple: made once a record)."""

    line: int
    #: Byte offset of the record's line in the file (to read it again).
    offset: int
    k: int
    #: Seconds from the run's start (:attr:`Head.origin_s`).
    t: float
    winner: str | None
    #: The winner's index in :attr:`Head.names`; -1 when nobody proposed.
    winner_index: int
    move: str
    motor: tuple[float, float]
    gated: bool
    #: ``x_m, y_m, heading_rad`` (NaN where the record has null), or None.
    pose: tuple[float, float, float] | None
    #: Each behaviour's standing proposal, by name, as the record lists them.
    proposals: dict[str, Command | None]
    #: Each signal's reading: a number, a list of numbers, or None.
    sensors: dict[str, Any]


class Event(NamedTuple):
    """An ``event`` record: its time (from the start), kind, and the rest of its fields."""

    line: int
    t: float
    kind: str
    data: dict[str, Any]
    #: Iterations before it in the file.
    before: int


@dataclass(frozen=True, slots=True)
class End:
    """The ``end`` record, as written."""

    line: int
    record: dict[str, Any]


Record = Iteration | Event | End


@dataclass
class Head:
    """What the header says, and where the run's clock started.

    :attr:`names` and :attr:`position` grow while the trace is read when its records name
    a behaviour the header does not (which ``subsume run`` never writes).
    """

    path: Path
    #: The header record as written.
    header: dict[str, Any]
    #: The stack the header lists, highest priority first.
    listed: tuple[BehaviourInfo, ...]
    #: The backend's header (``backend``), and the arena of a simulated run.
    backend: dict[str, Any]
    arena: PlacedArena | None
    #: Seconds between control iterations (the header's, or the first two iterations').
    period_s: float
    #: Where the run's clock stood at its start: records' times are seconds from then
    #: (0 for a simulated run; the monotonic clock on serial).
    origin_s: float
    names: list[str] = field(default_factory=list)
    position: dict[str, int] = field(default_factory=dict)

    @property
    def backend_type(self) -> str:
        """``sim``, ``serial``, ``fake`` or ``firmware``."""
        return str(self.backend.get("type", "unknown"))

    @property
    def behaviours(self) -> tuple[BehaviourInfo, ...]:
        """The stack, then any layer only the records name (below all, in order met)."""
        extra = self.names[len(self.listed) :]
        return (
            *self.listed,
            *(BehaviourInfo(n, -(len(self.listed) + j + 1), "") for j, n in enumerate(extra)),
        )


_R = TypeVar("_R")
_R_co = TypeVar("_R_co", covariant=True)
_S = TypeVar("_S")


class Fold(Protocol[_R_co]):
    """Something that reads a trace record by record: what a command needs of a trace."""

    def start(self, head: Head) -> None:
        """Called once, before the first record."""

    def add(self, record: Record) -> None:
        """Called for each record, in file order."""

    def finish(self) -> _R_co:
        """The result, once every record has been added."""
        ...


@overload
def read(path: str | Path, fold: Fold[_R], /) -> _R: ...
@overload
def read(path: str | Path, fold: Fold[_R], other: Fold[_S], /) -> tuple[_R, _S]: ...
def read(path: str | Path, *folds: Fold[Any]) -> Any:
    """Run ``folds`` over one pass of the trace at ``path``: one result, or a tuple of them.

    Raises :class:`~subsume.errors.TraceError` (one line) for a missing, empty, truncated or
    non-trace file, and for a record that does not read as ``docs/trace.md`` defines it.
    """
    reader = TraceReader(path)
    try:
        for f in folds:
            f.start(reader.head)
        if len(folds) == 1:  # the usual case, without a loop per record
            add = folds[0].add
            for record in reader:
                add(record)
        else:
            for record in reader:
                for f in folds:
                    f.add(record)
        results = [f.finish() for f in folds]
    except TraceError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        # What the checks let through and a fold still cannot use: never a traceback.
        raise TraceError(
            f"{reader.path}: not a trace this version can read ({type(exc).__name__}: {exc})"
        ) from None
    return results[0] if len(results) == 1 else tuple(results)


class TraceReader:
    """The records of one trace, checked and typed, for one pass (see :func:`read`).

    The header is read when the reader is made (:attr:`head`); so is the first iteration
    (and, in a header without ``control_period_s``, the second), to know when the run began.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = p = Path(path)
        self._lines = iter_trace(p)
        header = next(self._lines)[2]
        listed, backend, arena = _header_parts(p, header)
        period = header.get("control_period_s") or 0.0
        if type(period) not in _NUMBER or not 0 <= period <= MAX_TIME_S:
            raise TraceError(f"{p}:1: control_period_s: not a period in seconds ({period!r})")
        self._n = 0
        names = [b.name for b in listed]
        self.head = Head(
            p,
            header,
            listed,
            backend,
            arena,
            float(period),
            0.0,
            names,
            {n: j for j, n in enumerate(names)},
        )
        # Read up to the first iteration (the second when the header has no period): the
        # start of the run is one period before the first. What came before is kept.
        self._ahead: list[Record] = []
        first: Iteration | None = None
        for line, offset, rec in self._lines:
            record = self._check(line, offset, rec)
            if record is None:
                continue
            self._ahead.append(record)
            if isinstance(record, Iteration):
                if first is None:
                    first = record
                    if self.head.period_s:
                        break
                else:
                    self.head.period_s = record.t - first.t
                    break
        if not self.head.period_s:
            self.head.period_s = 0.05
        if first is not None:
            self.head.origin_s = origin = first.t - first.k * self.head.period_s
            if origin != 0.0:
                self._ahead = [_shifted(r, origin) for r in self._ahead]

    def __iter__(self) -> Iterator[Record]:
        yield from self._ahead
        self._ahead = []
        origin = self.head.origin_s
        for line, offset, rec in self._lines:
            record = self._check(line, offset, rec)
            if record is None:
                continue
            yield record if origin == 0.0 else _shifted(record, origin)

    def _check(self, line: int, offset: int, rec: dict[str, Any]) -> Record | None:
        kind = rec["type"]
        if kind == "end":
            return End(line, rec)
        if kind not in ("it", "event"):
            return None  # a record type added later: not what any view reads
        if not _REQUIRED[kind] <= rec.keys():
            raise TraceError(f"{self.path}:{line}: {record_problem(rec)}")
        t = rec["t"]  # iter_trace checked it is a finite number
        if not -MAX_TIME_S <= t <= MAX_TIME_S:
            self._bad(line, "t", f"{t:g} s is not a time of a run (at most {MAX_TIME_S:g} s)")
        if kind == "event":
            event_kind = rec["kind"]
            if not isinstance(event_kind, str):
                self._bad(line, "kind", f"not an event name ({event_kind!r})")
            data = {key: v for key, v in rec.items() if key not in ("type", "t", "kind")}
            return Event(line, float(t), event_kind, data, self._n)
        self._n += 1
        return self._iteration(line, offset, rec, float(t))

    def _iteration(self, line: int, offset: int, rec: dict[str, Any], t: float) -> Iteration:
        # Checked by exact type (what JSON reads back as), over lists in C where it can be
        # (issuperset of map(type, ...)): this runs for every record of every trace read.
        k = rec["k"]
        if type(k) is not int or not 0 <= k <= MAX_K:
            self._bad(line, "k", f"not an iteration number ({k!r})")
        proposals = rec["proposals"] or {}
        if type(proposals) is not dict:
            self._bad(line, "proposals", f"not a mapping of behaviour to proposal ({proposals!r})")
        position, names = self.head.position, self.head.names
        commands: dict[str, Command | None] = proposals  # as read, unless powers need tuples
        for name, value in proposals.items():
            if value is not None and type(value) is not str:
                if not (type(value) is list and len(value) == 2) or not _NUMBER.issuperset(
                    map(type, value)
                ):
                    self._bad(line, f"proposals.{name}", f"not a move or two powers ({value!r})")
                if commands is proposals:
                    commands = dict(proposals)
                commands[name] = (float(value[0]), float(value[1]))
            if name not in position:  # a behaviour not in the header (run never writes it)
                if len(names) >= MAX_TRACE_BEHAVIOURS:
                    raise TraceError(
                        f"{self.path}:{line}: proposals: the records name more than the"
                        f" {MAX_TRACE_BEHAVIOURS:,} behaviours a view can show"
                    )
                position[name] = len(names)
                names.append(name)
        winner = rec["winner"]
        if winner is not None and (type(winner) is not str or winner not in position):
            self._bad(line, "winner", f"{winner!r} is not a behaviour of this trace")
        motor = rec["motor"]
        if type(motor) is not list or len(motor) != 2 or not _NUMBER.issuperset(map(type, motor)):
            self._bad(line, "motor", f"not two powers ({motor!r})")
        pose = rec["pose"]
        if pose is not None and (
            type(pose) is not list or len(pose) != 3 or not _COORDINATE.issuperset(map(type, pose))
        ):
            self._bad(line, "pose", f"not x, y and heading ({pose!r})")
        sensors = rec["sensors"] or {}
        if type(sensors) is not dict:
            self._bad(line, "sensors", f"not a mapping of signal to reading ({sensors!r})")
        for name, value in sensors.items():
            kind = type(value)
            if kind not in _READING and not (
                kind is list and _READING.issuperset(map(type, value))
            ):
                self._bad(line, f"sensors.{name}", f"not a reading ({value!r})")
        return Iteration(
            line,
            offset,
            k,
            t,
            winner,
            -1 if winner is None else position[winner],
            str(rec["move"]),
            (float(motor[0]), float(motor[1])),
            bool(rec["gated"]),
            None
            if pose is None
            else (float(pose[0]), float(pose[1]), float(pose[2]))
            if None not in pose
            else (_float(pose[0]), _float(pose[1]), _float(pose[2])),
            commands,
            sensors,
        )

    def _bad(self, line: int, where: str, message: str) -> NoReturn:
        raise TraceError(f"{self.path}:{line}: {where}: {message}")


#: The fields each record type must have (:data:`subsume.core.trace.RECORD_TYPES`).
_REQUIRED = {kind: RECORD_TYPES[kind].__required_keys__ for kind in ("it", "event")}
#: The types a number, a coordinate (null: unknown) and a reading (a switch's may be a
#: boolean) read back as from JSON.
_NUMBER = frozenset({int, float})
_COORDINATE = frozenset({int, float, type(None)})
_READING = frozenset({int, float, bool, type(None)})


def _shifted(record: Record, origin: float) -> Record:
    """The record with its time from the run's start (a serial run's clock is monotonic)."""
    return record if isinstance(record, End) else record._replace(t=record.t - origin)


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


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


def header_seed(path: Path, header: dict[str, Any]) -> int:
    """The header's ``seed``, or a one-line error at line 1 when it cannot be the run's."""
    seed = header.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed not in SEEDS:
        raise TraceError(
            f"{path}:1: seed: {seed!r} is not a seed this version reads back exactly"
            " (an integer from -2**63 to 2**64 - 1); record the run again with a smaller --seed"
        )
    return seed


def _header_parts(
    p: Path, header: dict[str, Any]
) -> tuple[tuple[BehaviourInfo, ...], dict[str, Any], PlacedArena | None]:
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
        arena = PlacedArena.from_json(backend["arena"]) if backend.get("arena") else None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise TraceError(f"{p}:1: malformed trace header ({type(exc).__name__}: {exc})") from None
    return behaviours, backend, arena
