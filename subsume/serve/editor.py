"""The page's editor: the robot file, checked as ``subsume check`` checks it, and written
only where the dashboard was told it may write.

Every edit is validated in full (the same ``FILE:LINE:COL: field: message`` problems as
``subsume check``) and against the running robot (what a hot reload cannot take needs a
restart). "Apply" writes the file through the output policy (a temporary file beside it,
renamed into place), and the run's watcher hands the new stack over at a control iteration
boundary (:mod:`subsume.core.reload`). A name the dashboard was not started with is refused,
whatever it resolves to.

>>> Editor([]).path_of("/etc/passwd") is None
True
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.errors import ConfigError

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = ["MAX_EDIT_BYTES", "Checked", "Editor", "Problem"]

#: The largest file the editor takes (a robot file is a few kilobytes).
MAX_EDIT_BYTES = 1024 * 1024
_WHERE = re.compile(r"(\d+):(\d+): (.*)", re.S)


@dataclass(frozen=True)
class Problem:
    """One located problem: ``text`` is the whole line ``subsume check`` prints."""

    text: str
    line: int | None = None
    col: int | None = None
    message: str = ""

    def to_json(self) -> dict[str, Any]:
        return {"text": self.text, "line": self.line, "col": self.col, "message": self.message}


@dataclass
class Checked:
    """What an edit is: its problems (none: fit to apply), and whether it was written."""

    problems: list[Problem] = field(default_factory=list)
    written: bool = False
    config: RobotConfig | None = None

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_json(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "written": self.written,
            "problems": [p.to_json() for p in self.problems],
        }


class Editor:
    """The files the page may read and write: ``files`` as the dashboard was started with
    them (the robot file first). ``running()`` gives the running robot's config, so that
    an edit a hot reload cannot take is refused before it is written."""

    def __init__(
        self, files: Iterable[str | Path], running: Callable[[], RobotConfig | None] = lambda: None
    ) -> None:
        self.names: list[str] = [str(f) for f in files]
        # Resolved once, now: a link swapped in later cannot send a write elsewhere.
        self._real = {name: Path(name).resolve() for name in self.names}
        self.running = running

    def path_of(self, name: object) -> Path | None:
        """The file a request names, if it is one of the editor's (exactly as listed)."""
        return self._real.get(name) if isinstance(name, str) else None

    def read(self, name: str) -> str:
        path = self._real[name]
        return path.read_bytes()[:MAX_EDIT_BYTES].decode("utf-8", errors="replace")

    def check(self, name: str, text: str, *, against_running: bool = True) -> Checked:
        """``text`` as the file ``name``: every problem, located (``against_running``: and
        every change the running robot cannot take without a restart)."""
        from subsume.core.files import validate_robot
        from subsume.core.reload import reload_problems
        from subsume.schema.loader import parse_document

        if len(text.encode("utf-8")) > MAX_EDIT_BYTES:
            return Checked(
                [Problem(f"{name}:1:1: <root>: larger than 1 MiB; not a robot file", 1, 1)]
            )
        path = Path(name)
        try:
            doc = parse_document(text, path)
            config = validate_robot(doc)
            running = self.running() if against_running else None
            if running is not None:
                problems = reload_problems(running, config)
                if problems:
                    raise ConfigError([doc.problem(loc, msg) for loc, msg in problems])
        except ConfigError as exc:
            return Checked([_located(name, p) for p in exc.problems])
        return Checked(config=config)

    def apply(self, name: str, text: str) -> Checked:
        """Check ``text`` and, when it has no problem, write it as the file ``name``."""
        from subsume.outputs import FileOutput, OutputError

        checked = self.check(name, text)
        if not checked.ok:
            return checked
        path = self._real[name]
        try:
            out = FileOutput.check(path, what="the robot file", force=True)
            out.write_text(text)
        except OutputError as exc:
            return Checked([Problem(str(exc))])
        checked.written = True
        return checked


def _located(name: str, text: str) -> Problem:
    if text.startswith(name + ":"):
        m = _WHERE.match(text[len(name) + 1 :])
        if m:
            return Problem(text, int(m.group(1)), int(m.group(2)), m.group(3))
    return Problem(text, message=text)
