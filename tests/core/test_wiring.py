"""Wired arbitration: suppression, inhibition, commitment, cooldown and the on_change trigger."""

from __future__ import annotations

import itertools
import json
import random
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest
from conftest import MOVES, REPO, make_config, run_fake

from subsume.backends.fake import FakeBackend
from subsume.core.arbiter import PriorityArbiter
from subsume.core.behaviour import Behaviour
from subsume.core.files import load_robot
from subsume.core.trace import TraceWriter
from subsume.core.wires import WiredArbiter
from subsume.schema.robot import RobotConfig

FORWARD, ARC, SPIN_L, SPIN_R = (
    MOVES["forward"],
    MOVES["arc_left"],
    MOVES["spin_left"],
    MOVES["spin_right"],
)


def scripted(
    name: str, priority: int, script: list[tuple[float, str | None]], **fields: Any
) -> dict[str, Any]:
    return {
        "name": name,
        "type": "t_scripted",
        "priority": priority,
        "params": {"script": script},
        **fields,
    }


def wired(
    behaviours: list[dict[str, Any]],
    wires: Sequence[dict[str, Any]] = (),
    *,
    trigger: str = "periodic",
    rate_hz: float = 20.0,
) -> RobotConfig:
    data = make_config(behaviours, rate_hz=rate_hz).model_dump(mode="json")
    data["wires"] = list(wires)
    data["motor"]["trigger"] = trigger
    return RobotConfig.model_validate(data)


def powers_at(backend: FakeBackend, t: float) -> tuple[float, float]:
    sent = [(lt, left, right) for lt, left, right in backend.motor_log if lt <= t + 1e-9]
    return (sent[-1][1], sent[-1][2])


def changes(backend: FakeBackend) -> list[tuple[float, tuple[float, float]]]:
    """Each time the motor powers changed, and to what (less the stop on the way out)."""
    log = list(backend.motor_log)
    while log and log[-1][0] == backend.motor_log[-1][0] and log[-1][1:] == (0.0, 0.0):
        log.pop()
    out: list[tuple[float, tuple[float, float]]] = []
    for t, left, right in log:
        if not out or out[-1][1] != (left, right):
            out.append((round(t, 9), (left, right)))
    return out


# -- suppression -----------------------------------------------------------------------------


def test_a_suppressor_replaces_the_output_it_suppresses_and_holds_for_exactly_hold_s() -> None:
    # 'avoid' sits below 'cruise' but its wire makes its command enter at cruise's place.
    cfg = wired(
        [
            scripted("base", 10, [(0.0, "forward")]),
            scripted("cruise", 20, [(0.0, "arc_left")]),
            scripted("avoid", 5, [(1.0, "spin_left"), (2.0, None)]),
        ],
        [{"suppress": {"by": "avoid", "of": "cruise", "hold_s": 0.5}}],
    )
    result, backend, runtime = run_fake(cfg, 3.0)
    assert isinstance(runtime.arbiter, WiredArbiter)
    assert changes(backend) == [(0.05, ARC), (1.0, SPIN_L), (2.5, ARC)]
    assert powers_at(backend, 2.45) == SPIN_L  # released at 2.0: still held 0.45 s later
    assert result.wins["avoid"] == round((2.5 - 1.0) * 20)


