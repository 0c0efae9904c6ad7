"""The column stores of a loaded trace: proposals kept sparse, sensor readings flat,
the raw records read again from the file when asked for, and :class:`Columns`, which
fills them from the reader's iterations (:mod:`subsume.observe.reader`)."""

from __future__ import annotations

import bisect
import itertools
import math
import weakref
from array import array
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, overload

import numpy as np
import numpy.typing as npt
import orjson

from subsume.core import trace as _trace
from subsume.observe.reader import Command, Iteration

__all__ = ["Columns", "IterationRecords", "ProposalColumn", "Proposals", "SensorColumn"]


def parse_record(line: bytes) -> Any:
    """One line of a trace as JSON: orjson (about 4x faster), the stdlib's reading where
    orjson refuses a line (NaN, a huge number, deep nesting), so the errors stay the same."""
    try:
        return orjson.loads(line)
    except orjson.JSONDecodeError:
        return _trace.parse_record(line)


FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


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


class SensorColumn:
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
class Columns:
    """What :func:`~subsume.observe.trace_data.load_trace` keeps of the iterations while it
    streams them: numbers in typed arrays, strings interned, proposals sparse."""

    #: Behaviour names and their positions: the reader's, growing with the records.
    names: list[str]
    position: dict[str, int]
    sensor_names: list[str]
    t: array[float] = field(default_factory=lambda: array("d"))
    k: array[int] = field(default_factory=lambda: array("q"))
    offsets: array[int] = field(default_factory=lambda: array("q"))
    winners: list[str | None] = field(default_factory=list)
    winner_index: array[int] = field(default_factory=lambda: array("q"))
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
    sensors: dict[str, SensorColumn] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.sensors = {name: SensorColumn(0) for name in self.sensor_names}

    def _intern(self, s: str) -> str:
        return self.strings.setdefault(s, s)

    def add(self, r: Iteration) -> None:
        self.offsets.append(r.offset)
        self.t.append(r.t)
        self.k.append(r.k)
        self.winners.append(None if r.winner is None else self._intern(r.winner))
        self.winner_index.append(r.winner_index)
        self.moves.append(self._intern(r.move))
        self.motor.extend(r.motor)
        self.gated.append(r.gated)
        if r.pose is not None:
            self.pose.extend(r.pose)
            self.any_pose = True
        else:
            self.pose.extend((math.nan, math.nan, math.nan))
        row: list[tuple[int, int]] = []
        for name, command in r.proposals.items():
            if command is None:
                continue
            code = self.command_code.get(command)
            if code is None:
                code = self.command_code[command] = len(self.commands)
                self.commands.append(command)
            row.append((self.position[name], code))
        row.sort()
        self.cols.extend(j for j, _ in row)
        self.codes.extend(c for _, c in row)
        self.row_start.append(len(self.cols))
        readings = r.sensors
        for name in readings:
            if name not in self.sensors:
                self.sensor_names.append(name)
                self.sensors[name] = SensorColumn(len(self.t) - 1)
        for name, sensor in self.sensors.items():
            sensor.add(readings.get(name))
