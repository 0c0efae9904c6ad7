"""The watchdog's parts, each on its own: thresholds, messages, which task is to blame.

The end-to-end hangs (a thread, a signal, a wall second) are in tests/hardening; here each
decision the watchdog makes is asked directly, on a loop the test controls.
"""

from __future__ import annotations

import asyncio
import signal
import threading
import time
from collections.abc import Callable, Coroutine
from types import SimpleNamespace
from typing import Any

import pytest

from subsume.core.clock import new_loop
from subsume.core.watchdog import (
    REAL_TIME_HANG_PERIODS,
    VIRTUAL_TIME_HANG_AFTER_S,
    BehaviourHang,
    StallTimer,
    Watchdog,
    _idle,
    _ready_at_once,
    default_hang_after_s,
)


def on_loop(make: Callable[[asyncio.AbstractEventLoop], Coroutine[Any, Any, Any]]) -> Any:
    loop = new_loop(virtual=True)
    try:
        return loop.run_until_complete(make(loop))
    finally:
        loop.close()


async def spin() -> None:
    while True:
        await asyncio.sleep(0)


async def wait_for(fut: asyncio.Future[None]) -> None:
    await fut


def test_a_virtual_run_counts_as_hung_after_one_wall_second_whatever_its_rate() -> None:
    assert default_hang_after_s(20.0, 2.0, virtual=True) == VIRTUAL_TIME_HANG_AFTER_S == 1.0
    assert default_hang_after_s(200.0, 50.0, virtual=True) == 1.0


def test_a_real_time_run_counts_as_hung_after_ten_periods_or_twice_the_late_bound() -> None:
    assert REAL_TIME_HANG_PERIODS == 10.0
    assert default_hang_after_s(20.0, 2.0, virtual=False) == pytest.approx(0.5)
    assert default_hang_after_s(20.0, 5.0, virtual=False) == pytest.approx(0.5)
    assert default_hang_after_s(20.0, 8.0, virtual=False) == pytest.approx(0.8)
    assert default_hang_after_s(10.0, 1.0, virtual=False) == pytest.approx(1.0)


def test_a_hang_names_its_threshold_not_the_measured_stall() -> None:
    hang = BehaviourHang("spinner", 0.5, 0.73)
    assert str(hang) == "hung: no await for 0.5 s"
    assert (hang.behaviour, hang.hang_after_s, hang.stalled_s, hang.busy) == (
        "spinner",
        0.5,
        0.73,
        False,
    )


def test_a_busy_hang_says_virtual_time_stood_still_and_what_to_await() -> None:
    hang = BehaviourHang("spinner", 1.0, 1.2, busy=True)
    assert hang.busy is True
    assert str(hang).startswith("never let virtual time advance for 1 s: each await was ready")
    assert "asyncio.sleep(period)" in str(hang)


def test_a_task_at_sleep_0_is_ready_at_once_and_one_awaiting_a_future_is_not() -> None:
    async def main(loop: asyncio.AbstractEventLoop) -> tuple[bool, bool, bool]:
        fut: asyncio.Future[None] = loop.create_future()
        spinning = asyncio.create_task(spin())
        waiting = asyncio.create_task(wait_for(fut))
        finished = asyncio.create_task(asyncio.sleep(0))
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        result = (_ready_at_once(spinning), _ready_at_once(waiting), _ready_at_once(finished))
        spinning.cancel()
        fut.set_result(None)
        await asyncio.gather(spinning, waiting, return_exceptions=True)
        return result

    assert on_loop(main) == (True, False, False)


def test_only_a_loop_waiting_in_its_selector_is_idle() -> None:
    def frame(filename: str) -> Any:
        return SimpleNamespace(f_code=SimpleNamespace(co_filename=filename))

    assert _idle(frame("/usr/lib/python3.11/selectors.py"))
    assert not _idle(frame("/work/behaviour.py"))
    assert not _idle(None)


