"""Ending tasks within a bound, and giving up on those that ignore cancellation."""

from __future__ import annotations

import asyncio
import contextlib
import subprocess
import sys
import time
from typing import Any

from conftest import REPO

from subsume.core import cancel
from subsume.core.clock import new_loop

_DEAF = """
import asyncio
from subsume.core.vtime import abandoned, run_virtual

async def deaf():
    while True:
        try:
            await asyncio.sleep(1.0)
        except asyncio.CancelledError:
            pass  # goes on

async def main():
    asyncio.get_running_loop().create_task(deaf())
    await asyncio.sleep(0.1)

run_virtual(main())
print("abandoned", abandoned())
"""


def test_an_abandoned_task_is_not_reported_as_destroyed_at_exit() -> None:
    # Without the hush, asyncio logs "Task was destroyed but it is pending!" as the
    # interpreter closes the abandoned task at exit.
    done = subprocess.run(
        [sys.executable, "-c", _DEAF],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["abandoned", "1"]
    assert done.stderr == ""


# The same, in this process: what the bound returns, and the exit hook's two halves.


async def deaf(log: list[str]) -> None:
    try:
        while True:
            try:
                await asyncio.sleep(1.0)
            except asyncio.CancelledError:
                log.append("ignored")
    finally:
        log.append("closed")


def test_the_bound_returns_the_tasks_that_ignore_cancellation_and_only_them() -> None:
    loop = new_loop(virtual=True)
    log: list[str] = []

    async def main() -> tuple[set[Any], set[Any], float]:
        quick = asyncio.create_task(asyncio.sleep(0.1))
        stubborn = asyncio.create_task(deaf(log))
        await asyncio.sleep(0)
        stubborn.cancel()
        t0 = loop.time()
        left = await cancel.wait_bounded([quick, stubborn], 0.5)
        assert quick.done()
        none_left = await cancel.wait_bounded([quick], 0.5)
        waited = loop.time() - t0
        stubborn.cancel()
        await cancel.wait_bounded([stubborn], 0.1)
        return left, none_left, waited

    try:
        left, none_left, waited = loop.run_until_complete(main())
    finally:
        loop.set_exception_handler(lambda _loop, _context: None)  # the stubborn one, left
        for task in asyncio.all_tasks(loop):
            task.get_coro().close()  # type: ignore[union-attr]
        loop.close()
    assert len(left) == 1 and not next(iter(left)).done()
    assert none_left == set()
    assert waited == 0.5  # the loop's own bound: virtual time stops at 0.5 s
    assert log[:2] == ["ignored", "ignored"]


def test_at_exit_an_abandoned_task_is_closed_and_its_report_hushed() -> None:
    loop = new_loop(virtual=True)
    log: list[str] = []
    reports: list[str] = []
    loop.set_exception_handler(lambda _loop, context: reports.append(context["message"]))
    task = loop.create_task(deaf(log))
    loop.run_until_complete(asyncio.sleep(0))
    before = cancel.abandoned()
    cancel.abandon(task)
    assert cancel.abandoned() == before + 1
    cancel._close_abandoned()
    assert cancel.abandoned() == 0
    assert log == ["closed"]  # its finally ran, while the interpreter is whole
    handler = loop.get_exception_handler()
    assert getattr(handler, "func", None) is cancel._hush
    assert handler is not None
    handler(loop, {"message": "Task was destroyed but it is pending!", "task": task})
    assert reports == []
    handler(loop, {"message": "Task was destroyed but it is pending!", "task": object()})
    handler(loop, {"message": "something else", "task": task})
    assert reports == ["Task was destroyed but it is pending!", "something else"]
    loop.close()


async def _spinning_deaf() -> None:
    # Ignores cancellation and keeps virtual time still: only the wall-clock bound ends it.
    while True:
        with contextlib.suppress(asyncio.CancelledError):
            await asyncio.sleep(0)


def test_bounds_under_way_together_each_end_on_the_wall_clock() -> None:
    # Two runs ending at once on one loop, each waiting for a task that spins: each bound
    # lets go of its own after its wall-clock time, the shorter one first.
    loop = new_loop(virtual=True)
    ended: list[str] = []

    async def wait(name: str, task: asyncio.Task[None], bound_s: float) -> None:
        task.cancel()
        left = await cancel.wait_bounded([task], bound_s)
        assert left == {task}
        ended.append(name)

    async def main() -> float:
        spinners = [asyncio.create_task(_spinning_deaf()) for _ in range(2)]
        await asyncio.sleep(0)
        t0 = loop.time()
        await asyncio.gather(wait("long", spinners[0], 0.3), wait("short", spinners[1], 0.1))
        return loop.time() - t0

    wall0 = time.monotonic()
    try:
        waited = loop.run_until_complete(main())
    finally:
        loop.set_exception_handler(lambda _loop, _context: None)
        for task in asyncio.all_tasks(loop):
            task.get_coro().close()  # type: ignore[union-attr]
        loop.close()
    assert ended == ["short", "long"]
    assert waited == 0.0  # virtual time stood still: the wall clock ended both
    assert time.monotonic() - wall0 < 5.0  # 0.3 s, with room for a loaded machine
