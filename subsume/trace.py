"""JSON Lines traces of a run: a header, one line per control iteration, events, an end.

Each line is one JSON object with a ``"type"``: ``"header"`` (first line), ``"it"`` (a
control iteration), ``"event"``, and ``"end"`` (last line). See ``docs/trace.md``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import secrets
import stat
from pathlib import Path
from typing import IO, Any

from subsume.errors import TraceError

__all__ = ["TRACE_FORMAT", "TraceWriter", "check_trace_target", "read_trace"]

TRACE_FORMAT = "subsume-trace/1"


def _round(value: Any) -> Any:
    if isinstance(value, float):
        # NaN and infinity are not JSON: a value a behaviour set by hand is written as null.
        return round(value, 5) if math.isfinite(value) else None
    if isinstance(value, tuple | list):
        return [_round(v) for v in value]
    if isinstance(value, dict):
        return {k: _round(v) for k, v in value.items()}
    return value


class TraceWriter:
    """Writes a trace line by line, each line whole (the file is flushed on close).

    Lines are written compactly with sorted keys; floats in iteration and event records are
    rounded to 5 decimals (the header is written exactly), so the same run gives the same
    bytes.

    The lines go to a temporary file beside ``path``; :meth:`publish` renames it into place
    (the runtime does so once the run has started recording), so a run that never started
    leaves ``path`` as it was. An existing ``path`` that is not a regular file, or that holds
    something other than a trace, is refused with :class:`TraceError` unless ``force``.
    """

    def __init__(self, path: str | Path, *, force: bool = False) -> None:
        self.path = Path(path)
        check_trace_target(self.path, force=force)
        self._tmp = self.path.with_name(f".{self.path.name}.{secrets.token_hex(4)}.tmp")
        try:
            # os.open with 0o666 gives the file the mode a plain open() would (umask applied).
            fd = os.open(self._tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except OSError as exc:
            raise TraceError(f"{self.path}: cannot write the trace here ({exc.strerror})") from None
        self._file: IO[str] | None = os.fdopen(fd, "w", encoding="utf-8", newline="\n")
        self._hash = hashlib.sha256()
        self._published = False
        self.lines = 0

    @property
    def published(self) -> bool:
        """True once the trace is at :attr:`path` (see :meth:`publish`)."""
        return self._published

    def publish(self) -> None:
        """Move the trace into place at :attr:`path`; later lines go on to the same file."""
        if self._published or self._file is None:
            return
        self._file.flush()
        os.replace(self._tmp, self.path)
        self._published = True

    def write(self, record: dict[str, Any], *, exact: bool = False) -> None:
        """Append one record; ``exact`` keeps floats unrounded (for the header)."""
        if self._file is None:
            return
        data = record if exact else _round(record)
        line = json.dumps(data, separators=(",", ":"), sort_keys=True) + "\n"
        self._file.write(line)
        self._hash.update(line.encode())
        self.lines += 1

    def close(self) -> None:
        """Flush and close; a trace not yet published is published now."""
        if self._file is not None:
            self._file.flush()
            self.publish()
            self._file.close()
            self._file = None

    def discard(self) -> None:
        """Close and remove a trace that was never published: :attr:`path` stays untouched."""
        if self._file is not None:
            self._file.close()
            self._file = None
        if not self._published:
            with contextlib.suppress(FileNotFoundError):
                self._tmp.unlink()

    def sha256(self) -> str:
        """Digest of everything written so far."""
        return self._hash.hexdigest()


#: The most of an existing file's first line read to tell whether it is a trace header.
HEADER_PROBE_BYTES = 16 * 1024 * 1024


def check_trace_target(path: Path, *, force: bool = False) -> None:
    """Refuse to write a trace over a special file, or over a file that is not a trace.

    An empty file or one whose first line is a subsume trace header may be replaced;
    anything else needs ``force`` (``--force`` on the command line).
    """
    try:
        st = path.stat()
    except FileNotFoundError:
        return
    except OSError as exc:
        raise TraceError(f"{path}: cannot write the trace here ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise TraceError(f"{path}: not a regular file; give a file path for the trace")
    if force or st.st_size == 0 or _starts_with_header(path):
        return
    raise TraceError(
        f"{path}: exists and is not a subsume trace; refusing to overwrite it"
        " (choose another path, or add --force)"
    )


def _starts_with_header(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            first = f.readline(HEADER_PROBE_BYTES)
        rec = json.loads(first)
    except (OSError, ValueError, RecursionError):
        return False
    return (
        isinstance(rec, dict) and rec.get("type") == "header" and rec.get("format") == TRACE_FORMAT
    )


def _not_finite(name: str) -> Any:
    raise ValueError(f"{name} is not a finite number")


def read_trace(path: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Read a trace: its header and every following record; one-line errors if broken."""
    p = Path(path)
    try:
        if not stat.S_ISREG(p.stat().st_mode):  # a FIFO would block, /dev/zero never end
            raise TraceError(f"{p}: not a regular file, not a subsume trace")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TraceError(f"{p}: no such trace file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TraceError(f"{p}: cannot read trace ({exc})") from None
    lines = text.splitlines()
    if not lines:
        raise TraceError(f"{p}: empty file, not a subsume trace")
    records: list[dict[str, Any]] = []
    for n, line in enumerate(lines, start=1):
        try:
            rec = json.loads(line, parse_constant=_not_finite)
        except json.JSONDecodeError:
            if n == len(lines) and not text.endswith("\n"):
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
        records.append(rec)
    header = records[0]
    if header.get("type") != "header" or header.get("format") != TRACE_FORMAT:
        raise TraceError(f"{p}:1: not a subsume trace (no '{TRACE_FORMAT}' header)")
    return header, records[1:]
