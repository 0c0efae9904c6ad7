"""The virtual clock: when time jumps, what runs last in an instant, and what it relies on."""

from __future__ import annotations

import asyncio
import selectors
import time
import tomllib
from typing import Any

import pytest
from conftest import REPO

from subsume.core.vtime import DeadlockError, StepperError, VirtualTimeLoop, run_virtual


class _Stepper:
    """Publishes at a fixed period and records every instant it was advanced to."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.k = 1
        self.advanced: list[float] = []
        self.seen_at: list[float] = []

    def next_event_time(self) -> float:
        return self.k * self.period_s

    def advance_to(self, t: float) -> None:
        self.advanced.append(t)
        while self.k * self.period_s <= t + 1e-12:
            self.k += 1


def test_an_hour_of_sleep_moves_the_clock_by_exactly_an_hour() -> None:
    async def main() -> float:
        await asyncio.sleep(3600.0)
        return asyncio.get_running_loop().time()

    assert run_virtual(main()) == 3600.0


def test_time_does_not_move_while_callbacks_are_ready() -> None:
    seen: list[float] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()

        def chain(n: int) -> None:
            seen.append(loop.time())
            if n:
                loop.call_soon(chain, n - 1)

        loop.call_soon(chain, 50)
        await asyncio.sleep(1.0)
        seen.append(loop.time())

    run_virtual(main())
    assert seen[:51] == [0.0] * 51
    assert seen[51] == 1.0


def test_the_clock_lands_on_a_timers_own_deadline() -> None:
    # 0.1 + 0.2 is not 0.3 in binary; the jump must reach the deadline itself, not
    # now + (deadline - now), which rounding can leave a hair short of it.
    fired: list[float] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        await asyncio.sleep(0.1)
        deadline = loop.time() + 0.2
        loop.call_at(deadline, lambda: fired.append(loop.time()))
        await asyncio.sleep(1.0)
        assert fired == [deadline]

    run_virtual(main())
    assert len(fired) == 1


def test_a_last_callback_runs_after_every_timer_and_wakeup_of_its_instant() -> None:
    order: list[str] = []

    async def sleeper(name: str, hops: int) -> None:
        await asyncio.sleep(1.0)
        for _ in range(hops):  # each hop is a fresh wakeup at the same instant
            await asyncio.sleep(0)
        order.append(name)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        # Set first, due at the same instant as the sleepers: still runs after them.
        loop.call_last_at(1.0, lambda: order.append(f"last@{loop.time()}"))
        await asyncio.gather(sleeper("a", 3), sleeper("b", 0), sleeper("c", 7))
        await asyncio.sleep(1.0)

    run_virtual(main())
    assert order == ["b", "a", "c", "last@1.0"]


def test_a_last_callback_that_wakes_a_task_lets_it_run_before_time_moves() -> None:
    seen: list[tuple[str, float]] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        event = asyncio.Event()

        async def waiter() -> None:
            await event.wait()
            seen.append(("woken", loop.time()))

        task = loop.create_task(waiter())
        loop.call_last_at(2.0, event.set)
        loop.call_last_at(2.0, lambda: seen.append(("second last", loop.time())))
        await asyncio.sleep(5.0)
        await task

    run_virtual(main())
    assert seen == [("woken", 2.0), ("second last", 2.0)]


def test_a_cancelled_last_callback_never_runs_and_time_does_not_stop_at_it() -> None:
    seen: list[float] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        stepper = _Stepper(10.0)
        loop.set_stepper(stepper)
        cancel = loop.call_last_at(3.0, lambda: seen.append(loop.time()))
        loop.call_last_at(4.0, lambda: seen.append(loop.time()))
        cancel()
        cancel()  # a second time changes nothing
        await asyncio.sleep(5.0)
        seen.extend(stepper.advanced)

    run_virtual(main())
    assert seen == [4.0, 4.0, 5.0]  # the stepper was never advanced to 3.0


def test_a_cancelled_last_callback_is_forgotten() -> None:
    ran: list[float] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)

        def cb() -> None:
            ran.append(loop.time())

        loop.call_last_at(1.0, cb)
        cancel = loop.call_last_at(2.0, cb)
        await asyncio.sleep(1.5)
        cancel()
        await asyncio.sleep(1.0)

    run_virtual(main())
    assert ran == [1.0]


def test_the_stepper_is_advanced_inline_to_every_instant_time_jumps_to() -> None:
    stepper = _Stepper(0.25)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        loop.set_stepper(stepper)
        await asyncio.sleep(0.6)
        stepper.seen_at.append(loop.time())

    run_virtual(main())
    assert stepper.advanced == [0.25, 0.5, 0.6]
    assert stepper.seen_at == [0.6]


def test_a_stepper_that_does_not_move_its_schedule_is_an_error() -> None:
    class Stuck(_Stepper):
        def advance_to(self, t: float) -> None:
            self.advanced.append(t)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        loop.set_stepper(Stuck(0.5))
        await asyncio.sleep(2.0)

    with pytest.raises(StepperError, match="must move its schedule forward"):
        run_virtual(main())


def test_waiting_on_nothing_in_virtual_time_is_a_deadlock() -> None:
    async def main() -> None:
        await asyncio.get_running_loop().create_future()

    with pytest.raises(DeadlockError, match="cannot advance"):
        run_virtual(main())


def test_a_timeout_fires_at_its_virtual_deadline() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        with pytest.raises(TimeoutError):
            async with asyncio.timeout(2.5):
                await loop.create_future()
        return loop.time()

    assert run_virtual(main()) == 2.5


def test_two_runs_interleave_their_timers_identically() -> None:
    def run() -> list[tuple[float, str]]:
        log: list[tuple[float, str]] = []

        async def ticker(name: str, period: float) -> None:
            loop = asyncio.get_running_loop()
            for _ in range(20):
                await asyncio.sleep(period)
                log.append((loop.time(), name))

        async def main() -> None:
            await asyncio.gather(ticker("a", 0.1), ticker("b", 0.15), ticker("c", 0.3))

        run_virtual(main())
        return log

    assert run() == run()


# --- what the clock relies on in asyncio (see subsume.core.vtime._Clock) ----------------------


class _RecordingSelector(selectors.DefaultSelector):  # type: ignore[misc,valid-type]
    """A real selector that records each ``select`` timeout and stops the loop after one."""

    def __init__(self) -> None:
        super().__init__()
        self.timeouts: list[float | None] = []
        self.loop: asyncio.AbstractEventLoop | None = None

    def select(self, timeout: float | None = None) -> Any:
        self.timeouts.append(timeout)
        assert self.loop is not None
        self.loop.stop()  # one pass only: never actually wait
        return super().select(0)


def _first_timeout(setup: Any) -> float | None:
    sel = _RecordingSelector()
    loop = asyncio.SelectorEventLoop(sel)
    sel.loop = loop
    try:
        setup(loop)
        sel.timeouts.clear()
        loop.run_forever()
        return sel.timeouts[0]
    finally:
        loop.close()


def test_asyncio_calls_the_selector_as_the_virtual_clock_relies_on() -> None:
    """Fails loudly on a Python whose event loop asks its selector differently.

    The clock keeps its timers itself and reads ``select(0)`` as "callbacks are ready" and
    None as "nothing is ready: the instant is quiet unless one of the clock's timers is
    due"; it moves time inside ``select``, before the loop runs what is ready.
    """
    noop = lambda: None  # noqa: E731
    assert _first_timeout(lambda loop: loop.call_soon(noop)) == 0
    assert _first_timeout(lambda loop: None) is None

    # On the clock itself: asyncio holds none of its timers (it never asks to wait a
    # while), and a timer that a jump makes due runs at exactly its deadline.
    vloop = VirtualTimeLoop()
    waits: list[float | None] = []
    selector = vloop._clock  # the clock's own selector, not asyncio's attribute
    original = selector.select

    def spy(timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        waits.append(timeout)
        return original(timeout)

    selector.select = spy  # type: ignore[method-assign]
    fired: list[float] = []

    async def main() -> None:
        vloop.call_later(7.0, lambda: fired.append(vloop.time()))
        await asyncio.sleep(10.0)

    try:
        vloop.run_until_complete(main())
    finally:
        vloop.close()
    assert set(waits) == {0, None}
    assert fired == [7.0]


def test_requires_python_has_no_upper_bound() -> None:
    # The clock uses no private part of asyncio: nothing ties it to a range of Pythons.
    meta = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    assert meta["project"]["requires-python"] == ">=3.11"


def _failing_callbacks(loop: asyncio.AbstractEventLoop) -> list[dict[str, Any]]:
    """What the exception handler of ``loop`` is told of two callbacks that raise."""
    seen: list[dict[str, Any]] = []
    loop.set_exception_handler(lambda _loop, context: seen.append(context))

    def boom(x: int) -> None:
        raise ValueError(f"bad {x}")

    async def main() -> None:
        loop.call_soon(boom, 7)
        loop.call_later(0.0, boom, 8)  # a timer, due at once: no wall-clock wait
        for _ in range(3):
            await asyncio.sleep(0)

    try:
        loop.run_until_complete(main())
    finally:
        loop.close()
    return seen


def test_a_failing_callback_reaches_the_exception_handler_as_asyncio_says_it() -> None:
    seen = _failing_callbacks(VirtualTimeLoop())
    told = _failing_callbacks(asyncio.SelectorEventLoop())  # asyncio's own, on the wall clock
    assert [str(c["exception"]) for c in seen] == ["bad 7", "bad 8"]
    assert [c["message"] for c in seen] == [c["message"] for c in told]
    assert seen[0]["message"].startswith("Exception in callback ")
    assert all(isinstance(c["handle"], asyncio.Handle) for c in seen)


def test_many_cancelled_timers_never_fire_and_do_not_pile_up() -> None:
    loop = VirtualTimeLoop()
    fired: list[float] = []

    async def main() -> int:
        # A wait_for per reading that times out rarely: most timers end cancelled.
        handles = [loop.call_later(10.0 + i, fired.append, i) for i in range(300)]
        for h in handles[:250]:
            h.cancel()
        most = 0
        for _ in range(2000):
            loop.call_later(60.0, fired.append, -1).cancel()
            await asyncio.sleep(0.01)
            most = max(most, len(loop._clock.timers))
        return most

    try:
        most = loop.run_until_complete(main())
        loop.run_until_complete(asyncio.sleep(400.0))
    finally:
        loop.close()
    assert most < 600  # the clock's record of timers is swept, not 2,000 long
    assert fired == list(range(250, 300))


def test_switching_to_debug_mode_mid_run_keeps_time_and_order() -> None:
    loop = VirtualTimeLoop()
    seen: list[tuple[str, float]] = []

    async def ticker(name: str, period: float) -> None:
        for _ in range(4):
            await asyncio.sleep(period)
            seen.append((name, loop.time()))

    async def main() -> None:
        loop.call_later(1.5, loop.set_debug, True)
        await asyncio.gather(ticker("a", 1.0), ticker("b", 0.75))

    try:
        loop.run_until_complete(main())
    finally:
        loop.close()
    assert seen == sorted(seen, key=lambda e: e[1])
    assert [t for n, t in seen if n == "a"] == [1.0, 2.0, 3.0, 4.0]
    assert [t for n, t in seen if n == "b"] == [0.75, 1.5, 2.25, 3.0]


def test_a_paced_loop_waits_for_the_wall_clock_and_lands_on_the_instants() -> None:
    # pace=100: a virtual second takes at least 10 ms of wall time (a busy machine can only
    # make it longer); the instants are the same as unpaced.
    loop = VirtualTimeLoop(pace=100.0)
    seen: list[float] = []

    async def main() -> None:
        for _ in range(3):
            await asyncio.sleep(0.25)
            seen.append(loop.time())

    try:
        t0 = time.monotonic()
        loop.run_until_complete(main())
        wall = time.monotonic() - t0
    finally:
        loop.close()
    assert seen == [0.25, 0.5, 0.75]
    assert wall >= 0.75 / 100.0 * 0.9


def test_a_timer_cancelled_once_due_but_before_it_runs_never_runs() -> None:
    loop = VirtualTimeLoop()
    ran: list[str] = []

    async def main() -> None:
        # Both are due at 1.0 and handed to the ready queue together; the first runs first
        # (the order they were set in) and cancels the second, as asyncio honours.
        loop.call_at(1.0, lambda: (ran.append("first"), second.cancel()))
        second = loop.call_at(1.0, lambda: ran.append("second"))
        third = loop.call_at(1.0, lambda: ran.append("third"))
        await asyncio.sleep(2.0)
        assert second.cancelled() and not third.cancelled()

    try:
        loop.run_until_complete(main())
    finally:
        loop.close()
    assert ran == ["first", "third"]