def blame(
    dog: Watchdog, *, beats_then: int, names: tuple[str, ...] = ("behaviour:spin",)
) -> list[str]:
    """Run ``_blame_busy`` on a loop with a spinning task per name and a waiting behaviour;
    return what was cancelled, as ``name: message``."""

    async def main(loop: asyncio.AbstractEventLoop) -> list[str]:
        fut: asyncio.Future[None] = loop.create_future()
        tasks = [asyncio.create_task(spin(), name=n) for n in names]
        tasks.append(asyncio.create_task(wait_for(fut), name="behaviour:waits"))
        await asyncio.sleep(0)
        dog._loop = loop
        dog._blame_busy(beats_then, 1.5)
        await asyncio.sleep(0)
        cancelled = [f"{t.get_name()}: {t.exception()}" for t in tasks if t.done()]
        fut.set_result(None)
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        return [c for c in cancelled if c]

    return on_loop(main)  # type: ignore[no-any-return]


def test_a_behaviour_that_keeps_virtual_time_still_is_handed_to_on_busy() -> None:
    busy: list[tuple[str, BehaviourHang]] = []
    stalls: list[tuple[str | None, float]] = []
    dog = Watchdog(
        hang_after_s=0.5,
        on_busy=lambda task, hang: busy.append((task.get_name(), hang)),
        on_stall=lambda name, s: stalls.append((name, s)),
    )
    dog.beats = 7
    blame(dog, beats_then=7, names=("behaviour:b", "behaviour:a", "helper"))
    assert [name for name, _ in busy] == ["behaviour:a", "behaviour:b"]
    hang = busy[0][1]
    assert (hang.behaviour, hang.hang_after_s, hang.stalled_s, hang.busy) == ("a", 0.5, 1.5, True)
    assert stalls == []


def test_without_on_busy_the_busy_behaviour_is_cancelled_with_the_hang_as_message() -> None:
    dog = Watchdog(hang_after_s=0.5)
    dog.beats = 3

    async def main(loop: asyncio.AbstractEventLoop) -> tuple[bool, bool]:
        task = asyncio.create_task(spin(), name="behaviour:spin")
        await asyncio.sleep(0)
        dog._loop = loop
        dog._blame_busy(3, 1.5)
        result = await asyncio.gather(task, return_exceptions=True)
        return isinstance(result[0], asyncio.CancelledError), task.cancelled()

    assert on_loop(main) == (True, True)


def test_a_loop_that_moved_on_or_has_no_busy_behaviour_blames_nobody() -> None:
    busy: list[object] = []
    stalls: list[tuple[str | None, float]] = []
    dog = Watchdog(
        hang_after_s=0.5,
        on_busy=lambda task, hang: busy.append(task),
        on_stall=lambda name, s: stalls.append((name, s)),
    )
    dog.beats = 8
    blame(dog, beats_then=7)  # the control loop iterated since the thread looked
    assert busy == [] and stalls == []
    blame(dog, beats_then=8, names=("helper",))  # spinning, but not a behaviour
    assert busy == [] and stalls == [(None, 1.5)]


def hold_loop(
    dog: Watchdog, act: Callable[[], None], *, task_name: str | None, suspect: int
) -> list[object]:
    """Run ``act`` (what the watchdog does to a hung loop) from inside a task named
    ``task_name`` (None: a plain callback) on a loop: "returned", or the hang it raised."""
    seen: list[object] = []

    async def main(loop: asyncio.AbstractEventLoop) -> list[object]:
        dog._loop = loop
        dog._suspect = suspect
        dog._stalled_s = 0.9

        def held() -> None:
            try:
                act()
                seen.append("returned")
            except BehaviourHang as exc:
                seen.append(exc)

        async def in_task() -> None:
            held()

        if task_name is None:
            loop.call_soon(held)
        else:
            await asyncio.create_task(in_task(), name=task_name)
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        return seen

    return on_loop(main)  # type: ignore[no-any-return]


def interrupt(dog: Watchdog, *, task_name: str | None, suspect: int) -> list[object]:
    """Call the SIGUSR1 handler from inside a task (or a plain callback) on a loop."""
    return hold_loop(
        dog, lambda: dog._interrupted(signal.SIGUSR1, None), task_name=task_name, suspect=suspect
    )


def test_the_interrupt_raises_the_hang_inside_the_behaviour_that_holds_the_loop() -> None:
    dog = Watchdog(hang_after_s=0.25)
    dog.beats = 4
    [hang] = interrupt(dog, task_name="behaviour:spin", suspect=4)
    assert isinstance(hang, BehaviourHang)
    assert (hang.behaviour, hang.hang_after_s, hang.stalled_s) == ("spin", 0.25, 0.9)
    assert str(hang) == "hung: no await for 0.25 s"
    assert dog._suspect == -1  # one interrupt, one hang


