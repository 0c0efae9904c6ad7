"""Hot reload in virtual time: params swapped at a boundary, layers added and removed, and
an invalid file (or one that needs a restart) keeping the old stack."""

from __future__ import annotations

import asyncio
import hashlib
import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import MOVES, make_config

from subsume.backends.fake import FakeBackend
from subsume.cli import main
from subsume.core.files import load_robot
from subsume.core.motor import MotorState
from subsume.core.reload import watch_robot_file
from subsume.core.result import RunResult
from subsume.core.runtime import Runtime
from subsume.core.trace import TraceWriter, config_digest, read_trace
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


def run_watched(
    path: Path, edits: dict[int, str], duration: float = 4.0, trace: Path | None = None
) -> tuple[RunResult, list[MotorState], Runtime]:
    """Run ``path`` followed for reloads; at iteration k, write ``edits[k]`` to it."""
    states: list[MotorState] = []

    def on_iteration(rt: Runtime, state: MotorState) -> None:
        states.append(state)
        if state.iteration in edits:
            path.write_text(edits[state.iteration])

    writer = None if trace is None else TraceWriter(trace)
    runtime = Runtime(load_robot(path), FakeBackend(), on_iteration=on_iteration, trace=writer)
    runtime.follow(path)
    result = run_virtual(runtime.run(duration))
    return result, states, runtime


def moves_by_time(states: list[MotorState]) -> Callable[[float], tuple[float, float]]:
    def at(t: float) -> tuple[float, float]:
        return next((s.left, s.right) for s in states if abs(s.iteration / 20 - t) < 1e-9)

    return at


def test_changed_params_are_swapped_in_place_at_an_iteration_boundary(tmp_path: Path) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    edited = robot_text(layer("low", 10, "forward"), layer("high", 20, "spin_right"))
    result, states, runtime = run_watched(path, {20: edited}, trace=tmp_path / "t.jsonl")
    high = next(b for b in runtime.behaviours if b.name == "high")
    header, records = read_trace(tmp_path / "t.jsonl")
    [event] = [r for r in records if r.get("kind") == "reload"]
    edited_digest = config_digest(load_robot(path).model_dump(mode="json"))
    assert event["config_sha256"] == edited_digest != header["config_sha256"]
    # The header names the config the run started with, as 'subsume whatif' reads it.
    assert header["config_sha256"] == config_digest(header["config"])
    at = moves_by_time(states)
    # Written at 1.0 s, seen by the watcher's poll at 1.5 s, applied by that iteration:
    # it still drives the old command, the next one the new params.
    assert at(1.5) == MOVES["spin_left"] and at(1.55) == MOVES["spin_right"]
    [reload] = [e for e in result.events if e.kind == "reload"]
    assert reload.time_s == pytest.approx(1.5)
    assert reload.data == {
        "config_sha256": edited_digest,
        "added": [],
        "removed": [],
        "restarted": ["high"],
    }
    assert high.params.script == [(0.0, "spin_right")]  # type: ignore[attr-defined]
    assert runtime.arbiter.layers[0] is high  # the same object, in place
    assert result.sim_time_s == pytest.approx(4.0)


def test_a_reload_adds_and_removes_layers(tmp_path: Path) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    edited = robot_text(layer("low", 10, "forward"), layer("mid", 15, "arc_left"))
    result, states, runtime = run_watched(path, {20: edited})
    at = moves_by_time(states)
    assert at(1.45) == MOVES["spin_left"]
    assert at(1.5) == MOVES["forward"]  # the new stack; 'mid' starts after this boundary
    assert at(1.55) == MOVES["arc_left"]
    assert [b.name for b in runtime.arbiter.layers] == ["mid", "low"]
    [reload] = [e for e in result.events if e.kind == "reload"]
    assert (reload.data["added"], reload.data["removed"]) == (["mid"], ["high"])
    assert result.wins["mid"] == round((4.0 - 1.5) * 20)


