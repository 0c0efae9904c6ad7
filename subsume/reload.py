"""Hot reload: ``subsume run ROBOT --realtime --watch`` follows edits of the robot file.

:func:`watch_robot_file` polls the file. A changed file is validated first, in full; when it
is valid and changes only what a running robot can take (behaviours, their params,
priorities and commitment, wires, duty rules), the runtime applies it at the next control
iteration boundary (:meth:`subsume.runtime.Runtime.request_reload`). Anything else keeps the
old stack running and prints one located line. Every attempt is a trace event: ``reload``
with the new config's ``config_sha256`` (the digest the header gives the first), or
``reload_failed`` with the file's sha256.

>>> reload_problems(config, config)  # doctest: +SKIP
[]
"""

from __future__ import annotations

import asyncio
import hashlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from subsume.config.robot import RobotConfig
from subsume.errors import ConfigError

if TYPE_CHECKING:
    from subsume.runtime import Runtime

__all__ = ["RELOADABLE", "file_digest", "reload_problems", "watch_robot_file"]

Loc = tuple[str | int, ...]
#: Top-level keys a running robot can take new values of; ``motor`` only for its duty rules.
RELOADABLE = ("description", "behaviours", "wires")
#: How often the file is looked at, seconds of the loop's clock.
POLL_S = 0.5


def file_digest(data: bytes) -> str:
    """The sha256 of a robot file's bytes: how the watcher tells an edit."""
    return hashlib.sha256(data).hexdigest()


def reload_problems(old: RobotConfig, new: RobotConfig) -> list[tuple[Loc, str]]:
    """What in ``new`` a running robot cannot take from ``old``: it needs a restart."""
    problems: list[tuple[Loc, str]] = []
    before, after = old.model_dump(mode="json"), new.model_dump(mode="json")
    for key in sorted(set(before) | set(after)):
        if key in RELOADABLE:
            continue
        a, b = before.get(key), after.get(key)
        if key == "motor" and isinstance(a, dict) and isinstance(b, dict):
            for sub in sorted(set(a) | set(b)):
                if sub != "duty" and a.get(sub) != b.get(sub):
                    problems.append(
                        (("motor", sub), f"changing motor.{sub} needs a restart of the run")
                    )
            continue
        if a != b:
            problems.append(((key,), f"changing {key} needs a restart of the run"))
    return problems


def _one_line(exc: ConfigError) -> str:
    first, rest = exc.problems[0], len(exc.problems) - 1
    return first if not rest else f"{first} (and {rest} more)"


async def watch_robot_file(
    runtime: Runtime,
    path: Path,
    *,
    poll_s: float = POLL_S,
    report: Callable[[str], None] | None = None,
) -> None:
    """Follow ``path`` for the whole run, staging each valid edit on ``runtime``."""
    from subsume.config.files import validate_robot
    from subsume.config.loader import parse_document

    say = report or (lambda line: print(line, file=sys.stderr, flush=True))
    # From the file the running config came from: an edit made since is not missed.
    last = runtime.watch_digest or _read(path)[1]
    while True:
        await asyncio.sleep(poll_s)
        data, digest = _read(path)
        if data is None or digest is None or digest == last:
            continue  # unchanged, or being replaced by an editor right now
        last = digest
        try:
            doc = parse_document(data.decode("utf-8", errors="replace"), path)
            config = validate_robot(doc)
            problems = reload_problems(runtime.config, config)
            if problems:
                raise ConfigError([doc.problem(loc, msg) for loc, msg in problems])
        except ConfigError as exc:
            line = _one_line(exc)
            say(f"subsume: reload: {line}; the old stack runs on")
            runtime.record_reload_failure(digest, line)
            continue
        runtime.request_reload(config)


def _read(path: Path) -> tuple[bytes | None, str | None]:
    try:
        data = path.read_bytes()
    except OSError:
        return None, None
    return data, file_digest(data)
