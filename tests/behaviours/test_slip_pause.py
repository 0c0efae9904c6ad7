"""Slip recovery's pause: it looks at every range reading while it waits, ends on time, and
leaves nothing waiting on the range signal when it ends or is cancelled."""

from __future__ import annotations

import asyncio
import random

from subsume.behaviours.slip_recovery import SlipRecovery, SlipRecoveryParams
from subsume.core.behaviour import Inputs
from subsume.core.signals import Signal
from subsume.core.vtime import VirtualTimeLoop


class _Looking(SlipRecovery):
    def setup(self) -> None:
        super().setup()
        self.looked: list[float] = []

    def look(self, now: float) -> None:
        self.looked.append(round(now, 6))
        super().look(now)


def _slip(rng: Signal[tuple[float, float]]) -> _Looking:
    inputs = Inputs({"encoder": Signal("encoder", 0), "drive": Signal("motor", None), "range": rng})
    slip = _Looking("slip", SlipRecoveryParams(), inputs, random.Random(0), {})
    slip.setup()
    return slip


async def _publish_every(rng: Signal[tuple[float, float]], period: float, value: tuple) -> None:
    loop = asyncio.get_running_loop()
    while True:
        await asyncio.sleep(period)
        rng.publish(value, loop.time())


def _run(pause_s: float, cancel_at: float | None = None) -> tuple[_Looking, float, Signal]:
    loop = VirtualTimeLoop()
    rng: Signal[tuple[float, float]] = Signal("range", (0.8, 0.8), period_s=0.25, clock=loop)
    slip = _slip(rng)

    async def main() -> float:
        feed = asyncio.ensure_future(_publish_every(rng, 0.25, (0.8, 0.3)))
        pause = asyncio.ensure_future(slip._pause(pause_s))
        if cancel_at is not None:
            await asyncio.sleep(cancel_at)
            pause.cancel()
        await asyncio.wait([pause])
        ended = loop.time()
        feed.cancel()
        return ended

    try:
        ended = loop.run_until_complete(main())
    finally:
        loop.close()
    return slip, ended, rng


def test_the_pause_looks_at_each_reading_and_ends_on_time() -> None:
    slip, ended, rng = _run(1.1)
    assert slip.looked == [0.25, 0.5, 0.75, 1.0]
    assert ended == 1.1
    assert slip._seen == ("right", 1.0)
    waiter = rng._next
    assert waiter is None or not waiter._callbacks  # type: ignore[attr-defined]


def test_a_reading_at_the_pause_s_end_is_looked_at_before_it_ends() -> None:
    slip, ended, _ = _run(1.0)
    assert slip.looked == [0.25, 0.5, 0.75, 1.0]
    assert ended == 1.0


def test_a_cancelled_pause_stops_looking_and_leaves_no_waiter() -> None:
    slip, ended, rng = _run(5.0, cancel_at=0.6)
    assert ended == 0.6
    assert slip.looked == [0.25, 0.5]
    waiter = rng._next
    assert waiter is None or not waiter._callbacks  # type: ignore[attr-defined]


def test_each_side_counts_the_nearest_of_its_rangefinders() -> None:
    rng: Signal[tuple[float, ...]] = Signal("range", (0.8,) * 4, period_s=0.25)
    inputs = Inputs({"encoder": Signal("encoder", 0), "drive": Signal("motor", None), "range": rng})
    params = SlipRecoveryParams(left_sensors=[0, 2], right_sensors=[1, 3])
    slip = SlipRecovery("slip", params, inputs, random.Random(0), {})
    slip.setup()
    rng.publish((0.8, 0.7, 0.3, 0.8), 1.0)
    slip.look(1.0)
    assert slip._seen == ("left", 1.0)
    rng.publish((0.8, 0.7, 0.8, 0.2), 2.0)
    slip.look(2.0)
    assert slip._seen == ("right", 2.0)
    slip.look(2.0 + rng.stale_after_s + 0.1)  # a stale reading says nothing
    assert slip._seen == ("right", 2.0)
