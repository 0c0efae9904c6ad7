"""Shared fixtures: small robot configs and scripted behaviours for runtime tests."""

from __future__ import annotations

import asyncio
import os
import socket
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import pytest
from pydantic import Field

from subsume.backends.fake import FakeBackend
from subsume.core.behaviour import Behaviour
from subsume.core.registry import register
from subsume.core.result import RunResult
from subsume.core.runtime import Runtime
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.schema.base import StrictModel
from subsume.schema.robot import RobotConfig

#: Set by tests/ros2/test_ros2_isolated.py in the loopback-only namespace it makes.
ROS2_ISOLATED_ENV = "SUBSUME_ROS2_ISOLATED"


def ros2_isolated() -> bool:
    """True inside a network namespace made for the ROS 2 node tests: the variable set and
    only ``lo`` (asked of the kernel for this process's own namespace: /sys/class/net shows
    the namespace sysfs was mounted in)."""
    try:
        devices = sorted(name for _, name in socket.if_nameindex())
    except OSError:
        return False
    return os.environ.get(ROS2_ISOLATED_ENV) == "1" and devices == ["lo"]


# The tests that start ROS 2 nodes (DDS discovery multicasts) are collected only inside such
# a namespace, never in the machine's own. (Here and not in a tests/ros2/conftest.py: a
# second conftest module outside a package would take the name every test imports.)
collect_ignore = [] if ros2_isolated() else ["ros2/inner"]

REPO = Path(__file__).resolve().parent.parent
#: The longest a test waits for another thread or process (an emulated board, a child
#: ``subsume``). Generous, as a busy machine may be slow: a wait returns as soon as its
#: condition holds, so only a broken subject waits this long.
WAIT_S = 10.0


async def until(cond: Callable[[], bool], timeout: float = WAIT_S, what: str = "") -> None:
    """Return as soon as ``cond()`` holds, polling every 5 ms; fail after ``timeout`` seconds.

    For conditions on other threads or processes, which run on the wall clock; a test of a
    run in virtual time has no need to wait.
    """
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not cond():
        if loop.time() >= deadline:
            pytest.fail(f"{what or 'the condition'} did not hold within {timeout:g} s")
        await asyncio.sleep(0.005)


def wait_until(cond: Callable[[], bool], timeout: float = WAIT_S, what: str = "") -> None:
    """:func:`until` for a test that has no event loop running."""
    asyncio.run(until(cond, timeout, what))


class _Board(Protocol):
    def motors(self) -> list[tuple[float, float, float]]: ...


def stopped_last(board: _Board) -> bool:
    """The last MOTOR frame an emulated board received is a stop (wait for it with
    :func:`wait_until`: the board reads on its own thread, so the host's last frame may
    still be in the pty)."""
    motors = board.motors()
    return bool(motors) and motors[-1][1:] == (0.0, 0.0)


def drove_for(board: _Board, seconds: float) -> bool:
    """The board has received commands that move for ``seconds`` of its clock."""
    motors = board.motors()
    first = next((m[0] for m in motors if m[1:] != (0.0, 0.0)), None)
    return first is not None and motors[-1][0] - first >= seconds


def assert_stopped_within_a_second(
    motors: Sequence[tuple[float, float, float]], signalled_at: float
) -> None:
    """A board's MOTOR frames (its clock, left, right) show the run stopped within a second
    of ``signalled_at``, at the run's own pace: the frames up to the last that moves are
    fewer than the board received in the second before, and the last frame is a stop.

    A host starved of the CPU sends fewer frames, so a busy machine cannot turn this red.
    """
    before = [m for m in motors if signalled_at - 1.0 <= m[0] < signalled_at]
    after = [m[1:] for m in motors if m[0] >= signalled_at]
    moving = [j for j, powers in enumerate(after) if powers != (0.0, 0.0)]
    sent = moving[-1] + 1 if moving else 0
    assert sent < len(before), f"{sent} frames after the signal, {len(before)} in the second before"
    assert after and after[-1] == (0.0, 0.0), f"the last frame is not a stop: {after[-3:]}"


def params_line(robot_file: Path, behaviour: str) -> int:
    """The line of a behaviour's ``params:`` in a robot file, where its param errors point."""
    lines = robot_file.read_text().splitlines()
    start = next(n for n, text in enumerate(lines) if f"name: {behaviour}" in text)
    return next(n for n in range(start, len(lines)) if lines[n].strip().startswith("params:")) + 1


MOVES = {
    "forward": (0.8, 0.8),
    "arc_left": (0.35, 0.8),
    "arc_right": (0.8, 0.35),
    "spin_left": (-0.6, 0.6),
    "spin_right": (0.6, -0.6),
    "back_arc_left": (0.0, -0.8),
    "back_arc_right": (-0.8, 0.0),
}


class ScriptedParams(StrictModel):
    #: (time, move or None): from that time on, propose the move (None: release).
    script: list[tuple[float, str | None]] = Field(default_factory=list)
    fail_at: float | None = None


@register("t_scripted")
class Scripted(Behaviour):
    """Follows a timetable of proposals and counts how often it wakes (every 0.1 s)."""

    Params = ScriptedParams

    async def run(self) -> None:
        p: ScriptedParams = self.params  # type: ignore[assignment]
        loop = asyncio.get_running_loop()
        self.wakeups = 0
        plan = sorted(p.script, key=lambda e: e[0])
        while True:
            now = loop.time()
            if p.fail_at is not None and now >= p.fail_at - 1e-9:
                raise RuntimeError("scripted failure")
            current = [m for t, m in plan if t <= now + 1e-9]
            if current:
                if current[-1] is None:
                    self.release()
                else:
                    self.propose(current[-1])
            self.wakeups += 1
            await asyncio.sleep(0.1)


def make_config(
    behaviours: list[dict[str, Any]],
    *,
    duty: list[dict[str, Any]] | None = None,
    sensors: Mapping[str, Any] | None = None,
    rate_hz: float = 20.0,
) -> RobotConfig:
    data = {
        "robot": "testbot",
        "sensors": dict(
            sensors
            if sensors is not None
            else {
                "light": {"kind": "light", "count": 4},
                "range": {"kind": "rangefinder", "count": 2},
                "encoder": {"kind": "wheel_encoder"},
            }
        ),
        "motor": {"rate_hz": rate_hz, "moves": MOVES, "duty": duty or []},
        "behaviours": behaviours,
        "backend": {"type": "fake"},
    }
    cfg = RobotConfig.model_validate(data)
    assert cfg.reference_problems() == []
    return cfg


def run_fake(
    config: RobotConfig,
    duration: float,
    *,
    script: Mapping[str, Callable[[float], Any]] | None = None,
    seed: int = 0,
    **kwargs: Any,
) -> tuple[RunResult, FakeBackend, Runtime]:
    backend = FakeBackend(script)
    session = Session(config, backend=backend, seed=seed, duration_s=duration, **kwargs)
    result = run_virtual(session.run())
    return result, backend, session.runtime


@pytest.fixture
def repo() -> Path:
    return REPO
