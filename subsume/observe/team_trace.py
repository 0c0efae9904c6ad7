"""Reading a team trace (``subsume-team-trace/1``, written by ``subsume run --arena``).

Its first line is the team's header; every other line is a line of one robot's own trace
with one key more in front, ``"@robot"``: that robot's name. A robot's lines without the key
are its own one-robot trace, byte for byte, so every view reads a team trace one robot at a
time through :func:`robot_traces` (``--robot NAME``; without it, every robot in turn).

>>> strip_tag(b'{"@robot":"r1","k":1,"type":"it"}\\n')
(b'r1', b'{"k":1,"type":"it"}\\n')
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from subsume.errors import TraceError, UsageError

__all__ = [
    "TAG",
    "TEAM_TRACE_FORMAT",
    "is_team_trace",
    "robot_lines",
    "robot_traces",
    "strip_tag",
    "team_robots",
]

TEAM_TRACE_FORMAT = "subsume-team-trace/1"
#: The key every robot record carries in a team trace: ``@`` sorts before every letter, so
#: the line keeps its keys sorted.
TAG = "@robot"
_TAG_START = b'{"' + TAG.encode() + b'":"'


def is_team_trace(path: str | Path) -> bool:
    """True when ``path`` is a team trace (its first line is a team header).

    Only a regular file is opened: a FIFO or a device would block here, before the trace
    reader could refuse it.
    """
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return False
        with Path(path).open("rb") as f:
            first = f.readline(1 << 20)
        rec = json.loads(first)
    except (OSError, ValueError):
        return False
    return isinstance(rec, dict) and rec.get("format") == TEAM_TRACE_FORMAT


def team_robots(path: str | Path) -> list[str]:
    """The robots of a team trace, in placement order."""
    with Path(path).open("rb") as f:
        header = json.loads(f.readline())
    return [str(n) for n in header.get("robots", [])]


def strip_tag(line: bytes) -> tuple[bytes, bytes]:
    """``(robot name, the robot's own line)`` of one line of a team trace."""
    if not line.startswith(_TAG_START):
        raise TraceError("a team trace line without its robot")
    end = line.index(b'"', len(_TAG_START))
    return line[len(_TAG_START) : end], b"{" + line[end + 2 :]


def robot_lines(path: str | Path, name: str) -> Iterator[bytes]:
    """Robot ``name``'s own trace, line by line, as a one-robot run writes it."""
    prefix = _TAG_START + name.encode() + b'",'
    with Path(path).open("rb") as f:
        f.readline()
        for line in f:
            if line.startswith(prefix):
                yield b"{" + line[len(prefix) :]


@contextlib.contextmanager
def robot_traces(path: str | Path, robot: str | None) -> Iterator[list[tuple[str | None, Path]]]:
    """The one-robot traces a view reads: ``[(None, path)]`` for a one-robot trace (where
    ``robot`` must be None), robot ``robot``'s of a team trace, or every robot's in turn."""
    if not is_team_trace(path):
        if robot is not None:
            raise UsageError(f"{path}: --robot is for a team trace; this trace has one robot")
        yield [(None, Path(path))]
        return
    robots = team_robots(path)
    if robot is not None and robot not in robots:
        raise UsageError(
            f"{path}: no robot named {robot} in this team (robots: {', '.join(robots)})"
        )
    with tempfile.TemporaryDirectory(prefix="subsume-team-") as folder:
        out: list[tuple[str | None, Path]] = []
        for name in [robot] if robot is not None else robots:
            part = Path(folder) / f"{name}.jsonl"
            with part.open("wb") as f:
                f.writelines(robot_lines(path, name))
            out.append((name, part))
        yield out