def test_the_interrupt_does_nothing_once_the_loop_moved_on() -> None:
    dog = Watchdog(hang_after_s=0.25)
    dog.beats = 5
    assert interrupt(dog, task_name="behaviour:spin", suspect=4) == ["returned"]
    assert interrupt(dog, task_name="behaviour:spin", suspect=-1) == ["returned"]


def test_a_loop_held_outside_any_behaviour_is_reported_with_the_holder_s_name() -> None:
    stalls: list[tuple[str | None, float]] = []
    dog = Watchdog(hang_after_s=0.25, on_stall=lambda name, s: stalls.append((name, s)))
    dog.beats = 2
    assert interrupt(dog, task_name="stepper", suspect=2) == ["returned"]
    assert stalls == [("stepper", 0.9)]


def test_a_plain_callback_holding_the_loop_is_reported_as_such() -> None:
    stalls: list[tuple[str | None, float]] = []
    dog = Watchdog(hang_after_s=0.25, on_stall=lambda name, s: stalls.append((name, s)))
    dog.beats = 2
    assert interrupt(dog, task_name=None, suspect=2) == ["returned"]
    assert stalls == [(None, 0.9)]


def test_start_installs_the_handler_and_stop_puts_the_previous_one_back() -> None:
    def previous(signum: int, frame: object) -> None:
        pass

    old = signal.signal(signal.SIGUSR1, previous)
    loop = new_loop(virtual=True)
    try:
        dog = Watchdog(hang_after_s=5.0)
        assert not dog.armed
        assert dog.start(loop) is True
        assert dog.armed
        assert signal.getsignal(signal.SIGUSR1) == dog._interrupted
        assert any(t.name == "subsume-watchdog" and t.daemon for t in threading.enumerate())
        with pytest.raises(RuntimeError, match="already running"):
            dog.start(loop)
        dog.stop()
        assert not dog.armed
        assert signal.getsignal(signal.SIGUSR1) is previous
        assert dog._loop is None
        dog.stop()  # a second stop is a no-op
        assert signal.getsignal(signal.SIGUSR1) is previous
    finally:
        signal.signal(signal.SIGUSR1, old)
        loop.close()


def test_a_threshold_that_is_not_positive_is_refused() -> None:
    loop = new_loop(virtual=True)
    try:
        for bad in (0.0, -1.0, float("nan")):
            dog = Watchdog(hang_after_s=bad)
            with pytest.raises(ValueError, match="hang_after_s must be > 0"):
                dog.start(loop)
            assert not dog.armed
    finally:
        loop.close()


# When the thread fires: its timer, on wall times made up here (t0 = 100 s, threshold 1 s).


def timer(*, counted: bool = False, turns: int = 0) -> StallTimer:
    return StallTimer(1.0, counted, 0, 100.0, turns)


def test_the_thread_looks_ten_times_per_threshold_between_5_ms_and_a_tenth_of_a_second() -> None:
    assert [StallTimer(h, False, 0, 0.0, 0).poll_s for h in (0.5, 1.0, 5.0, 0.02)] == [
        pytest.approx(0.05),
        0.1,
        0.1,
        0.005,
    ]


def test_a_loop_without_a_beat_is_hung_at_the_threshold_and_not_before() -> None:
    t = timer()
    assert [t.step(now, 0, 0) for now in (100.1, 100.5, 100.99)] == [None, None, None]
    assert t.step(101.0, 0, 0) == "hung"
    assert t.stalled_s == pytest.approx(1.0)


def test_a_loop_still_held_is_reported_again_one_threshold_later() -> None:
    t = timer()
    assert t.step(101.05, 0, 0) == "hung"
    assert [t.step(now, 0, 0) for now in (101.1, 101.5, 102.0)] == [None, None, None]
    assert t.step(102.05, 0, 0) == "hung"
    assert t.stalled_s == pytest.approx(2.05)  # counted from the last beat, not the report


