"""JSON Lines traces of a run: a header, one line per control iteration, events, an end.

Each line is one JSON object with a ``"type"``: ``"header"`` (first line), ``"it"`` (a
control iteration), ``"event"``, and ``"end"`` (last line). See ``docs/trace.md``.

The records' fields are defined once, here, as :class:`HeaderRecord`, :class:`IterationRecord`,
:class:`EventRecord` and :class:`EndRecord`: the runtime builds its records as these types
(so the type checker holds the writer to them) and :func:`record_problem`, which every
reader uses, checks a record read back against the same definitions.
"""

from __future__ import annotations

import hashlib
import json
import math
import stat
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any, Protocol, TypedDict

from subsume.errors import TraceError
from subsume.outputs import FileOutput, OutputError

__all__ = [
    "RECORD_TYPES",
    "TRACE_FORMAT",
    "EndRecord",
    "EventRecord",
    "HeaderRecord",
    "IterationRecord",
    "TraceWriter",
    "check_trace_target",
    "config_digest",
    "iter_trace",
    "parse_record",
    "read_trace",
    "record_problem",
]

TRACE_FORMAT = "subsume-trace/1"


class _HeaderRequired(TypedDict):
    type: str
    format: str
    seed: int
    robot: str
    config: dict[str, Any]
    behaviours: list[dict[str, Any]]
    control_period_s: float
    backend: dict[str, Any]
    versions: dict[str, str]


class HeaderRecord(_HeaderRequired, total=False):
    """The first line: what ran (the robot file as validated, the arena as placed), how."""

    config_sha256: str
    duration_s: float | None
    robot_file: str
    arena_file: str
    port: str


class IterationRecord(TypedDict):
    """One control iteration: who proposed what, who won, what reached the motors."""

    type: str
    k: int
    t: float
    pose: list[float] | None
    sensors: dict[str, Any]
    proposals: dict[str, Any]
    winner: str | None
    move: str
    motor: list[float]
    gated: bool


class WiredIterationRecord(IterationRecord):
    """An iteration under wired arbitration: also which wire or commitment decided it."""

    arb: Any


class EventRecord(TypedDict):
    """Something that happened; the event's own data are further fields."""

    type: str
    t: float
    kind: str


class _EndRequired(TypedDict):
    type: str
    seed: int
    sim_time_s: float
    iterations: int
    metrics: dict[str, Any]
    control_share: dict[str, float]
    failures: dict[str, str]
    stopped_by: str


class EndRecord(_EndRequired, total=False):
    """The last line: ``RunResult.to_json()`` less its wall-clock and trace fields."""


#: Each record type's definition, by its ``type``.
RECORD_TYPES: dict[str, type[Any]] = {
    "header": HeaderRecord,
    "it": IterationRecord,
    "event": EventRecord,
    "end": EndRecord,
}


def record_problem(record: dict[str, Any]) -> str | None:
    """What is wrong with a record read back, against its definition; None when nothing.

    >>> record_problem({"type": "event", "t": 1.0})
    'event record without kind'
    """
    kind = record.get("type")
    schema = RECORD_TYPES.get(kind) if isinstance(kind, str) else None
    if schema is None:
        return f"a record of unknown type {kind!r}"
    missing = sorted(schema.__required_keys__ - record.keys())
    if missing:
        name = "iteration" if kind == "it" else str(kind)
        return f"{name} record without {', '.join(missing)}"
    return None


#: The stdlib encoder that defines a trace's bytes: ``json.dumps(..., separators=(",", ":"),
#: sort_keys=True)``, built once (``dumps`` with such arguments builds one per call). The
#: records are trees built here and in the runtime, never cyclic: no cycle check.
_encode_strict = json.JSONEncoder(
    separators=(",", ":"), sort_keys=True, check_circular=False, allow_nan=False
).encode
#: Lines kept in memory before they go to the file (and the digest) in one write: one
#: ``write`` and one ``sha256.update`` per batch instead of per line. About 30 KiB of robot4.
_BATCH_LINES = 100


def _encode(record: Mapping[str, Any]) -> str:
    try:
        return _encode_strict(record)
    except ValueError:
        # NaN or infinity somewhere (a value a behaviour set by hand): not JSON, so null.
        return _encode_strict(_finite(record))


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, tuple | list):
        return [_finite(v) for v in value]
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    return value