def test_each_wire_reads_its_own_hold_left_from_its_own_release() -> None:
    cfg = wired(
        [
            scripted("base", 10, [(0.0, "forward")]),
            scripted("cruise", 20, [(0.0, "arc_left")]),
            scripted("avoid", 5, [(1.0, "spin_left"), (2.0, None)]),
            scripted("halt", 3, [(1.2, "spin_right"), (1.8, None)]),
        ],
        [
            {"suppress": {"by": "avoid", "of": "cruise", "hold_s": 0.5}},
            {"inhibit": {"by": "halt", "of": "base", "hold_s": 1.0}},
        ],
    )
    seen: dict[float, Any] = {}
    run_fake(
        cfg,
        3.0,
        on_iteration=lambda run, s: seen.setdefault(
            round(run.time(), 2), run.arbiter.wire_timers(run.time())
        ),
    )
    wire = [(w.kind, w.by, w.of, w.hold_s) for w in seen[0.5]]
    assert wire == [("suppress", "avoid", "cruise", 0.5), ("inhibit", "halt", "base", 1.0)]
    state = {t: [(w.active, w.left_s) for w in seen[t]] for t in (0.5, 1.5, 2.2, 2.6, 2.9)}
    assert state[0.5] == [(False, None), (False, None)]
    assert state[1.5] == [(True, None), (True, None)]  # both layers propose: no countdown
    (a, left_a), (b, left_b) = state[2.2]
    assert a and b and left_a == pytest.approx(0.3) and left_b == pytest.approx(0.6)
    assert state[2.6] == [(False, None), (True, pytest.approx(0.2))]
    assert state[2.9] == [(False, None), (False, None)]
    assert PriorityArbiter([]).wire_timers(1.0) == ()


def test_a_held_command_ends_at_exactly_hold_s_between_ticks_with_on_change() -> None:
    cfg = wired(
        [
            scripted("cruise", 20, [(0.0, "arc_left")]),
            scripted("avoid", 5, [(1.0, "spin_left"), (2.0, None)]),
        ],
        [{"suppress": {"by": "avoid", "of": "cruise", "hold_s": 0.33}}],
        trigger="on_change",
    )
    _, backend, _ = run_fake(cfg, 3.0)
    assert (2.33, ARC) in changes(backend)
    assert powers_at(backend, 2.329) == SPIN_L


def test_a_layer_above_the_suppressed_one_still_wins_over_a_held_command() -> None:
    cfg = wired(
        [
            scripted("cruise", 20, [(0.0, "arc_left")]),
            scripted("top", 30, [(2.1, "spin_right"), (2.3, None)]),
            scripted("avoid", 5, [(1.0, "spin_left"), (2.0, None)]),
        ],
        [{"suppress": {"by": "avoid", "of": "cruise", "hold_s": 0.5}}],
    )
    _, backend, _ = run_fake(cfg, 3.0)
    assert changes(backend)[1:] == [(1.0, SPIN_L), (2.1, SPIN_R), (2.3, SPIN_L), (2.5, ARC)]


# -- inhibition ------------------------------------------------------------------------------


def test_an_inhibitor_blocks_the_output_without_replacing_it() -> None:
    cfg = wired(
        [
            scripted("base", 10, [(0.0, "forward")]),
            scripted("cruise", 20, [(0.0, "arc_left")]),
            scripted("halt", 5, [(1.0, "spin_left"), (2.0, None)]),
        ],
        [{"inhibit": {"by": "halt", "of": "cruise", "hold_s": 0.3}}],
    )
    result, backend, _ = run_fake(cfg, 3.0)
    # Control falls to the next layer down ('base'), never to the inhibitor's own command.
    assert changes(backend) == [(0.05, ARC), (1.0, FORWARD), (2.3, ARC)]
    assert result.wins["halt"] == 0


def test_an_inhibited_suppressor_cannot_suppress() -> None:
    cfg = wired(
        [
            scripted("cruise", 20, [(0.0, "arc_left")]),
            scripted("avoid", 5, [(1.0, "spin_left")]),
            scripted("calm", 1, [(1.5, "forward")]),
        ],
        [
            {"suppress": {"by": "avoid", "of": "cruise"}},
            {"inhibit": {"by": "calm", "of": "avoid"}},
        ],
    )
    _, backend, _ = run_fake(cfg, 2.0)
    assert changes(backend) == [(0.05, ARC), (1.0, SPIN_L), (1.5, ARC)]


# -- commitment ------------------------------------------------------------------------------


def test_a_committed_layer_keeps_control_for_min_hold_s() -> None:
    cfg = wired(
        [
            scripted("low", 10, [(0.5, "forward")], min_hold_s=1.0),
            scripted("high", 20, [(0.8, "spin_left")]),
        ]
    )
    _, backend, _ = run_fake(cfg, 3.0)
    assert changes(backend) == [(0.05, (0.0, 0.0)), (0.5, FORWARD), (1.5, SPIN_L)]


