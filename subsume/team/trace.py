"""The team trace: one file holding every robot's trace, each record tagged with its robot.

The writer's side (the reader's is :mod:`subsume.observe.team_trace`). The first line is
the team's header (``"type": "team"``, format ``subsume-team-trace/1``:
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
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.observe.team_trace import TAG, TEAM_TRACE_FORMAT, is_team_trace
from subsume.outputs import FileOutput

if TYPE_CHECKING:
    from subsume.team.run import TeamRun

__all__ = [
    "TEAM_TRACE_FORMAT",
    "check_team_trace_target",
    "tag_line",
    "team_header",
    "write_team_trace",
]


def tag_line(line: bytes, name: str) -> bytes:
    """A line of one robot's trace as the team trace holds it."""
    return _prefix(name) + line[1:]


def _prefix(name: str) -> bytes:
    return b'{"' + TAG.encode() + b'":' + json.dumps(name).encode("ascii") + b","


def _replaceable(path: Path) -> bool:
    try:
        return path.stat().st_size == 0 or is_team_trace(path)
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
            prefix = _prefix(member.name)
            with part.open("rb") as f:
                for line in f:
                    chunk.append(prefix + line[1:])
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
