"""Hot reload: ``subsume run ROBOT --realtime --watch`` follows edits of the robot file.

:func:`watch_robot_file` polls the file. A changed file is validated first, in full; when it
is valid and changes only what a running robot can take (behaviours, their params,
priorities and commitment, wires, duty rules), the runtime applies it at the next control
iteration boundary (:func:`apply_reload`). Anything else keeps the old stack running and
prints one located line. Every attempt is a trace event: ``reload``
with the new config's ``config_sha256`` (the digest the header gives the first), or
``reload_failed`` with the file's sha256 (None when the path is no longer a regular file of
at most :data:`subsume.schema.loader.MAX_FILE_BYTES`, which is then not read at all).

>>> reload_problems(config, config)  # doctest: +SKIP
[]
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import hashlib
import os
import stat
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from subsume.core.backend import BackendEvent
from subsume.core.behaviour import Behaviour
from subsume.core.signals import SignalBus
from subsume.core.stack import build_stack
from subsume.errors import ConfigError
from subsume.schema.robot import RobotConfig
from subsume.text import printable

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

    def record_reload_failure(self, file_sha256: str | None, error: str) -> None: ...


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
    """Follow ``path`` for the whole run, staging each valid edit on ``runtime``.

    Only a regular file of at most :data:`subsume.schema.loader.MAX_FILE_BYTES` is read
    (without blocking: a FIFO or a device swapped in is a failed reload). On a loop that keeps
    pace with the wall clock the file is parsed and checked on a thread of its own, so the
    control loop goes on meanwhile; as fast as it can, in virtual time, it is done inline (the
    reload then lands at the same iteration on every machine). Every failure, whatever the
    plug-ins it imports raise, is a ``reload_failed`` event and one printed line, and the
    watcher goes on.
    """
    from subsume.core.clock import clock_of

    say = report or (lambda line: print(line, file=sys.stderr, flush=True))
    offload = clock_of().follows_wall
    # From the file the running config came from: an edit made since is not missed.
    last = runtime.watch_digest or _look(path).key
    while True:
        await asyncio.sleep(poll_s)
        look = _look(path)
        if look.key is None or look.key == last:
            continue  # unchanged, or being replaced by an editor right now
        last = look.key
        if look.data is None:
            failed: str | RobotConfig = f"{path}:1:1: <root>: {look.problem}"
        elif offload:
            failed = await _on_a_thread(_checked, look.data, path, runtime.config)
        else:
            failed = _checked(look.data, path, runtime.config)
        if isinstance(failed, str):
            say(f"subsume: reload: {printable(failed)}; the old stack runs on")
            runtime.record_reload_failure(look.digest, failed)
            continue
        runtime.request_reload(failed)


def _checked(data: bytes, path: Path, current: RobotConfig) -> RobotConfig | str:
    """The new config, or the one line that says why it cannot be taken."""
    from subsume.core.files import validate_robot
    from subsume.schema.loader import parse_document

    try:
        text = data.decode("utf-8", errors="replace").replace("\r\n", "\n").replace("\r", "\n")
        doc = parse_document(text, path)
        config = validate_robot(doc)
        problems = reload_problems(current, config)
        if problems:
            raise ConfigError([doc.problem(loc, msg) for loc, msg in problems])
    except ConfigError as exc:
        return _one_line(exc)
    except (KeyboardInterrupt, asyncio.CancelledError):
        raise
    except BaseException as exc:  # what a plug-in imported by the new file raises, too
        return f"{path}:1:1: <root>: {type(exc).__name__}: {exc}"
    return config


async def _on_a_thread(
    fn: Callable[[bytes, Path, RobotConfig], RobotConfig | str],
    data: bytes,
    path: Path,
    current: RobotConfig,
) -> RobotConfig | str:
    """``fn(...)`` on a daemon thread, its result handed back to the loop.

    Not the loop's executor: its threads are joined when the loop closes and at exit, so a
    plug-in that loops forever at import would keep the process from ending.
    """
    loop = asyncio.get_running_loop()
    done: asyncio.Future[RobotConfig | str] = loop.create_future()

    def hand_back(result: RobotConfig | str) -> None:
        if not done.done():  # else cancelled: the run has ended without it
            done.set_result(result)

    def work() -> None:
        try:
            result = fn(data, path, current)
        except BaseException as exc:  # a Ctrl-C is the main thread's; here, a plug-in's own
            result = f"{path}:1:1: <root>: {type(exc).__name__}: {exc}"
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            loop.call_soon_threadsafe(hand_back, result)

    threading.Thread(target=work, name="subsume reload", daemon=True).start()
    return await done


@dataclasses.dataclass(frozen=True)
class _Look:
    """The watched path as one poll found it: its bytes, or why they were not read."""

    key: str | None = None  # what tells one state of the path from another; None: not there
    data: bytes | None = None
    digest: str | None = None
    problem: str = ""


def _look(path: Path) -> _Look:
    from subsume.schema.loader import MAX_FILE_BYTES

    try:
        st = os.stat(path)  # a symlink to a robot file is followed, and fine
    except OSError:
        return _Look()
    state = f"{stat.S_IFMT(st.st_mode)}:{st.st_ino}:{st.st_size}:{st.st_mtime_ns}"
    if not stat.S_ISREG(st.st_mode):
        what = _KINDS.get(stat.S_IFMT(st.st_mode), "something else")
        return _Look(state, problem=f"is now {what}, not a regular file; only a file is reloaded")
    limit = f"{MAX_FILE_BYTES // (1024 * 1024)} MiB"
    too_big = _Look(state, problem=f"is larger than {limit}; not a robot file")
    if st.st_size > MAX_FILE_BYTES:
        return too_big
    try:
        # Non-blocking: a FIFO put there since the stat must not hold the loop.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                return _Look(state, problem="is not a regular file; only a file is reloaded")
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError:
        return _Look()
    if len(data) > MAX_FILE_BYTES:
        return too_big
    digest = file_digest(data)
    return _Look(digest, data, digest)


_KINDS = {
    stat.S_IFIFO: "a FIFO",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFDIR: "a folder",
    stat.S_IFSOCK: "a socket",
}
