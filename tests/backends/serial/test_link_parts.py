"""The serial link's small parts on their own: its states, the stale watch and the backoff.

The stale watch runs on the virtual-time loop, so its marks are exact instants.
"""

from __future__ import annotations

import asyncio
import itertools

import pytest

from subsume.backends.serial.reconnect import Backoff, retry
from subsume.backends.serial.staleness import StaleWatch
from subsume.backends.serial.states import LinkState
from subsume.core.vtime import VirtualTimeLoop


def test_the_link_signal_says_up_stale_or_down_for_every_state() -> None:
    reported = {state: state.reported for state in LinkState}
    assert reported == {
        LinkState.IDLE: LinkState.DOWN,
        LinkState.HANDSHAKE: LinkState.DOWN,
        LinkState.UP: LinkState.UP,
        LinkState.STALE: LinkState.STALE,
        LinkState.DOWN: LinkState.DOWN,
        LinkState.CLOSED: LinkState.DOWN,
    }
    assert [s for s in LinkState if s.drives] == [LinkState.UP]
    assert [s for s in LinkState if s.connected] == [LinkState.UP, LinkState.STALE]


def test_each_state_equals_its_string_and_says_what_it_means() -> None:
    assert LinkState("stale") is LinkState.STALE and LinkState.UP == "up"
    assert str(LinkState.DOWN) == "down"
    assert all(state.__doc__ and state.__doc__ != LinkState.__doc__ for state in LinkState)


def _watch_for(silence_after_s: float, *, resume_at_s: float | None = None) -> list[tuple]:
    """What a watch (60 ms stale, 1 s more lost) reports when SENSORS stop at an instant."""
    loop = VirtualTimeLoop()
    calls: list[tuple] = []
    watch = StaleWatch(
        0.06,
        on_stale=lambda silent: calls.append(("stale", round(loop.time(), 4), round(silent, 4))),
        on_lost=lambda silent: calls.append(("lost", round(loop.time(), 4), round(silent, 4))),
    )

    async def board() -> None:
        watch.last_sensors = loop.time()
        watch.start(loop)
        while loop.time() < silence_after_s - 1e-9:  # SENSORS every 20 ms until the silence
            await asyncio.sleep(0.02)
            watch.last_sensors = loop.time()
        if resume_at_s is not None:
            await asyncio.sleep(resume_at_s - loop.time())
            watch.last_sensors = loop.time()
            watch.start(loop)
        await asyncio.sleep(3.0)
        watch.stop()

    try:
        loop.run_until_complete(board())
    finally:
        loop.close()
    return calls


def test_the_watch_marks_stale_after_the_silence_then_lost_a_second_later() -> None:
    assert _watch_for(0.2) == [("stale", 0.26, 0.06), ("lost", 1.26, 1.06)]


def test_sensors_again_before_the_loss_start_the_watch_afresh() -> None:
    calls = _watch_for(0.2, resume_at_s=0.5)
    assert calls == [("stale", 0.26, 0.06), ("stale", 0.56, 0.06), ("lost", 1.56, 1.06)]


def test_the_backoff_doubles_from_the_first_wait_up_to_the_longest() -> None:
    assert list(itertools.islice(Backoff(0.1, 2.0), 7)) == pytest.approx(
        [0.1, 0.2, 0.4, 0.8, 1.6, 2.0, 2.0]
    )
    assert list(itertools.islice(Backoff(0.5, 0.5), 3)) == [0.5, 0.5, 0.5]


def test_retry_waits_before_each_attempt_and_stops_on_success_or_when_unwanted() -> None:
    loop = VirtualTimeLoop()
    tried: list[float] = []

    async def attempt() -> bool:
        tried.append(round(loop.time(), 4))
        return len(tried) == 3

    try:
        assert loop.run_until_complete(retry(attempt, Backoff(0.1, 1.0), wanted=lambda: True))
        assert tried == [0.1, 0.3, 0.7]
        tried.clear()
        wanted = iter([True, True, False])
        done = loop.run_until_complete(
            retry(attempt, Backoff(0.1, 1.0), wanted=lambda: next(wanted))
        )
    finally:
        loop.close()
    assert done is False and len(tried) == 2