def test_an_invalid_file_keeps_the_old_stack_and_prints_one_located_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    broken = BASE.replace("type: t_scripted", "type: no_such_type", 1)
    fixed = robot_text(layer("low", 10, "forward"), layer("high", 20, "arc_right"))
    result, states, _ = run_watched(path, {10: broken, 40: fixed})
    err = capsys.readouterr().err.splitlines()
    [line] = [ln for ln in err if "reload" in ln]
    assert line.startswith(f"subsume: reload: {path}:")
    assert "behaviours.0.type" in line and line.endswith("; the old stack runs on")
    at = moves_by_time(states)
    assert at(1.5) == MOVES["spin_left"]  # still the old stack after the bad edit
    assert at(2.55) == MOVES["arc_right"]  # and the next good edit is taken
    kinds = [e.kind for e in result.events]
    assert kinds == ["reload_failed", "reload"]
    assert result.events[0].data["file_sha256"] == hashlib.sha256(broken.encode()).hexdigest()


def test_a_change_that_needs_a_restart_is_refused_where_it_is(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    faster = BASE.replace("rate_hz: 20.0\n  moves", "rate_hz: 40.0\n  moves")
    assert faster != BASE
    result, _, runtime = run_watched(path, {10: faster}, duration=2.0)
    [line] = [ln for ln in capsys.readouterr().err.splitlines() if "reload" in ln]
    assert "motor.rate_hz: changing motor.rate_hz needs a restart of the run" in line
    assert runtime.config.motor.rate_hz == 20.0
    assert [e.kind for e in result.events] == ["reload_failed"]


def test_a_refused_reload_names_its_first_problem_and_counts_the_others(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    faster = BASE.replace("rate_hz: 20.0\n  moves", "rate_hz: 40.0\n  moves")
    three = faster.replace("robot: testbot", "robot: otherbot").replace(
        "radius_m: 0.12", "radius_m: 0.2"
    )
    assert three.count("\n") == BASE.count("\n") and three != faster
    run_watched(path, {10: three}, duration=1.0)
    [line] = [ln for ln in capsys.readouterr().err.splitlines() if "reload" in ln]
    assert line.endswith("needs a restart of the run (and 2 more); the old stack runs on")


def test_watch_without_realtime_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    assert main(["run", str(path), "--watch", "--duration", "1"]) == 2
    assert "--watch follows edits while the robot runs" in capsys.readouterr().err


def test_a_session_hands_over_to_a_scheduled_config_at_the_first_iteration_from_its_time() -> None:
    from conftest import run_fake

    start = make_config([layer("low", 10, "forward"), layer("high", 20, "spin_left")])
    later = make_config([layer("low", 10, "forward"), layer("high", 20, "spin_right")])
    states: list[MotorState] = []
    result, _, runtime = run_fake(
        start, 2.0, reloads=[(1.02, later)], on_iteration=lambda run, s: states.append(s)
    )
    at = moves_by_time(states)
    # Due at 1.02 s: the iteration at 1.05 s takes it, as a watched file's edit is taken
    # (it still drives the old command, the next one the new params).
    assert at(1.05) == MOVES["spin_left"] and at(1.1) == MOVES["spin_right"]
    [reload] = [e for e in result.events if e.kind == "reload"]
    assert reload.time_s == pytest.approx(1.05)
    assert reload.data["restarted"] == ["high"]
    assert runtime.config is later


def test_a_session_refuses_a_scheduled_config_a_running_robot_cannot_take() -> None:
    from subsume.core.session import Session

    start = make_config([layer("low", 10, "forward")])
    faster = make_config([layer("low", 10, "forward")], rate_hz=40.0)
    with pytest.raises(ValueError, match=r"changing motor\.rate_hz needs a restart"):
        Session(start, backend=FakeBackend(), reloads=[(1.0, faster)])


class Followed:
    """What the watcher stages reloads on: the run's config, the reloads, the failures."""

    def __init__(self, config: RobotConfig) -> None:
        self.config = config
        self.watch_digest: str | None = None
        self.reloads: list[RobotConfig] = []
        self.failures: list[tuple[str | None, str]] = []

    def request_reload(self, config: RobotConfig) -> None:
        self.reloads.append(config)

    def record_reload_failure(self, file_sha256: str | None, error: str) -> None:
        self.failures.append((file_sha256, error))


def follow(path: Path, edits: list[Callable[[], None]]) -> tuple[Followed, list[str]]:
    """Watch ``path`` polling every 0.5 s of virtual time; make one edit between polls."""
    followed, lines = Followed(load_robot(path)), []

    async def main() -> None:
        watcher = asyncio.create_task(
            watch_robot_file(followed, path, poll_s=0.5, report=lines.append)
        )
        for edit in edits:
            await asyncio.sleep(0.25)
            edit()
            await asyncio.sleep(0.5)
        watcher.cancel()

    run_virtual(main())
    return followed, lines


def test_the_watcher_refuses_what_is_not_a_regular_robot_file_and_goes_on(
    tmp_path: Path,
) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    edited = robot_text(layer("low", 10, "forward"), layer("high", 20, "arc_right"))

    def to_folder() -> None:
        path.unlink()
        path.mkdir()

    def back_to_a_file() -> None:
        path.rmdir()
        path.write_text(BASE)

    def too_big() -> None:
        path.write_bytes(b"#" * (MAX_FILE_BYTES + 1))

    followed, lines = follow(
        path,
        [
            lambda: path.write_text(BASE),  # the same bytes: nothing to do
            to_folder,
            back_to_a_file,
            too_big,
            lambda: path.write_text(edited),
            path.unlink,  # gone (an editor replacing it): nothing to do
        ],
    )
    assert [e.split(f"{path}:1:1: <root>: ")[1] for _, e in followed.failures] == [
        "is now a folder, not a regular file; only a file is reloaded",
        "is larger than 8 MiB; not a robot file",
    ]
    assert all(sha is None for sha, _ in followed.failures)
    assert len(lines) == 2 and lines[0].endswith("; the old stack runs on")
    # The same bytes again after the folder count as an edit (the reload is a no-op);
    # the edited file is taken.
    assert len(followed.reloads) == 2
    assert followed.reloads[1].behaviours[1].params["script"] == [[0.0, "arc_right"]]


def test_a_reload_that_changes_the_duty_rules_applies_them_and_the_count_goes_on(
    tmp_path: Path,
) -> None:
    path = tmp_path / "bot.yaml"
    path.write_text(BASE)
    data = yaml.safe_load(BASE)
    data["motor"]["duty"] = [{"behaviour": "high", "off_every": 2}]
    result, states, _ = run_watched(path, {20: yaml.safe_dump(data, sort_keys=False)}, 3.0)
    assert [e.kind for e in result.events] == ["reload"]
    assert [s.iteration for s in states] == list(range(1, 61))  # one count, start to end
    before = [s.gated for s in states if s.iteration <= 30]
    after = [s.gated for s in states if s.iteration > 30]
    assert not any(before)
    assert after[:4] in ([False, True, False, True], [True, False, True, False])
    assert sum(after) == len(after) // 2


def test_a_reload_that_leaves_the_duty_rules_alone_keeps_the_duty_streak(
    tmp_path: Path,
) -> None:
    data = yaml.safe_load(BASE)
    data["motor"]["duty"] = [{"behaviour": "high", "off_every": 2}]
    path = tmp_path / "bot.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    edited = yaml.safe_load(BASE)
    edited["motor"]["duty"] = data["motor"]["duty"]
    edited["behaviours"][0]["params"]["script"] = [[0.0, "arc_left"]]  # only low's params
    for at in (20, 21):  # the reload lands on an even and on an odd streak
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        result, states, _ = run_watched(path, {at: yaml.safe_dump(edited, sort_keys=False)}, 3.0)
        assert [e.kind for e in result.events] == ["reload"]
        gated = [s.gated for s in states]
        # Off every second iteration of high's win, right through the reload.
        assert all(a != b for a, b in itertools.pairwise(gated)), gated
