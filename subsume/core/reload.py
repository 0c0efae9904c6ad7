"""Hot reload: ``subsume run ROBOT --realtime --watch`` follows edits of the robot file.

:func:`watch_robot_file` polls the file. A changed file is validated first, in full; when it
is valid and changes only what a running robot can take (behaviours, their params,
priorities and commitment, wires, duty rules), the runtime applies it at the next control
iteration boundary (:func:`apply_reload`). Anything else keeps the old stack running and
prints one located line. Every attempt is a trace event: ``reload``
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
from typing import Protocol

from subsume.core.backend import BackendEvent
from subsume.core.behaviour import Behaviour
from subsume.core.signals import SignalBus
from subsume.core.stack import build_stack
from subsume.errors import ConfigError
from subsume.schema.robot import RobotConfig

__all__ = [
    "RELOADABLE",
    "Reloadable",
    "Watched",
    "apply_reload",
    "file_digest",
    "reload_problems",
    "watch_robot_file",
]

Loc = tuple[str | int, ...]
#: Top-level keys a running robot can take new values of; ``motor`` only for its duty rules.
RELOADABLE = ("description", "behaviours", "wires")
#: How often the file is looked at, seconds of the loop's clock.
POLL_S = 0.5


class Layers(Protocol):
    """Starts and stops the task of a layer (the run's supervisor)."""

    def start(self, b: Behaviour) -> None: ...

    def stop(self, b: Behaviour, *, release: bool = True) -> None: ...


class Reloadable(Protocol):
    """The run's side of a reload: what :func:`apply_reload` reads and asks of it."""

    config: RobotConfig
    behaviours: list[Behaviour]
    bus: SignalBus
    seed: int

    @property
    def supervisor(self) -> Layers: ...

    def adopt(self, b: Behaviour) -> None:
        """A layer the reload added: its events are the run's, its wins counted."""
        ...

    def install(self, config: RobotConfig, stack: list[Behaviour]) -> None:
        """Take ``config`` and ``stack`` as the run's own (arbitration rebuilt at once)."""
        ...

    def record_event(self, event: BackendEvent) -> None: ...


class Watched(Protocol):
    """What :func:`watch_robot_file` reads and asks of the run it stages reloads on."""

    config: RobotConfig
    watch_digest: str | None

    def request_reload(self, config: RobotConfig) -> None: ...

    def record_reload_failure(self, file_sha256: str, error: str) -> None: ...


def apply_reload(run: Reloadable, config: RobotConfig, now: float) -> None:
    """Apply ``config`` to ``run`` at a control iteration boundary, at time ``now``.

    Layers whose params changed restart their task with the new params (the same object,
    its RNG going on); added layers start, removed ones stop. The arbitration is rebuilt at
    once, so the motors never see a half-applied stack. The ``reload`` event carries the new
    config's ``config_sha256``, as the trace's header has the first.
    """
    from subsume.core.trace import config_digest

    layers = run.supervisor
    old = {b.name: b for b in run.behaviours}
    before = {bc.name: bc for bc in run.config.behaviours if bc.enabled}
    built: dict[str, Behaviour] | None = None  # instances for the layers that are new
    stack: list[Behaviour] = []
    added: list[str] = []
    restarted: list[str] = []
    for bc in config.behaviours:
        if not bc.enabled:
            continue
        b, prev = old.get(bc.name), before.get(bc.name)
        if b is not None and prev is not None and (prev.type, prev.inputs) == (bc.type, bc.inputs):
            b.priority = bc.priority
            if prev.params != bc.params:
                # Its old command stands until the old task ends and the new one proposes,
                # both in this instant: the next iteration sees new params.
                layers.stop(b, release=False)
                b.params = type(b).Params.model_validate(bc.params)
                layers.start(b)
                restarted.append(b.name)
            stack.append(b)
            continue
        if b is not None:  # another type or other inputs: a new layer of the same name
            layers.stop(b)
            del old[bc.name]
        if built is None:
            built = {n.name: n for n in build_stack(config, run.bus, run.seed)}
        b = built[bc.name]
        run.adopt(b)
        layers.start(b)
        stack.append(b)
        added.append(b.name)
    kept = {b.name for b in stack}
    removed = [name for name in old if name not in kept]
    for name in removed:
        layers.stop(old[name])
    run.install(config, stack)
    run.record_event(
        BackendEvent(
            now,
            "reload",
            {
                "config_sha256": config_digest(config.model_dump(mode="json")),
                "added": added,
                "removed": removed,
                "restarted": restarted,
            },
        )
    )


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
    runtime: Watched,
    path: Path,
    *,
    poll_s: float = POLL_S,
    report: Callable[[str], None] | None = None,
) -> None:
    """Follow ``path`` for the whole run, staging each valid edit on ``runtime``."""
    from subsume.core.files import validate_robot
    from subsume.schema.loader import parse_document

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
