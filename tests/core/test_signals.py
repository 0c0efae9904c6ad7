"""A signal's age and staleness: stale once no update came for ``stale_after_s``."""

from __future__ import annotations

import asyncio
import math

import pytest

from subsume.core.signals import Signal, SignalBus
from subsume.core.vtime import run_virtual


def test_a_signal_is_stale_until_its_first_update() -> None:
    sig: Signal[float] = Signal("light", 0.0, period_s=0.25, stale_after_periods=4)
    assert sig.age(100.0) == math.inf
    assert sig.is_stale(100.0)
    assert sig.is_stale(-1e9)


def test_a_signal_goes_stale_only_after_stale_after_s_without_an_update() -> None:
    # 0.25 s and 4 periods: exactly 1 s in binary floating point, so the boundary is exact.
    sig: Signal[float] = Signal("light", 0.0, period_s=0.25, stale_after_periods=4)
    assert sig.stale_after_s == 1.0
    sig.publish(0.5, 2.0)
    assert sig.age(2.75) == 0.75
    assert sig.age(3.0) == 1.0
    assert not sig.is_stale(2.0)
    assert not sig.is_stale(3.0)  # an update exactly stale_after_s ago is still in time
    assert sig.is_stale(3.0 + 2**-40)
    sig.publish(0.6, 3.5)  # a new reading makes it fresh again
    assert sig.age(4.0) == 0.5
    assert not sig.is_stale(4.0)
    assert sig.is_stale(4.75)


def test_stale_after_periods_scales_the_allowance() -> None:
    quick: Signal[int] = Signal("a", 0, period_s=0.5, stale_after_periods=1)
    patient: Signal[int] = Signal("b", 0, period_s=0.5, stale_after_periods=8)
    for sig in (quick, patient):
        sig.publish(1, 10.0)
    assert quick.is_stale(10.75) and not patient.is_stale(10.75)
    assert patient.is_stale(14.25) and not patient.is_stale(14.0)


def test_without_a_time_is_stale_asks_the_bound_loops_clock() -> None:
    async def probe() -> tuple[bool, bool, bool]:
        loop = asyncio.get_running_loop()
        sig: Signal[float] = Signal("range", 0.0, period_s=0.25, stale_after_periods=4)
        sig.bind(loop)
        await asyncio.sleep(10.0)  # virtual time: the clock now reads 10 s
        sig.publish(0.3, loop.time())
        fresh = sig.is_stale()
        await asyncio.sleep(1.0)
        at_the_limit = sig.is_stale()
        await asyncio.sleep(0.125)
        return fresh, at_the_limit, sig.is_stale()

    assert run_virtual(probe()) == (False, False, True)


def test_a_signal_counts_its_updates_and_allows_three_periods_by_default() -> None:
    sig: Signal[int] = Signal("sonar", 0, period_s=0.5)
    assert sig.updates == 0
    assert sig.stale_after_s == 1.5
    sig.publish(1, 1.0)
    sig.publish(2, 1.5)
    assert sig.updates == 2 and sig.value == 2 and sig.stamp == 1.5


def test_every_waiter_gets_the_next_reading_and_one_that_gave_up_is_skipped() -> None:
    async def main() -> tuple[list[float], bool]:
        sig: Signal[float] = Signal("light", 0.0, period_s=0.1)
        first, second = sig.next(), sig.next()
        assert first is second  # one future shared by every waiter
        loop = asyncio.get_running_loop()
        loop.call_later(0.1, sig.publish, 0.5, 0.1)
        got = [await first]
        late = sig.next()
        late.cancel()  # a waiter that timed out
        sig.publish(0.7, 0.2)  # does not raise
        fresh = sig.next()
        loop.call_later(0.1, sig.publish, 0.9, 0.3)
        got.append(await fresh)
        return got, fresh is not late

    assert run_virtual(main()) == ([0.5, 0.9], True)


def test_a_bus_holds_each_signal_once_by_name() -> None:
    bus = SignalBus()
    light = bus.add(Signal("light", 0.0, period_s=0.1))
    bus.add(Signal("range", 1.0, period_s=0.1))
    with pytest.raises(ValueError, match="signal 'light' is declared twice"):
        bus.add(Signal("light", 0.0, period_s=0.2))
    assert bus["light"] is light and list(bus) == ["light", "range"] and len(bus) == 2
    assert repr(light) == "Signal('light', value=0.0, stamp=-inf)"