def test_each_beat_starts_the_threshold_again() -> None:
    t = timer()
    assert t.step(100.9, 1, 0) is None
    assert [t.step(now, 1, 0) for now in (101.0, 101.5, 101.85)] == [None, None, None]
    assert t.step(101.9, 1, 0) == "hung"
    assert t.stalled_s == pytest.approx(1.0)


def test_a_loop_that_kept_turning_in_the_stall_s_second_half_is_busy() -> None:
    t = timer(counted=True, turns=3)
    assert [t.step(now, 0, turns) for now, turns in ((100.2, 4), (100.5, 10), (100.8, 15))] == [
        None,
        None,
        None,
    ]
    assert t.step(101.0, 0, 20) == "busy"
    assert t.stalled_s == pytest.approx(1.0)


def test_a_loop_that_stopped_turning_before_the_halfway_mark_is_hung() -> None:
    # It turned up to 0.5 s, then something held it without awaiting.
    t = timer(counted=True)
    assert t.step(100.4, 0, 50) is None
    assert t.step(100.5, 0, 60) is None
    assert t.step(101.0, 0, 60) == "hung"


def test_a_thread_that_wakes_late_counts_the_turns_from_its_previous_wake_up() -> None:
    # Asleep from 0.1 s to 1.2 s: the halfway mark and the threshold pass in one wake-up.
    t = timer(counted=True)
    assert t.step(100.1, 0, 10) is None
    assert t.step(101.2, 0, 5000) == "busy"
    t = timer(counted=True)
    assert t.step(100.1, 0, 10) is None
    assert t.step(101.2, 0, 10) == "hung"


def test_on_the_wall_clock_every_stall_is_a_hang() -> None:
    t = timer(counted=False)
    assert [t.step(now, 0, turns) for now, turns in ((100.5, 1), (100.8, 2))] == [None, None]
    assert t.step(101.0, 0, 3) == "hung"


def test_a_beat_or_a_report_starts_the_halfway_count_again() -> None:
    t = timer(counted=True)
    assert t.step(100.5, 0, 10) is None  # halfway at 10 turns
    assert t.step(100.6, 1, 20) is None  # a beat: a new stall from 100.6 s
    assert t.step(101.0, 1, 20) is None  # not yet half over
    assert t.step(101.1, 1, 20) is None  # half over: 20 turns
    assert t.step(101.6, 1, 20) == "hung"  # and none since
    assert t.step(102.1, 1, 20) is None  # re-armed: half over again, 20 turns
    assert t.step(102.6, 1, 30) == "busy"


def test_a_loop_that_turned_after_the_halfway_mark_and_then_stopped_is_busy() -> None:
    t = timer(counted=True)
    assert t.step(100.5, 0, 10) is None  # half over: 10 turns
    assert t.step(100.9, 0, 20) is None  # it turned since
    assert t.step(101.0, 0, 20) == "busy"


def test_after_a_beat_a_late_wake_up_counts_the_turns_from_the_beat() -> None:
    t = timer(counted=True)
    assert t.step(100.6, 1, 20) is None  # a beat at 20 turns
    assert t.step(101.7, 1, 20) == "hung"  # asleep since: no turn since the beat


# The thread itself: these few take wall time (a stall of 0.05 s or 0.3 s, bounded at 5 s), as
# the watchdog measures wall time by design.


def hold_the_loop(dog: Watchdog) -> list[str]:
    """A behaviour that never awaits, held until the watchdog fails it (at most 5 s)."""
    caught: list[str] = []

    async def block() -> None:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            pass

    async def main(loop: asyncio.AbstractEventLoop) -> None:
        assert dog.start(loop)
        try:
            # The hang is raised in the behaviour's task wherever its signal lands (even
            # before the loop starts), and ends the task with it.
            await asyncio.create_task(block(), name="behaviour:block")
        except BehaviourHang as exc:
            caught.append(f"{exc.behaviour}: {exc}")
            assert exc.stalled_s >= dog.hang_after_s
        finally:
            dog.stop()

    on_loop(main)
    return caught


def test_the_thread_fails_a_behaviour_that_never_awaits() -> None:
    assert hold_the_loop(Watchdog(hang_after_s=0.05)) == ["block: hung: no await for 0.05 s"]


