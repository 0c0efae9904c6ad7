"""Hot reload against hostile edits: a watched file swapped for a FIFO, a device or a huge
file, a plug-in raising a BaseException, a slow parse. The loop never blocks, the watcher
never dies, and every failed reload is an event and a line."""

from __future__ import annotations

import asyncio
import os
import re
import sys
import threading
import types
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import MOVES, WAIT_S, make_config, until

from subsume.backends.fake import FakeBackend
from subsume.cli import main
from subsume.core.clock import clock_of, new_loop
from subsume.core.files import load_robot
from subsume.core.motor import MotorState
from subsume.core.reload import file_digest, watch_robot_file
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.schema.loader import MAX_FILE_BYTES
from subsume.schema.robot import RobotConfig


def layer(name: str, priority: int, move: str) -> dict[str, Any]:
    return {
        "name": name,
        "type": "t_scripted",
        "priority": priority,
        "params": {"script": [[0.0, move]]},
    }


def robot_text(*layers: dict[str, Any], **top: Any) -> str:
    data = make_config(list(layers)).model_dump(mode="json")
    data.update(top)
    return yaml.safe_dump(data, sort_keys=False)


BASE = robot_text(layer("low", 10, "forward"), layer("high", 20, "spin_left"))
EDITED = robot_text(layer("low", 10, "forward"), layer("high", 20, "spin_right"))


def run_watched(
    path: Path, edits: dict[int, Callable[[], None]], duration: float = 4.0
) -> tuple[RunResult, list[MotorState]]:
    """Run ``path`` followed for reloads, in virtual time; at iteration k, call ``edits[k]``."""
    states: list[MotorState] = []

    def on_iteration(rt: object, state: MotorState) -> None:
        states.append(state)
        if state.iteration in edits:
            edits[state.iteration]()

    session = Session(
        path, backend=FakeBackend(), on_iteration=on_iteration, watch=True, duration_s=duration
    )
    return run_virtual(session.run()), states


def replace_with(path: Path, make: Callable[[Path], None]) -> Callable[[], None]:
    def edit() -> None:
        path.unlink()
        make(path)

    return edit


def write(path: Path, text: str) -> Callable[[], None]:
    return replace_with(path, lambda p: p.write_text(text))


def reload_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("subsume: reload:")]


@pytest.mark.parametrize(
    ("what", "make"),
    [
        ("a FIFO", os.mkfifo),
        ("a character device", lambda p: p.symlink_to("/dev/zero")),
        ("a folder", lambda p: p.mkdir()),
    ],
)
def test_a_watched_file_replaced_by_no_regular_file_is_a_failed_reload_and_the_run_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], what: str, make: Callable[[Path], None]
) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    undo = (lambda: path.rmdir()) if what == "a folder" else path.unlink
    edits = {10: replace_with(path, make), 40: lambda: (undo(), path.write_text(EDITED))}
    result, states = run_watched(path, edits)
    assert result.sim_time_s == pytest.approx(4.0)  # the duration held: nothing blocked
    [line] = reload_lines(capsys.readouterr().err)
    assert line == (
        f"subsume: reload: {path}:1:1: <root>: is now {what}, not a regular file; only a file"
        " is reloaded; the old stack runs on"
    )
    failed, reloaded = result.events
    assert (failed.kind, failed.data["file_sha256"]) == ("reload_failed", None)
    assert reloaded.kind == "reload"  # the watcher lived on, and took the next good edit
    assert (states[-1].left, states[-1].right) == MOVES["spin_right"]


def test_a_watched_file_grown_past_the_bound_is_not_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)

    def grow(p: Path) -> None:
        with p.open("wb") as f:
            f.truncate(MAX_FILE_BYTES + 1)  # sparse: the size is what counts

    result, _ = run_watched(path, {10: replace_with(path, grow)}, duration=2.0)
    [line] = reload_lines(capsys.readouterr().err)
    assert "<root>: is larger than 8 MiB; not a robot file; the old stack runs on" in line
    assert [(e.kind, e.data["file_sha256"]) for e in result.events] == [("reload_failed", None)]


