"""The team trace: one file holding every robot's trace, each record tagged with its robot.

The first line is the team's header (``"type": "team"``, format ``subsume-team-trace/1``:
the seed, the arena file, the robots in placement order). Then come each robot's records
in turn, in placement order: the very lines of a one-robot trace (``subsume-trace/1``:
header, ``it``, ``event``, ``end``), each with one key more in front, ``"@robot"``, its
robot's name. Taking a robot's lines and dropping that key gives back its own trace byte for
byte; :func:`robot_trace` does that, and every view taking ``--robot NAME`` reads it.

>>> tag_line(b'{"k":1,"type":"it"}\\n', "r1")
b'{"@robot":"r1","k":1,"type":"it"}\\n'
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.errors import TraceError, UsageError
from subsume.outputs import FileOutput

if TYPE_CHECKING:
    from subsume.team.run import TeamRun

__all__ = [
    "TEAM_TRACE_FORMAT",
    "check_team_trace_target",
    "is_team_trace",
    "robot_trace",
    "tag_line",
    "team_header",
    "write_team_trace",
]

TEAM_TRACE_FORMAT = "subsume-team-trace/1"
#: The key every robot record carries in a team trace: ``@`` sorts before every letter, so
#: the line keeps its keys sorted.
TAG = "@robot"


def tag_line(line: bytes, name: str) -> bytes:
    """A line of one robot's trace as the team trace holds it."""
    return b'{"' + TAG.encode() + b'":' + json.dumps(name).encode("ascii") + b"," + line[1:]


def _starts_team(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            first = f.readline(1 << 20)
        rec = json.loads(first)
    except (OSError, ValueError):
        return False
    return isinstance(rec, dict) and rec.get("format") == TEAM_TRACE_FORMAT


def _replaceable(path: Path) -> bool:
    try:
        return path.stat().st_size == 0 or _starts_team(path)
    except OSError:
        return False


def check_team_trace_target(
    path: Path, *, force: bool = False, inputs: Iterable[str | Path | None] = ()
) -> FileOutput:
    """Refuse a team trace's path as :func:`~subsume.core.trace.check_trace_target` does."""
    return FileOutput.check(
        path,
        what="the team trace",
        force=force,
        inputs=inputs,
        replaceable=_replaceable,
        refusal="exists and is not a subsume team trace; refusing to overwrite it",
    )


def team_header(run: TeamRun) -> dict[str, Any]:
    return {
        "type": "team",
        "format": TEAM_TRACE_FORMAT,
        "seed": run.seed,
        "arena_file": str(run.arena_file),
        "duration_s": run.duration_s,
        "robots": [m.name for m in run.members],
    }


def write_team_trace(target: Path, run: TeamRun, parts: list[Path], *, force: bool) -> str:
    """Write the team trace from each robot's own trace; returns its sha256."""
    digest = hashlib.sha256()
    output = check_team_trace_target(target, force=force, inputs=[run.arena_file])
    staged = output.open()
    try:
        head = (json.dumps(team_header(run), sort_keys=True, separators=(",", ":")) + "\n").encode()
        staged.write(head)
        digest.update(head)
        for member, part in zip(run.members, parts, strict=True):
            chunk: list[bytes] = []
            with part.open("rb") as f:
                for line in f:
                    chunk.append(tag_line(line, member.name))
                    if len(chunk) >= 1000:
                        data = b"".join(chunk)
                        staged.write(data)
                        digest.update(data)
                        chunk.clear()
            data = b"".join(chunk)
            staged.write(data)
            digest.update(data)
        staged.commit()
    except BaseException:
        staged.discard()
        raise
    return digest.hexdigest()


def is_team_trace(path: str | Path) -> bool:
    """True when ``path`` is a team trace (its first line is a team header)."""
    return _starts_team(Path(path))


def team_robots(path: str | Path) -> list[str]:
    """The robots of a team trace, in placement order."""
    with Path(path).open("rb") as f:
        header = json.loads(f.readline())
    return [str(n) for n in header.get("robots", [])]


def robot_lines(path: str | Path, name: str) -> Iterator[bytes]:
    """Robot ``name``'s own trace, line by line, as a one-robot run writes it."""
    prefix = b'{"' + TAG.encode() + b'":' + json.dumps(name).encode("ascii") + b","
    with Path(path).open("rb") as f:
        f.readline()
        for line in f:
            if line.startswith(prefix):
                yield b"{" + line[len(prefix) :]


def robot_trace(path: str | Path, name: str | None, folder: str | Path | None = None) -> Path:
    """A one-robot trace file of robot ``name`` of team trace ``path`` (in ``folder``, or a
    temporary one); the team's first robot when ``name`` is None."""
    robots = team_robots(path)
    if name is None:
        name = robots[0]
    if name not in robots:
        raise UsageError(
            f"{path}: no robot named {name} in this team (robots: {', '.join(robots)})"
        )
    where = Path(folder) if folder is not None else Path(tempfile.mkdtemp(prefix="subsume-robot-"))
    out = where / f"{name}.jsonl"
    with out.open("wb") as f:
        for line in robot_lines(path, name):
            f.write(line)
    if out.stat().st_size == 0:
        raise TraceError(f"{path}: robot {name} has no records in this team trace")
    return out
