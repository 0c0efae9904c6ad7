"""The control loop on its own, in virtual time: when it iterates, and how it ends."""

from __future__ import annotations

import asyncio

import pytest

from subsume.core.clock import clock_of
from subsume.core.loop import ControlLoop
from subsume.core.vtime import run_virtual


def loop_of(**options: object) -> ControlLoop:
    return ControlLoop(clock_of(), period=0.1, late_s=0.5, on_late=print, **options)  # type: ignore[arg-type]


def test_it_iterates_once_a_period_from_t0_the_number_of_times_asked() -> None:
    async def main() -> list[float]:
        times: list[float] = []
        await loop_of().run(lambda now: times.append(round(now, 9)) is not None, 0.0, 3)
        await loop_of().run(lambda now: times.append(-1.0) is not None, 0.0, 0)
        return times

    assert run_virtual(main()) == [0.1, 0.2, 0.3]


def test_an_iteration_that_says_stop_ends_the_run_and_one_that_raises_ends_it_too() -> None:
    async def main() -> tuple[list[float], float]:
        times: list[float] = []
        await loop_of().run(lambda now: times.append(now) or len(times) == 2, 0.0, 10)

        def broken(now: float) -> bool:
            raise ZeroDivisionError

        with pytest.raises(ZeroDivisionError):
            await loop_of().run(broken, asyncio.get_running_loop().time(), 10)
        return times, asyncio.get_running_loop().time()

    times, end = run_virtual(main())
    assert len(times) == 2 and end == pytest.approx(0.3)


def test_on_change_a_changed_proposal_is_iterated_at_once_and_once_per_instant() -> None:
    async def main() -> list[float]:
        control = loop_of(on_change=True)
        times: list[float] = []

        def iterate(now: float) -> bool:
            times.append(round(now, 9))
            return now > 0.25

        async def change() -> None:
            await asyncio.sleep(0.15)
            control.changed()
            control.changed()  # a second change in the same instant: one iteration
            await asyncio.sleep(0.1)  # 0.25: due with the periodic one too

        changes = asyncio.create_task(change())
        await control.run(iterate, 0.0, 10)
        await changes
        control.changed()  # after the run: nothing
        return times

    assert run_virtual(main()) == [0.1, 0.15, 0.2, 0.3]


def test_on_change_a_deadline_brings_an_iteration_at_its_time() -> None:
    async def main() -> list[float]:
        times: list[float] = []
        control = loop_of(on_change=True, deadline=lambda now: 0.33 if now < 0.33 else 1e9)
        await control.run(lambda now: times.append(round(now, 9)) is None and now > 0.35, 0.0, 10)
        return times

    assert run_virtual(main()) == [0.1, 0.2, 0.3, 0.33, 0.4]


def test_on_change_a_takeover_that_says_stop_ends_the_run() -> None:
    async def main() -> list[float]:
        control = loop_of(on_change=True)
        times: list[float] = []

        async def change() -> None:
            await asyncio.sleep(0.15)
            control.changed()

        task = asyncio.create_task(change())
        await control.run(lambda now: times.append(round(now, 9)) is None and now > 0.12, 0.0, 10)
        await task
        return times

    assert run_virtual(main()) == [0.1, 0.15]