def test_only_a_preempting_layer_takes_over_from_a_committed_one() -> None:
    cfg = wired(
        [
            scripted("low", 10, [(0.5, "forward")], min_hold_s=1.0),
            scripted("high", 20, [(0.8, "spin_left")]),
            scripted("guard", 30, [(1.0, "spin_right"), (1.2, None)], preempts=True),
        ]
    )
    _, backend, _ = run_fake(cfg, 3.0)
    assert changes(backend)[1:] == [(0.5, FORWARD), (1.0, SPIN_R), (1.2, SPIN_L)]


def test_a_committed_layer_that_releases_gives_control_up_at_once() -> None:
    cfg = wired(
        [
            scripted("low", 10, [(0.0, "forward")]),
            scripted("high", 20, [(0.5, "spin_left"), (0.7, None)], min_hold_s=2.0),
        ]
    )
    _, backend, _ = run_fake(cfg, 2.0)
    assert changes(backend) == [(0.05, FORWARD), (0.5, SPIN_L), (0.7, FORWARD)]


def test_a_layer_cannot_win_again_during_its_cooldown() -> None:
    cfg = wired(
        [
            scripted("low", 10, [(0.0, "forward")]),
            scripted(
                "high", 20, [(1.0, "spin_left"), (1.5, None), (1.6, "spin_left")], cooldown_s=0.5
            ),
        ]
    )
    _, backend, _ = run_fake(cfg, 3.0)
    assert changes(backend) == [(0.05, FORWARD), (1.0, SPIN_L), (1.5, FORWARD), (2.0, SPIN_L)]


# -- the on_change trigger -------------------------------------------------------------------


def takeover_config(trigger: str) -> RobotConfig:
    # 7 Hz: the takeover at 1.1 s falls between two ticks (1/7 s apart).
    return wired(
        [scripted("low", 10, [(0.0, "forward")]), scripted("high", 20, [(1.1, "spin_left")])],
        trigger=trigger,
        rate_hz=7.0,
    )


def test_an_on_change_takeover_reaches_the_motors_in_the_same_instant() -> None:
    _, periodic, _ = run_fake(takeover_config("periodic"), 2.0)
    _, on_change, runtime = run_fake(takeover_config("on_change"), 2.0)
    assert isinstance(runtime.arbiter, PriorityArbiter)  # a trigger alone keeps the plain pick
    first_periodic = next(t for t, *p in periodic.motor_log if tuple(p) == SPIN_L)
    first_on_change = next(t for t, *p in on_change.motor_log if tuple(p) == SPIN_L)
    assert first_on_change == pytest.approx(1.1, abs=1e-9)
    assert first_periodic == pytest.approx(8 / 7, abs=1e-9)


def test_on_change_runs_at_most_one_iteration_per_instant_and_is_deterministic() -> None:
    cfg = wired(
        [
            {"name": "walk", "type": "random_walk", "priority": 10},
            scripted("seek", 20, [(2.0, "arc_left"), (4.0, None), (6.0, "forward"), (7.0, None)]),
        ],
        trigger="on_change",
    )
    times: list[float] = []
    a = run_fake(cfg, 20.0, seed=3, on_iteration=lambda rt, s: times.append(rt.time()))[1]
    b = run_fake(cfg, 20.0, seed=3)[1]
    assert a.motor_log == b.motor_log
    assert all(t2 > t1 for t1, t2 in itertools.pairwise(times))
    ticks = {round(k / 20, 9) for k in range(1, 401)}
    assert any(round(t, 9) not in ticks for t in times)  # some iterations came from changes


# -- strict priority is unchanged --------------------------------------------------------------


#: The shipped robots that are wired on purpose (the explorer's passage layer inhibits
#: bucket avoidance: docs/robot4.md).
WIRED_ROBOTS = {"robot4_explorer"}