def test_the_thread_hands_a_behaviour_that_keeps_virtual_time_still_to_on_busy() -> None:
    busy: list[BehaviourHang] = []

    async def main(loop: asyncio.AbstractEventLoop) -> None:
        def on_busy(task: asyncio.Task[Any], hang: BehaviourHang) -> None:
            busy.append(hang)
            task.cancel()

        async def spin_at_most_5_s() -> None:
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                await asyncio.sleep(0)

        # 0.3 s, not 0.05: the loop must turn in the stall's second half, and on a loaded
        # machine this process can be off the cores for tens of milliseconds.
        dog = Watchdog(hang_after_s=0.3, on_busy=on_busy)
        assert dog.start(loop)
        try:
            await asyncio.create_task(spin_at_most_5_s(), name="behaviour:spin")
        except asyncio.CancelledError:
            pass
        finally:
            dog.stop()

    on_loop(main)
    assert [(h.behaviour, h.busy) for h in busy] == [("spin", True)]


def raise_off_main(dog: Watchdog, *, task_name: str | None, suspect: int) -> list[object]:
    """What the watchdog thread does for a loop off the main thread, asked from the loop's
    own thread (so the exception it sends lands here, at once)."""
    dog._async_hang = dog._hang_type()

    def send() -> None:
        dog._raise_off_main(threading.get_ident())
        for _ in range(1000):  # delivered at the first backward jump
            pass

    return hold_loop(dog, send, task_name=task_name, suspect=suspect)


def test_off_the_main_thread_the_hang_is_raised_in_the_behaviour_that_holds_the_loop() -> None:
    dog = Watchdog(hang_after_s=0.25)
    dog.beats = 4
    [hang] = raise_off_main(dog, task_name="behaviour:spin", suspect=4)
    assert isinstance(hang, BehaviourHang) and type(hang).__name__ == "BehaviourHang"
    assert (hang.behaviour, hang.hang_after_s, hang.stalled_s) == ("spin", 0.25, 0.9)
    assert dog._suspect == -1


def test_off_the_main_thread_a_loop_held_elsewhere_is_reported_and_one_moved_on_is_not() -> None:
    stalls: list[tuple[str | None, float]] = []
    dog = Watchdog(hang_after_s=0.25, on_stall=lambda name, s: stalls.append((name, s)))
    dog.beats = 2
    assert raise_off_main(dog, task_name="stepper", suspect=2) == ["returned"]
    assert stalls == [("stepper", 0.9)]
    assert raise_off_main(dog, task_name=None, suspect=2) == ["returned"]  # a plain callback
    assert raise_off_main(dog, task_name="behaviour:spin", suspect=1) == ["returned"]
    assert stalls == [("stepper", 0.9)]


def test_a_watchdog_is_made_and_shown_by_its_settings_and_heartbeat_only() -> None:
    dog = Watchdog(hang_after_s=0.5)
    assert repr(dog) == "Watchdog(hang_after_s=0.5, on_stall=None, on_busy=None, beats=0)"
    assert Watchdog().hang_after_s == VIRTUAL_TIME_HANG_AFTER_S and not dog.armed
    internals = ("beats", "_loop", "_thread", "_halt", "_previous", "_suspect", "_stalled_s")
    for internal in (*internals, "_async_ident", "_async_hang", "_hang_args", "_lock"):
        with pytest.raises(TypeError):
            Watchdog(0.5, **{internal: 1})  # type: ignore[arg-type]


def test_an_interrupt_in_the_loop_s_selector_outside_any_task_is_nothing() -> None:
    selector = SimpleNamespace(f_code=SimpleNamespace(co_filename="/usr/lib/selectors.py"))
    stalls: list[tuple[str | None, float]] = []
    dog = Watchdog(hang_after_s=0.25, on_stall=lambda name, s: stalls.append((name, s)))

    async def main(loop: asyncio.AbstractEventLoop) -> None:
        dog._loop, dog._stalled_s = loop, 0.9

        def handler() -> None:
            dog._suspect = dog.beats
            dog._interrupted(signal.SIGUSR1, selector)  # type: ignore[arg-type]

        async def stepper() -> None:
            handler()

        loop.call_soon(handler)  # the loop waiting on its selector: idle, not held
        await asyncio.sleep(0)
        await asyncio.create_task(stepper(), name="stepper")  # a task there is reported
        await asyncio.sleep(0)

    on_loop(main)
    assert stalls == [("stepper", 0.9)]
