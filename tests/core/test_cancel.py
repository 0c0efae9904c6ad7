"""Ending tasks within a bound, and giving up on those that ignore cancellation."""

from __future__ import annotations

import subprocess
import sys

from conftest import REPO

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
