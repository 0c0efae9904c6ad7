"""The clock a run asks of its loop: virtual time or the wall clock, behind one interface."""

from __future__ import annotations

import asyncio

import pytest

from subsume.core.clock import clock_of, new_loop


class _Stepper:
    def __init__(self) -> None:
        self.advanced: list[float] = []

    def next_event_time(self) -> float:
        return 0.5 * (len(self.advanced) + 1)

    def advance_to(self, t: float) -> None:
        self.advanced.append(t)


def test_a_virtual_clock_runs_a_last_callback_after_the_instants_tasks_and_steps() -> None:
    loop = new_loop(virtual=True)
    order: list[str] = []
    stepper = _Stepper()

    async def main() -> None:
        clock = clock_of()
        assert clock.virtual and clock.time() == 0.0
        clock.set_stepper(stepper)
        clock.call_last_at(1.0, lambda: order.append(f"last at {clock.time()}"))
        cancel = clock.call_last_at(1.5, lambda: order.append("cancelled"))
        cancel()
        await asyncio.sleep(1.0)
        order.append(f"task at {clock.time()}")
        await asyncio.sleep(1.0)
        clock.set_stepper(None)
        assert clock.turns is not None and clock.turns >= 1

    try:
        loop.run_until_complete(main())
    finally:
        loop.close()
    assert order == ["task at 1.0", "last at 1.0"]
    assert stepper.advanced == [0.5, 1.0, 1.5, 2.0]


def test_a_paced_virtual_loop_keeps_its_instants() -> None:
    loop = new_loop(virtual=True, pace=1000.0)
    try:
        loop.run_until_complete(asyncio.sleep(0.5))
        assert clock_of(loop).time() == 0.5
    finally:
        loop.close()


def test_the_wall_clock_calls_at_the_time_refuses_a_stepper_and_counts_no_turns() -> None:
    loop = new_loop(virtual=False)
    ran: list[str] = []

    async def main() -> None:
        clock = clock_of()
        assert not clock.virtual and clock.turns is None
        assert clock.time() == pytest.approx(loop.time(), abs=0.1)
        clock.call_last_at(clock.time(), lambda: ran.append("due"))
        clock.call_last_at(clock.time(), lambda: ran.append("cancelled"))()
        clock.set_stepper(None)  # nothing to undo
        with pytest.raises(RuntimeError, match="_Stepper needs virtual time"):
            clock.set_stepper(_Stepper())
        await asyncio.sleep(0.01)

    try:
        loop.run_until_complete(main())
    finally:
        loop.close()
    assert ran == ["due"]


def test_clock_of_no_loop_outside_a_running_one_is_an_error() -> None:
    with pytest.raises(RuntimeError, match="no running event loop"):
        clock_of()


@pytest.mark.parametrize("virtual", [True, False])
def test_a_cancelled_call_never_runs(virtual: bool) -> None:
    loop = new_loop(virtual=virtual)
    ran: list[str] = []

    async def main() -> None:
        clock = clock_of()
        when = clock.time()  # due at once: no wall-clock wait in real time either
        cancel = clock.call_last_at(when, lambda: ran.append("cancelled"))
        cancel()
        done = asyncio.get_running_loop().create_future()
        # Due at the same instant and set later: it runs after the first would have.
        clock.call_last_at(when, lambda: done.set_result(None))
        await done

    try:
        loop.run_until_complete(main())
    finally:
        loop.close()
    assert ran == []


def test_the_wall_clock_keeps_its_own_pace_and_is_never_behind() -> None:
    loop = new_loop(virtual=False)
    try:
        clock = clock_of(loop)
        assert clock.follows_wall and clock.lag() == 0.0
        clock.set_pace(1.0)  # its own: nothing to do
        for pace in (2.0, None):
            with pytest.raises(RuntimeError, match="the wall clock runs at its own pace"):
                clock.set_pace(pace)
    finally:
        loop.close()


def test_virtual_time_follows_the_wall_only_while_paced() -> None:
    loop = new_loop(virtual=True)
    try:
        clock = clock_of(loop)
        assert clock.virtual and not clock.follows_wall and clock.lag() == 0.0
        assert clock.turns == 0
        clock.set_pace(1.0)
        assert clock.follows_wall
        clock.set_pace(None)
        assert not clock.follows_wall
    finally:
        loop.close()
