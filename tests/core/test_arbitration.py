"""Arbitration semantics on the fake backend, in virtual time."""

from __future__ import annotations

import asyncio

import pytest
from conftest import MOVES, make_config, run_fake

from subsume.backends.base import BackendEvent
from subsume.backends.fake import FakeBackend
from subsume.core.behaviour import BehaviourState
from subsume.core.motor import MotorState
from subsume.core.runtime import Runtime
from subsume.core.vtime import VirtualTimeLoop, run_virtual


def scripted(name: str, priority: int, script: list[tuple[float, str | None]], **extra: object):
    return {
        "name": name,
        "type": "t_scripted",
        "priority": priority,
        "params": {"script": script, **extra},
    }


def powers_at(backend: FakeBackend, t: float) -> tuple[float, float]:
    """The motor powers in force at time ``t`` (the last command sent at or before it)."""
    sent = [(lt, left, right) for lt, left, right in backend.motor_log if lt <= t + 1e-9]
    return (sent[-1][1], sent[-1][2])


def test_the_highest_priority_proposal_wins() -> None:
    cfg = make_config(
        [
            scripted("low", 10, [(0.0, "forward")]),
            scripted("high", 30, [(0.0, "spin_left")]),
            scripted("mid", 20, [(0.0, "arc_left")]),
        ]
    )
    result, backend, _ = run_fake(cfg, 2.0)
    assert result.wins["high"] == result.iterations
    assert powers_at(backend, 1.0) == MOVES["spin_left"]


def test_a_higher_layers_takeover_reaches_the_motors_within_one_iteration() -> None:
    cfg = make_config(
        [scripted("low", 10, [(0.0, "forward")]), scripted("high", 20, [(1.0, "spin_left")])]
    )
    _, backend, _ = run_fake(cfg, 2.0)
    period = 1 / 20
    first_spin = next(
        t for t, left, right in backend.motor_log if (left, right) == MOVES["spin_left"]
    )
    assert first_spin >= 1.0 - 1e-9 and first_spin <= 1.0 + period + 1e-9
    assert powers_at(backend, 0.95) == MOVES["forward"]


def test_release_falls_back_to_the_next_layer() -> None:
    cfg = make_config(
        [
            scripted("low", 10, [(0.0, "forward")]),
            scripted("high", 20, [(0.0, "spin_left"), (1.0, None)]),
        ]
    )
    _, backend, _ = run_fake(cfg, 2.0)
    assert powers_at(backend, 0.5) == MOVES["spin_left"]
    assert powers_at(backend, 1.5) == MOVES["forward"]


def test_nobody_proposing_means_stop() -> None:
    cfg = make_config([scripted("only", 10, [(0.0, "forward"), (1.0, None)])])
    result, backend, _ = run_fake(cfg, 2.0)
    assert powers_at(backend, 1.5) == (0.0, 0.0)
    assert result.wins["none"] > 0


def test_suppressed_behaviours_keep_running() -> None:
    # The low layer changes its mind twice while suppressed; when the high layer lets go at
    # 4 s, what reaches the motors is the low layer's latest proposal, not its first.
    low_script = [(0.0, "forward"), (2.0, "arc_left"), (3.0, "arc_right")]
    cfg = make_config(
        [scripted("low", 10, low_script), scripted("high", 20, [(0.0, "spin_left"), (4.0, None)])]
    )
    seen: list[tuple[float, str | None, BehaviourState, object, int]] = []

    def watch(runtime: Runtime, state: MotorState) -> None:
        low = next(b for b in runtime.behaviours if b.name == "low")
        seen.append(
            (runtime.bus["motor"].stamp, state.winner, low.state, low.proposal, low.wakeups)
        )

    result, backend, _ = run_fake(cfg, 5.0, on_iteration=watch)
    suppressed = [entry for entry in seen if entry[0] < 4.0 - 1e-9]
    assert len(suppressed) == 79  # iterations at 0.05, 0.10, ... 3.95 s
    for t, winner, state, proposal, wakeups in suppressed:
        assert winner == "high"
        assert state is BehaviourState.RUNNING
        assert proposal == [m for at, m in low_script if at <= t + 1e-9][-1], t
        assert wakeups == int(t * 10 + 1e-6) + 1, t  # woke every 0.1 s, from 0 s on
    assert result.wins["low"] == 21  # from the instant the high layer lets go, 4.0 s, on
    assert powers_at(backend, 4.0) == MOVES["arc_right"]


def test_a_crashing_behaviour_drops_out_while_the_rest_go_on() -> None:
    cfg = make_config(
        [
            scripted("low", 10, [(0.0, "forward")]),
            scripted("high", 20, [(0.0, "spin_left")], fail_at=1.0),
        ]
    )
    result, backend, runtime = run_fake(cfg, 3.0)
    high = next(b for b in runtime.behaviours if b.name == "high")
    assert high.state is BehaviourState.FAILED
    assert "scripted failure" in result.failures["high"]
    assert powers_at(backend, 2.5) == MOVES["forward"]
    assert [e.kind for e in result.events] == ["behaviour_failed"]
    assert high not in runtime.arbiter.layers


def test_a_malformed_command_fails_the_behaviour_not_the_run() -> None:
    cfg = make_config(
        [scripted("low", 10, [(0.0, "forward")]), scripted("bad", 20, [(1.0, "moonwalk")])]
    )
    result, backend, _ = run_fake(cfg, 2.0)
    assert "unknown move 'moonwalk'" in result.failures["bad"]
    assert all(-1 <= p <= 1 for _, left, right in backend.motor_log for p in (left, right))
    assert powers_at(backend, 1.5) == MOVES["forward"]


