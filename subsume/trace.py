"""JSON Lines traces of a run: a header, one line per control iteration, events, an end.

Each line is one JSON object with a ``"type"``: ``"header"`` (first line), ``"it"`` (a
control iteration), ``"event"``, and ``"end"`` (last line). See ``docs/trace.md``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import IO, Any

from subsume.errors import TraceError

__all__ = ["TRACE_FORMAT", "TraceWriter", "config_digest", "read_trace"]

TRACE_FORMAT = "subsume-trace/1"


def config_digest(config: dict[str, Any]) -> str:
    """SHA-256 of a validated robot config as JSON (the header's ``config_sha256``).

    Keys are sorted, so the digest names the configuration, not the order of the file:

    >>> config_digest({"b": 1, "a": [0.5]}) == config_digest({"a": [0.5], "b": 1})
    True
    """
    text = json.dumps(config, separators=(",", ":"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _round(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, 5)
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
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file: IO[str] | None = self.path.open("w", encoding="utf-8", newline="\n")
        self._hash = hashlib.sha256()
        self.lines = 0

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
        if self._file is not None:
            self._file.flush()
            self._file.close()
            self._file = None

    def sha256(self) -> str:
        """Digest of everything written so far."""
        return self._hash.hexdigest()


def read_trace(path: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Read a trace: its header and every following record; one-line errors if broken."""
    p = Path(path)
    try:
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
            rec = json.loads(line)
        except json.JSONDecodeError:
            if n == len(lines) and not text.endswith("\n"):
                raise TraceError(f"{p}:{n}: trace is truncated (last line incomplete)") from None
            raise TraceError(f"{p}:{n}: not a JSON line, not a subsume trace") from None
        if not isinstance(rec, dict) or "type" not in rec:
            raise TraceError(f"{p}:{n}: not a subsume trace record")
        records.append(rec)
    header = records[0]
    if header.get("type") != "header" or header.get("format") != TRACE_FORMAT:
        raise TraceError(f"{p}:1: not a subsume trace (no '{TRACE_FORMAT}' header)")
    return header, records[1:]
