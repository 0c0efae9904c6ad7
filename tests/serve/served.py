"""A ``subsume serve`` in a child process for the dashboard's tests, and ways to ask it.

The child binds 127.0.0.1 (or another loopback address) on a free port and prints its
address; :func:`serving` starts it in a copy of the robot's folders (the editor may write
the robot file) and ends it with SIGINT, as Ctrl-C would.
"""

from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "observe"))  # the replay page's browser helpers

#: How long a test waits for the child (its start, a frame, a reload): generous, because
#: the machine may be loaded; a wait ends as soon as its condition holds.
WAIT_S = 60.0
#: Where the browser tests leave their screenshots (printed by the tests).
ARTIFACTS = Path(
    os.environ.get("SUBSUME_TEST_ARTIFACTS", REPO / "build" / "test-artifacts" / "serve")
)


def robot_folder(tmp: Path, *, description: str | None = None) -> Path:
    """A copy of robots/robot4.yaml and the arena it names, in ``tmp``; the robot file."""
    (tmp / "robots").mkdir(parents=True, exist_ok=True)
    shutil.copytree(REPO / "sims", tmp / "sims", dirs_exist_ok=True)
    text = (REPO / "robots" / "robot4.yaml").read_text(encoding="utf-8")
    if description is not None:
        text = text.replace(
            "description: Finds the lit bulb, goes to it, never touches a bucket, gets itself"
            " unstuck.",
            "description: " + json.dumps(description),
        )
    robot = tmp / "robots" / "robot4.yaml"
    robot.write_text(text, encoding="utf-8")
    return robot


def wired_robot_folder(tmp: Path) -> Path:
    """A copy of docs/arbitration/robot4-wired.yaml (robot4 with two wires) and the arena
    it names, in ``tmp``; the robot file."""
    shutil.copytree(REPO / "sims", tmp / "sims", dirs_exist_ok=True)
    (tmp / "docs" / "arbitration").mkdir(parents=True, exist_ok=True)
    robot = tmp / "docs" / "arbitration" / "robot4-wired.yaml"
    shutil.copyfile(REPO / "docs" / "arbitration" / "robot4-wired.yaml", robot)
    return robot


def wait_for(cond: Callable[[], Any], what: str, timeout: float = WAIT_S) -> Any:
    """``cond()``'s first true value, polled until ``timeout`` seconds; else fail."""
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout:g} s")
        time.sleep(0.02)


@dataclass
class Served:
    """A running ``subsume serve``: its address (``url``, the token in it when needed)."""

    proc: subprocess.Popen[str]
    url: str
    stderr: list[str] = field(default_factory=list)

    @property
    def base(self) -> str:
        return self.url.split("?", 1)[0].rstrip("/")

    @property
    def token(self) -> str:
        return self.url.split("token=", 1)[1] if "token=" in self.url else ""

    def request(
        self,
        path: str,
        body: Any = None,
        *,
        token: bool = True,
        headers: dict[str, str] | None = None,
    ) -> tuple[int, Any]:
        """``GET`` (or ``POST`` a JSON ``body``) ``path``: the status and the JSON answer."""
        url = self.base + path
        if token and self.token:
            url += ("&" if "?" in path else "?") + "token=" + self.token
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(url, data=data, headers=dict(headers or {}))
        if data is not None:
            req.add_header("Content-Type", "application/json")
        try:
            with urllib.request.urlopen(req, timeout=WAIT_S) as r:
                raw = r.read()
                status = r.status
        except urllib.error.HTTPError as exc:
            raw, status = exc.read(), exc.code
        try:
            return status, json.loads(raw)
        except ValueError:
            return status, raw.decode("utf-8", "replace")

    def latest(self) -> dict[str, Any] | None:
        status, frame = self.request("/api/latest")
        return frame if status == 200 and isinstance(frame, dict) else None

    def control(self, op: str, value: Any = None) -> dict[str, Any]:
        status, answer = self.request("/api/control", {"op": op, "value": value})
        assert status == 200, answer
        return answer


@contextmanager
def serving(robot: Path, *args: str) -> Iterator[Served]:
    """``subsume serve ROBOT --port 0 ARGS`` until the block ends."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "serve", str(robot), "--port", "0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=robot.parent,
    )
    lines: queue.Queue[str] = queue.Queue()
    errors: list[str] = []
    assert proc.stdout is not None and proc.stderr is not None
    out, err = proc.stdout, proc.stderr
    readers = [
        threading.Thread(target=lambda: [lines.put(x) for x in out], daemon=True),
        threading.Thread(target=lambda: errors.extend(err), daemon=True),
    ]
    for reader in readers:
        reader.start()
    try:
        try:
            first = lines.get(timeout=WAIT_S)
        except queue.Empty:
            raise AssertionError(f"subsume serve printed no address: {''.join(errors)}") from None
        yield Served(proc, first.strip(), errors)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=WAIT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for reader in readers:
            reader.join(timeout=WAIT_S)
        out.close()
        err.close()
