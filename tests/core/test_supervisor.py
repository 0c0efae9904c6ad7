"""The supervisor at the end of a run: the tasks behaviours started end with them, and one
that ignores cancellation is let go rather than waited for."""

from __future__ import annotations

import asyncio

from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.core.behaviour import Behaviour
from subsume.core.cancel import abandoned
from subsume.core.registry import register
from subsume.core.session import Session
from subsume.core.vtime import VirtualTimeLoop

ENDED: list[str] = []


@register("t_core_starts_helpers")
class StartsHelpers(Behaviour):
    """Starts a helper (which starts one of its own, and one that ignores cancellation),
    keeping no handle on any of them."""

    async def run(self) -> None:
        self.propose("spin_left")

        async def helper(name: str, depth: int) -> None:
            if depth:
                asyncio.get_running_loop().create_task(helper(f"{name}.child", depth - 1))
            try:
                await asyncio.sleep(1e6)
            finally:
                ENDED.append(name)

        async def deaf() -> None:
            while True:
                try:
                    await asyncio.sleep(1e6)
                except asyncio.CancelledError:
                    ENDED.append("deaf: ignored")

        self.helpers = [asyncio.ensure_future(helper("helper", 1)), asyncio.ensure_future(deaf())]
        await asyncio.sleep(1e6)


def test_tasks_a_behaviour_starts_are_cancelled_at_the_end_and_a_deaf_one_is_let_go() -> None:
    ENDED.clear()
    config = make_config([{"name": "parent", "type": "t_core_starts_helpers", "priority": 20}])
    before = abandoned()
    loop = VirtualTimeLoop()
    try:
        result = loop.run_until_complete(
            Session(config, backend=FakeBackend(), duration_s=1.0).run()
        )
        left = [t for t in asyncio.all_tasks(loop) if not t.done()]
    finally:
        loop.close()
    assert result.failures == {}  # a helper is not a behaviour: nobody is failed for it
    assert sorted(ENDED) == ["deaf: ignored", "helper", "helper.child"]
    assert len(left) == 1 and abandoned() == before + 1
    assert loop.get_task_factory() is None  # the run put back the loop's own
