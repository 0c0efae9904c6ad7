"""The supervisor at the end of a run: the tasks behaviours started end with them, and one
that ignores cancellation is let go rather than waited for."""

from __future__ import annotations

import asyncio
from typing import Any, ClassVar

import pytest
from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.core.behaviour import Behaviour
from subsume.core.cancel import abandoned
from subsume.core.registry import register
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.supervisor import Supervisor
from subsume.core.vtime import VirtualTimeLoop, run_virtual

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


@register("t_core_fault")
class Fault(Behaviour):
    """Drives forward, then at 0.5 s does what its name (``self.name``) says."""

    TORN_DOWN: ClassVar[list[str]] = []

    async def run(self) -> None:
        self.propose("forward")
        await asyncio.sleep(0.5)
        if self.name == "cancels_itself":
            raise asyncio.CancelledError
        if self.name == "interrupted":
            raise KeyboardInterrupt
        if self.name == "returns":
            return
        if self.name == "spins":
            while True:
                await asyncio.sleep(0)  # virtual time stands still
        await asyncio.sleep(1e6)

    def teardown(self) -> None:
        Fault.TORN_DOWN.append(self.name)
        if self.name == "bad_teardown":
            raise RuntimeError("teardown broke")


def run_fault(name: str, **session: Any) -> RunResult:
    Fault.TORN_DOWN.clear()
    config = make_config([{"name": name, "type": "t_core_fault", "priority": 20}])
    return run_virtual(Session(config, backend=FakeBackend(), duration_s=2.0, **session).run())


def test_a_behaviour_that_raises_cancelled_error_itself_fails_and_the_run_goes_on() -> None:
    result = run_fault("cancels_itself")
    assert result.failures == {
        "cancels_itself": "CancelledError (raised by the behaviour, not a stop)"
    }
    assert result.stopped_by == "duration" and Fault.TORN_DOWN == ["cancels_itself"]


def test_ctrl_c_inside_a_behaviour_stops_the_run_without_failing_it() -> None:
    result = run_fault("interrupted")
    assert result.stopped_by == "interrupted" and result.failures == {}
    assert result.sim_time_s == pytest.approx(0.5, abs=0.06)


def test_a_behaviour_whose_run_returns_is_done_for_good_and_says_so() -> None:
    result = run_fault("returns")
    assert result.failures == {} and result.stopped_by == "duration"
    assert [e.data for e in result.events if e.kind == "done"] == [{"behaviour": "returns"}]


def test_a_teardown_that_raises_is_logged_and_the_run_ends_as_it_would(
    caplog: pytest.LogCaptureFixture,
) -> None:
    result = run_fault("bad_teardown")
    assert result.failures == {} and result.stopped_by == "duration"
    assert "behaviour 'bad_teardown' teardown failed: RuntimeError: teardown broke" in caplog.text


def test_a_behaviour_that_keeps_virtual_time_still_is_failed_by_the_watchdog() -> None:
    # The watchdog measures wall time: this takes hang_after_s (0.3 s) of it.
    result = run_fault("spins", hang_after_s=0.3)
    [(name, failure)] = result.failures.items()
    assert name == "spins" and failure.startswith("BehaviourHang: ")
    assert result.stopped_by == "duration" and result.sim_time_s == pytest.approx(2.0)


def test_a_stall_outside_every_behaviour_is_logged_and_recorded(
    caplog: pytest.LogCaptureFixture,
) -> None:
    events: list[tuple[str, dict[str, Any]]] = []
    supervisor = Supervisor(
        1.0, emit=lambda kind, data: events.append((kind, data)), leave=print, stop_run=print
    )
    assert supervisor.watchdog.on_stall is not None
    supervisor.watchdog.on_stall("stepper", 1.25)
    supervisor.watchdog.on_stall(None, 2.5)
    assert events == [
        ("watchdog", {"task": "stepper", "stalled_s": 1.25}),
        ("watchdog", {"task": None, "stalled_s": 2.5}),
    ]
    assert "the event loop was held for 1.25 s by stepper, not by a behaviour" in caplog.text
    assert "held for 2.50 s by a callback" in caplog.text


class _Sleeper(Behaviour):
    """Starts a helper and sleeps; says when each of them ends."""

    ENDED: ClassVar[list[str]] = []

    async def run(self) -> None:
        async def helper() -> None:
            try:
                await asyncio.sleep(1e6)
            finally:
                self.ENDED.append(f"{self.name}.helper")

        self.helper = asyncio.ensure_future(helper())
        try:
            await asyncio.sleep(1e6)
        finally:
            self.ENDED.append(self.name)


def test_runs_sharing_a_loop_each_end_only_their_own_tasks() -> None:
    # A team: several runs on one loop. The first one ending cancels its behaviour and the
    # helper it started, and nothing of the others', which end later with theirs.
    _Sleeper.ENDED.clear()

    def supervisor() -> Supervisor:
        return Supervisor(
            float("inf"), emit=lambda kind, data: None, leave=lambda b: None, stop_run=print
        )

    async def main() -> tuple[list[str], list[str]]:
        loop = asyncio.get_running_loop()
        first, second = supervisor(), supervisor()
        first.begin(loop)
        second.begin(loop)
        for sup, name in ((first, "a"), (second, "b")):
            sup.start(_Sleeper(name, None, {}, None, {}))  # type: ignore[arg-type]
        await asyncio.sleep(1.0)
        await first.finish()
        after_first = list(_Sleeper.ENDED)
        await asyncio.sleep(1.0)
        await second.finish()
        return after_first, list(_Sleeper.ENDED)

    loop = VirtualTimeLoop()
    try:
        after_first, after_both = loop.run_until_complete(main())
        factory = loop.get_task_factory()
    finally:
        loop.close()
    assert sorted(after_first) == ["a", "a.helper"]
    assert sorted(after_both) == ["a", "a.helper", "b", "b.helper"]
    assert factory is None  # the last run to end put back the loop's own