@pytest.mark.parametrize(
    "robot",
    sorted(p.stem for p in (REPO / "robots").glob("*.yaml") if p.stem not in WIRED_ROBOTS),
)
def test_every_shipped_robot_runs_the_plain_priority_pick_and_dumps_as_before(robot: str) -> None:
    cfg = load_robot(REPO / "robots" / f"{robot}.yaml")
    assert cfg.strict_priority
    dumped = cfg.model_dump(mode="json")
    assert "wires" not in dumped and "trigger" not in dumped["motor"]
    assert not any({"min_hold_s", "cooldown_s", "preempts"} & set(b) for b in dumped["behaviours"])


def test_the_explorer_is_wired_and_dumps_its_wire() -> None:
    cfg = load_robot(REPO / "robots" / "robot4_explorer.yaml")
    assert not cfg.strict_priority
    assert cfg.model_dump(mode="json")["wires"] == [
        {"inhibit": {"by": "passage", "of": "bucket_avoidance", "hold_s": 0.0}}
    ]


def _iterations(path: Path) -> list[dict[str, Any]]:
    records = [json.loads(line) for line in path.read_text().splitlines()]
    its = [r for r in records if r["type"] == "it"]
    for r in its:
        r.pop("arb", None)
    return its


def test_wired_arbitration_without_wires_picks_as_strict_priority_does(tmp_path: Path) -> None:
    from subsume.backends.sim.backend import SimBackend
    from subsume.core.files import load_arena
    from subsume.core.runtime import Runtime
    from subsume.core.vtime import run_virtual

    plain = load_robot(REPO / "robots" / "robot4.yaml")
    data = plain.model_dump(mode="json")
    data["behaviours"][0]["preempts"] = True  # no layer commits: a no-op, on the wired path
    wired_cfg = RobotConfig.model_validate(data)
    arena = load_arena(REPO / "sims" / "arena.yaml")
    traces = []
    for name, cfg in (("plain", plain), ("wired", wired_cfg)):
        path = tmp_path / f"{name}.jsonl"
        runtime = Runtime(cfg, SimBackend(cfg, arena, seed=1), seed=1, trace=TraceWriter(path))
        run_virtual(runtime.run(60.0))
        traces.append(_iterations(path))
    assert isinstance(runtime.arbiter, WiredArbiter)
    assert traces[0] == traces[1]
    assert len({r["winner"] for r in traces[0]}) >= 3


def test_cancelling_a_last_callback_from_another_runs_neither_twice() -> None:
    import asyncio

    from subsume.core.vtime import VirtualTimeLoop

    loop = VirtualTimeLoop()
    ran: list[str] = []

    def second() -> None:
        ran.append("second")

    def third() -> None:
        ran.append("third")

    cancels: dict[str, Callable[[], None]] = {}

    def first() -> None:
        ran.append("first")
        cancels["second"]()

    async def main() -> None:
        for cb in (first, second, third):
            cancels[cb.__name__] = loop.call_last_at(1.0, cb)
        await asyncio.sleep(2.0)

    try:
        loop.run_until_complete(main())
    finally:
        loop.close()
    assert ran == ["first", "third"]


def test_an_on_change_run_with_holds_lasts_exactly_its_duration() -> None:
    cfg = wired(
        [
            scripted("cruise", 20, [(0.0, "arc_left")]),
            scripted(
                "avoid", 5, [(round(0.3 * k, 1), "spin_left" if k % 2 else None) for k in range(30)]
            ),
        ],
        [{"suppress": {"by": "avoid", "of": "cruise", "hold_s": 0.13}}],
        trigger="on_change",
    )
    result, _, _ = run_fake(cfg, 9.0)
    assert result.sim_time_s == pytest.approx(9.0)


def test_both_arbiters_refuse_two_layers_of_one_priority() -> None:
    # The robot file's checks refuse this first; the arbiters must not rely on it.
    def layer(name: str) -> Behaviour[Any]:
        return Behaviour(name, None, {}, random.Random(0), {}, priority=3)

    config = wired([scripted("a", 3, [(0.0, None)])])
    with pytest.raises(ValueError, match="priorities must be unique"):
        WiredArbiter([layer("a"), layer("b")], config)
    with pytest.raises(ValueError, match="priorities must be unique"):
        PriorityArbiter([layer("a"), layer("b")])