def test_a_reload_whose_behaviour_import_raises_a_base_exception_is_reported_and_the_watcher_lives(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "doom_on_reload.py").write_text(
        "class Doom(BaseException):\n    pass\n\nraise Doom('not today')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    doomed = BASE.replace("type: t_scripted", "type: doom_on_reload:Wander", 1)
    result, states = run_watched(path, {10: write(path, doomed), 40: write(path, EDITED)})
    [line] = reload_lines(capsys.readouterr().err)
    assert "behaviours.0.type: module 'doom_on_reload' failed on import: Doom: not today" in line
    assert [e.kind for e in result.events] == ["reload_failed", "reload"]
    assert result.events[0].data["file_sha256"] == file_digest(doomed.encode())
    assert (states[-1].left, states[-1].right) == MOVES["spin_right"]


class Watched:
    """The run's side of the watcher, as a test sees it."""

    def __init__(self, path: Path) -> None:
        self.config: RobotConfig = load_robot(path)
        self.watch_digest: str | None = file_digest(path.read_bytes())
        self.staged: list[RobotConfig] = []
        self.failures: list[tuple[str | None, str]] = []

    def request_reload(self, config: RobotConfig) -> None:
        self.staged.append(config)

    def record_reload_failure(self, file_sha256: str | None, error: str) -> None:
        self.failures.append((file_sha256, error))


@pytest.fixture
def gate() -> Iterator[types.SimpleNamespace]:
    """A module a plug-in's import waits on: the test says when the import may end."""
    ns = types.SimpleNamespace(started=threading.Event(), release=threading.Event())
    sys.modules["reload_gate"] = ns  # type: ignore[assignment]
    yield ns
    ns.release.set()
    del sys.modules["reload_gate"]


def test_on_the_wall_clock_a_reload_is_parsed_off_the_loop_which_runs_on_meanwhile(
    tmp_path: Path, gate: types.SimpleNamespace, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "slow_import.py").write_text(
        "import reload_gate\nfrom conftest import Scripted\n"
        "reload_gate.started.set()\nreload_gate.release.wait(60)\n\n\n"
        "class Slow(Scripted):\n    pass\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    run = Watched(path)

    async def scenario() -> None:
        ticks = 0

        async def tick() -> None:
            nonlocal ticks
            while True:
                ticks += 1
                await asyncio.sleep(0.001)

        ticker = asyncio.create_task(tick())
        watcher = asyncio.create_task(watch_robot_file(run, path, poll_s=0.01))
        path.write_text(BASE.replace("type: t_scripted", "type: slow_import:Slow", 1))
        await until(gate.started.is_set, WAIT_S, "the import to start")
        before = ticks
        await until(lambda: ticks > before + 20, WAIT_S, "the loop to run during the import")
        assert not run.staged  # the import is still waiting
        gate.release.set()
        await until(lambda: bool(run.staged), WAIT_S, "the reload to be handed back")
        watcher.cancel()
        ticker.cancel()
        await asyncio.gather(watcher, ticker, return_exceptions=True)

    asyncio.run(scenario())
    [config] = run.staged
    assert config.behaviours[0].type == "slow_import:Slow"
    assert run.failures == []


def test_on_the_wall_clock_a_base_exception_on_the_parsing_thread_is_a_failed_reload(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "exits_on_reload.py").write_text("raise KeyboardInterrupt('a plug-in, not you')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    run = Watched(path)

    async def scenario() -> None:
        watcher = asyncio.create_task(watch_robot_file(run, path, poll_s=0.01))
        path.write_text(BASE.replace("type: t_scripted", "type: exits_on_reload:X", 1))
        await until(lambda: bool(run.failures), WAIT_S, "the failed reload")
        path.write_text(EDITED)
        await until(lambda: bool(run.staged), WAIT_S, "the next reload")
        watcher.cancel()
        await asyncio.gather(watcher, return_exceptions=True)

    asyncio.run(scenario())
    [(_, error)] = run.failures
    assert error == f"{path}:1:1: <root>: KeyboardInterrupt: a plug-in, not you"
    assert reload_lines(capsys.readouterr().err) == [
        f"subsume: reload: {error}; the old stack runs on"
    ]


def test_only_a_loop_that_keeps_pace_with_the_wall_hands_the_parse_to_a_thread() -> None:
    for virtual, pace, follows in ((True, None, False), (True, 1.0, True), (False, None, True)):
        loop = new_loop(virtual=virtual, pace=pace)
        try:
            assert clock_of(loop).follows_wall is follows
        finally:
            loop.close()


BLOCKER = """
import asyncio
import time

import subsume


@subsume.register("loop_blocker")
class LoopBlocker(subsume.Behaviour):
    async def run(self) -> None:
        await asyncio.sleep(0.5)
        time.sleep(0.6)  # holds the event loop, as a parse on it did
        while True:
            self.propose("forward")
            await asyncio.sleep(0.05)
"""


def test_the_summary_of_a_run_in_real_time_that_fell_behind_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # About 2 s of wall time: a run in real time.
    (tmp_path / "blocker.py").write_text(BLOCKER)
    path = tmp_path / "bot.yaml"
    data = yaml.safe_load(BASE)
    data["plugins"] = ["blocker"]
    data["behaviours"] = [{"name": "low", "type": "loop_blocker", "priority": 10}]
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "--backend", "fake", "--realtime", "--duration", "1.5"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    found = re.search(r"\((\d+\.\d\d)x real time; it fell behind: (\d+) iterations? late\)", first)
    assert found is not None, first
    # Paced virtual time caught up after the hold: the factor is about 1, the lateness not.
    assert int(found[2]) >= 1