@pytest.mark.parametrize("off_every", [2, 3, 5])
def test_the_duty_rule_gates_exactly_every_nth_iteration_while_its_behaviour_wins(
    off_every: int,
) -> None:
    cfg = make_config(
        [
            scripted("walk", 10, [(0.0, "forward")]),
            scripted("seek", 20, [(1.0, "arc_left"), (3.0, None)]),
        ],
        duty=[{"behaviour": "seek", "off_every": off_every}],
    )
    states = []
    _, _, _ = run_fake(cfg, 4.0, on_iteration=lambda rt, s: states.append(s))
    seek = [s for s in states if s.winner == "seek"]
    gated = [i for i, s in enumerate(seek, start=1) if s.gated]
    assert gated == list(range(off_every, len(seek) + 1, off_every))
    assert all((s.left, s.right) == (0.0, 0.0) for s in seek if s.gated)
    assert all((s.left, s.right) == MOVES["arc_left"] for s in seek if not s.gated)
    assert not any(s.gated for s in states if s.winner != "seek")
    assert all(s.driving for s in seek)  # a pulsed forward arc still counts as driving


def test_the_run_is_deterministic_for_a_seed() -> None:
    cfg = make_config(
        [
            {"name": "walk", "type": "random_walk", "priority": 10},
            scripted("seek", 20, [(2.0, "arc_left"), (4.0, None)]),
        ]
    )
    a = run_fake(cfg, 30.0, seed=7)[1].motor_log
    b = run_fake(cfg, 30.0, seed=7)[1].motor_log
    c = run_fake(cfg, 30.0, seed=8)[1].motor_log
    assert a == b
    assert a != c


class _Boom(RuntimeError):
    pass


def test_motors_are_stopped_after_an_exception() -> None:
    cfg = make_config([scripted("walk", 10, [(0.0, "forward")])])
    backend = FakeBackend()
    runtime = Runtime(cfg, backend)

    def explode(rt: Runtime, state: object) -> None:
        if rt.motor.iteration == 10:
            raise _Boom("control failed")

    runtime.on_iteration = explode
    loop = VirtualTimeLoop()
    try:
        with pytest.raises(_Boom):
            loop.run_until_complete(runtime.run(5.0))
    finally:
        loop.close()
    moving = [entry for entry in backend.motor_log if entry[1:] != (0.0, 0.0)]
    assert moving[-1][1:] == MOVES["forward"]
    assert backend.motor_log[-1][1:] == (0.0, 0.0)
    assert backend.last_motors == (0.0, 0.0)
    assert backend.closed


def test_motors_are_stopped_after_cancellation() -> None:
    cfg = make_config([scripted("walk", 10, [(0.0, "forward")])])
    backend = FakeBackend()
    runtime = Runtime(cfg, backend)
    loop = VirtualTimeLoop()

    async def cancel_midway() -> None:
        task = asyncio.ensure_future(runtime.run(10.0))
        await asyncio.sleep(2.0)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    try:
        loop.run_until_complete(cancel_midway())
    finally:
        loop.close()
    moving = [entry for entry in backend.motor_log if entry[1:] != (0.0, 0.0)]
    assert moving[-1][1:] == MOVES["forward"]
    assert backend.motor_log[-1][1:] == (0.0, 0.0)
    assert backend.last_motors == (0.0, 0.0)
    assert backend.motor_log[-1][0] > 1.9 and backend.motor_log[-1][0] <= 2.0 + 1e-9


def test_request_stop_ends_the_run_and_stops_the_motors() -> None:
    cfg = make_config([scripted("walk", 10, [(0.0, "forward")])])
    backend = FakeBackend()
    runtime = Runtime(cfg, backend)
    runtime.on_iteration = lambda rt, s: rt.request_stop("sigint") if s.iteration == 20 else None
    loop = VirtualTimeLoop()
    try:
        result = loop.run_until_complete(runtime.run(10.0))
    finally:
        loop.close()
    assert result.stopped_by == "sigint"
    assert result.iterations == 20
    assert backend.last_motors == (0.0, 0.0)


def test_a_run_shorter_than_half_a_period_has_no_iterations() -> None:
    cfg = make_config([scripted("walk", 10, [(0.0, "forward")])])
    result, backend, _ = run_fake(cfg, 0.01)
    assert result.iterations == 0
    assert backend.last_motors == (0.0, 0.0)


def test_event_data_cannot_overwrite_the_records_own_fields() -> None:
    cfg = make_config([scripted("walk", 10, [(0.0, "forward")])])
    _, _, runtime = run_fake(cfg, 0.1)
    with pytest.raises(ValueError, match="may not use the keys"):
        runtime.behaviours[0].emit("oops", t=3)


def test_a_long_run_keeps_counts_of_every_event_but_only_the_first_in_memory() -> None:
    from subsume.core.result import MAX_KEPT_EVENTS

    cfg = make_config([scripted("walk", 10, [(0.0, "forward")])])
    many = [BackendEvent(0.001 * i, "tick") for i in range(MAX_KEPT_EVENTS + 500)]
    backend = FakeBackend(events=many)
    result = run_virtual(Runtime(cfg, backend).run(10.0))
    assert result.count("tick") == MAX_KEPT_EVENTS + 500
    assert len(result.events) == MAX_KEPT_EVENTS
    assert result.first("tick") == 0.0
    assert result.first("never") is None


def test_a_behaviour_cannot_assign_powers_around_the_checks_of_propose() -> None:
    cfg = make_config([scripted("walk", 10, [(0.0, "forward")])])
    _, _, runtime = run_fake(cfg, 0.1)
    with pytest.raises(AttributeError):
        runtime.behaviours[0].powers = (5.0, 5.0)  # type: ignore[misc]
