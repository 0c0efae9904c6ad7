"""The clock: one interface over virtual and real time."""

from __future__ import annotations

import asyncio

import pytest

from subsume.clock import clock_of, new_loop


class Still:
    def next_event_time(self) -> float:
        return float("inf")

    def advance_to(self, t: float) -> None:
        return None


def test_a_virtual_clock_runs_a_last_callback_after_everything_else_due_then() -> None:
    loop = new_loop(virtual=True)
    order: list[str] = []

    async def main() -> None:
        clock = clock_of()
        assert clock.virtual and clock.turns is not None
        clock.call_last_at(1.0, lambda: order.append("last"))
        loop.call_at(1.0, lambda: order.append("timer"))
        await asyncio.sleep(2.0)

    try:
        loop.run_until_complete(main())
    finally:
        loop.close()
    assert order == ["timer", "last"]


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


def test_a_real_clock_refuses_a_stepper_and_counts_no_turns() -> None:
    loop = new_loop(virtual=False)
    try:
        clock = clock_of(loop)
        assert not clock.virtual and clock.turns is None
        clock.set_stepper(None)  # nothing to undo
        with pytest.raises(RuntimeError, match="needs virtual time"):
            clock.set_stepper(Still())
    finally:
        loop.close()