def _encode_bytes(record: Mapping[str, Any]) -> bytes:
    # ensure_ascii (the default) makes every line ASCII, so its UTF-8 is its ASCII.
    return _encode(record).encode("ascii")


def config_digest(config: dict[str, Any]) -> str:
    """SHA-256 of a validated robot config as JSON (the header's ``config_sha256``).

    Keys are sorted, so the digest names the configuration, not the order of the file:

    >>> config_digest({"b": 1, "a": [0.5]}) == config_digest({"a": [0.5], "b": 1})
    True
    """
    text = json.dumps(config, separators=(",", ":"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _round(value: Any) -> Any:
    cls = type(value)
    if cls is float:
        return round(value, 5) if math.isfinite(value) else None
    if cls is str or cls is int or cls is bool or value is None:
        return value
    if isinstance(value, float):
        # NaN and infinity are not JSON: a value a behaviour set by hand is written as null.
        return round(value, 5) if math.isfinite(value) else None
    if isinstance(value, tuple | list):
        return [_round(v) for v in value]
    if isinstance(value, dict):
        return {k: _round(v) for k, v in value.items()}
    return value


#: The most floats a writer keeps rounded (see :class:`_Rounded`): about 340 KiB when full.
_ROUNDED_MAX = 4096


class _Rounded(dict[float, float]):
    """``round(x, 5)`` of each float seen, by the float: a lookup costs a sixth of a round.

    Sensor readings come from ADC counts and powers from the move table, so a run's values
    repeat (robot4: light, range and motor, 8 of the 12 floats an iteration rounds). Only
    floats may be looked up (an ``int`` or ``bool`` equal to a cached float would get the
    float back), and a zero is never kept: ``0.0 == -0.0``, yet each has its own bytes.
    Full, it starts again (a run whose values do not repeat pays a lookup per value).
    """

    __slots__ = ()

    def __missing__(self, x: float) -> float:
        r = round(x, 5)
        if x:
            if len(self) >= _ROUNDED_MAX:
                self.clear()
            self[x] = r
        return r


class HasValue(Protocol):
    """What an ``it`` record reads of a sensor signal."""

    @property
    def value(self) -> Any: ...


class HasProposal(Protocol):
    """What an ``it`` record reads of a behaviour."""

    @property
    def name(self) -> str: ...

    @property
    def proposal(self) -> Any: ...


class TraceWriter:
    """Writes a trace line by line, each line whole (the file is flushed on close).

    Lines are written compactly with sorted keys; floats in iteration and event records are
    rounded to 5 decimals (the header is written exactly), so the same run gives the same
    bytes. Lines go to the file in batches; :meth:`close` and :meth:`sha256` write the rest.

    The lines go to a temporary file beside ``path``, renamed into place by :meth:`close` once
    the trace is whole (see :mod:`subsume.outputs`): a run that never started, or one whose
    writing failed (a full disk), leaves ``path`` as it was and no temporary behind. At a
    path that held nothing, :meth:`publish` puts the trace in place as soon as the run starts
    recording, to grow there (nothing can be lost; a failure removes it again). An
    existing ``path`` that is not a regular file, or that holds something other than a
    trace, is refused with :class:`~subsume.outputs.OutputError` unless ``force``.
    """

    def __init__(self, path: str | Path, *, force: bool = False) -> None:
        self.path = Path(path)
        self._staged = check_trace_target(self.path, force=force).open()
        self._file: IO[bytes] | None = self._staged.file
        self._hash = hashlib.sha256()
        self._pending: list[bytes] = []
        self._rounded = _Rounded()
        self._published = False
        self.lines = 0

    @property
    def published(self) -> bool:
        """True once the trace is at :attr:`path` (see :meth:`publish`)."""
        return self._published

    def publish(self) -> None:
        """The run has started recording: at a path that held nothing, the trace takes it
        now and grows there; over an earlier file it waits for :meth:`close`, so that a
        failure later (a full disk) cannot leave a cut-off trace in place of a whole one."""
        if self._file is None or self._published:
            return
        self._flush_pending()
        self._published = self._staged.place_early()

    def write(self, record: Mapping[str, Any], *, exact: bool = False) -> None:
        """Append one record; ``exact`` keeps floats unrounded (for the header)."""
        if self._file is None:
            return
        self._append(_encode_bytes(record if exact else _round(record)))

    def write_iteration(
        self,
        k: int,
        t: float,
        pose: tuple[float, ...] | None,
        sensors: Iterable[tuple[str, HasValue]],
        behaviours: Iterable[HasProposal],
        winner: str | None,
        move: str,
        motor: tuple[float, float],
        gated: bool,
        notes: Mapping[str, Any] | None = None,
    ) -> None:
        """Append one ``it`` record (see docs/trace.md); the same bytes as :meth:`write`.

        ``sensors`` are ``(name, signal)`` pairs, and the record holds each signal's
        ``value``; ``behaviours`` give their ``name`` and standing ``proposal``. ``notes``
        are further fields (wired arbitration's ``arb``).
        """
        if self._file is None:
            return
        rounded = self._rounded
        values = {}
        for n, sig in sensors:
            v = sig.value
            cls = type(v)
            if cls is tuple:
                v = [rounded[x] if type(x) is float else _round(x) for x in v]
            elif cls is float:
                v = rounded[v]
            elif v is not None and cls is not int:
                v = _round(v)
            values[n] = v
        props = {}
        for b in behaviours:
            v = b.proposal
            if v is not None and type(v) is not str:
                v = _round(v)
            props[b.name] = v
        if pose is None:
            at = None
        elif len(pose) == 3:  # (x, y, heading): a list display, without a comprehension's call
            x, y, heading = pose
            at = [round(x, 5), round(y, 5), round(heading, 5)]
        else:
            at = [round(x, 5) for x in pose]
        record: IterationRecord = {
            "gated": gated,
            "k": k,
            "motor": [
                rounded[left] if type(left := motor[0]) is float else round(left, 5),
                rounded[right] if type(right := motor[1]) is float else round(right, 5),
            ],
            "move": move,
            "pose": at,
            "proposals": props,
            "sensors": values,
            "t": round(t, 5),
            "type": "it",
            "winner": winner,
        }
        if notes is not None:
            # Rare (wired robots only): the stdlib encoder, without the fast path's checks.
            self._append(_encode_bytes({**record, **_round(notes)}))
            return
        line = _encode_bytes(record)
        pending = self._pending
        pending.append(line)
        self.lines += 1
        if len(pending) >= _BATCH_LINES:
            self._flush_pending()

    def _append(self, line: bytes) -> None:
        pending = self._pending
        pending.append(line)
        self.lines += 1
        if len(pending) >= _BATCH_LINES:
            self._flush_pending()

    def _flush_pending(self) -> None:
        if not self._pending:
            return
        self._pending.append(b"")
        chunk = b"\n".join(self._pending)
        self._pending.clear()
        if self._file is not None:
            # A failed write (a full disk) drops the temporary file and ends the trace here,
            # with one error naming the path; the path keeps what it had.
            try:
                self._staged.write(chunk)
            except OutputError:
                self._file = None
                raise
        self._hash.update(chunk)

    def close(self) -> None:
        """Write what is pending, close, and move the whole trace into place at :attr:`path`."""
        if self._file is not None:
            try:
                self._flush_pending()
            finally:
                self._file = None
            self._staged.commit()
            self._published = True

    def discard(self) -> None:
        """Close and remove a trace that was never published: :attr:`path` stays untouched."""
        self._pending.clear()
        self._file = None
        self._staged.discard()

    def sha256(self) -> str:
        """Digest of everything written so far."""
        self._flush_pending()
        return self._hash.hexdigest()


#: The most of an existing file's first line read to tell whether it is a trace header.
HEADER_PROBE_BYTES = 16 * 1024 * 1024


def check_trace_target(
    path: Path, *, force: bool = False, inputs: Iterable[str | Path | None] = ()
) -> FileOutput:
    """Refuse to write a trace over a special file, or over a file that is not a trace.

    An empty file or one whose first line is a subsume trace header may be replaced;
    anything else needs ``force`` (``--force`` on the command line). The rest of the policy
    (the folder, symbolic links, never one of ``inputs``) is
    :class:`subsume.outputs.FileOutput`'s.
    """
    return FileOutput.check(
        path,
        what="the trace",
        force=force,
        inputs=inputs,
        replaceable=_replaceable,
        refusal="exists and is not a subsume trace; refusing to overwrite it",
    )


def _replaceable(path: Path) -> bool:
    try:
        empty = path.stat().st_size == 0
    except OSError:
        return False
    return empty or _starts_with_header(path)


def _starts_with_header(path: Path) -> bool:
    """True when the first line is a trace record: a header, or (for a file another
    writer of this module left headerless) any record type a trace holds."""
    try:
        with path.open("rb") as f:
            first = f.readline(HEADER_PROBE_BYTES)
        rec = json.loads(first)
    except (OSError, ValueError, RecursionError):
        return False
    if not isinstance(rec, dict):
        return False
    if rec.get("type") == "header":
        return rec.get("format") == TRACE_FORMAT
    return rec.get("type") in ("it", "event", "end")


def _not_finite(name: str) -> Any:
    raise ValueError(f"{name} is not a finite number")


def parse_record(line: bytes) -> Any:
    """One line of a trace as JSON (the stdlib's reading: a NaN or an infinity is refused).

    The views read through :func:`subsume.observe.columns.parse_record`, orjson's faster
    reading with this one where orjson refuses a line, so the errors stay the same."""
    return json.loads(line.decode("utf-8"), parse_constant=_not_finite)


def iter_trace(path: str | Path) -> Iterator[tuple[int, int, dict[str, Any]]]:
    """Stream a trace: ``(line number, byte offset, record)`` for each line, header first.

    One line is held at a time, so the memory does not grow with the trace. The errors are
    :func:`read_trace`'s, raised when the bad line is reached (a missing file, or one that
    is not a trace, at the first ``next``).
    """
    p = Path(path)
    try:
        if not stat.S_ISREG(p.stat().st_mode):  # a FIFO would block, /dev/zero never end
            raise TraceError(f"{p}: not a regular file, not a subsume trace")
        f = p.open("rb")
    except FileNotFoundError:
        raise TraceError(f"{p}: no such trace file") from None
    except OSError as exc:
        raise TraceError(f"{p}: cannot read trace ({exc})") from None
    with f:
        offset = 0
        n = 0
        try:
            for n, line in enumerate(f, start=1):
                yield n, offset, _record(p, n, line)
                offset += len(line)
        except OSError as exc:
            raise TraceError(f"{p}: cannot read trace ({exc})") from None
    if n == 0:
        raise TraceError(f"{p}: empty file, not a subsume trace")


def _record(p: Path, n: int, line: bytes) -> dict[str, Any]:
    try:
        rec = parse_record(line)
    except UnicodeDecodeError as exc:
        raise TraceError(f"{p}: cannot read trace ({exc})") from None
    except json.JSONDecodeError:
        if not line.endswith(b"\n"):
            raise TraceError(f"{p}:{n}: trace is truncated (last line incomplete)") from None
        raise TraceError(f"{p}:{n}: not a JSON line, not a subsume trace") from None
    except ValueError:  # NaN or Infinity: the writer never writes them
        raise TraceError(f"{p}:{n}: a number that is not finite, not a subsume trace") from None
    except RecursionError:
        raise TraceError(f"{p}:{n}: nested too deep, not a subsume trace") from None
    if not isinstance(rec, dict) or "type" not in rec:
        raise TraceError(f"{p}:{n}: not a subsume trace record")
    t = rec.get("t", 0.0)
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        raise TraceError(f"{p}:{n}: its time 't' is not a finite number ({t!r})")
    if n == 1 and (rec.get("type") != "header" or rec.get("format") != TRACE_FORMAT):
        raise TraceError(f"{p}:1: not a subsume trace (no '{TRACE_FORMAT}' header)")
    return rec


def read_trace(path: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Read a trace: its header and every following record; one-line errors if broken.

    The whole trace in memory, as dicts (several times the file): the views stream it with
    :func:`iter_trace` instead.
    """
    records = iter_trace(path)
    header = next(records)[2]
    return header, [rec for _, _, rec in records]
