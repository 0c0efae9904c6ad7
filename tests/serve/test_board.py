"""The dashboard's observer and the virtual clock's pace, in this process (no server)."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import pytest

from subsume.core.session import Session
from subsume.core.vtime import VirtualTimeLoop
from subsume.serve.board import Board

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"


def test_a_pace_set_while_running_is_counted_from_then() -> None:
    loop = VirtualTimeLoop(pace=1e-6)  # an hour of virtual time would take ages at this pace

    async def main() -> float:
        asyncio.get_running_loop().set_pace(None)  # type: ignore[attr-defined]
        await asyncio.sleep(3600.0)
        return asyncio.get_running_loop().time()

    started = time.monotonic()
    try:
        assert loop.run_until_complete(main()) == 3600.0
    finally:
        loop.close()
    assert time.monotonic() - started < 60.0  # as fast as it can, not paced


@pytest.mark.parametrize(
    ("op", "value"),
    [
        ("explode", None),
        ("pace", "100x"),
        ("pace", None),
        ("restart", -1),
        ("restart", "7"),
        ("restart", True),
    ],
)
def test_a_control_it_does_not_know_is_refused(op: str, value: Any) -> None:
    board = Board()
    with pytest.raises(ValueError):
        board.control(op, value)
    assert board.status()["paused"] is False


def test_frames_show_the_stack_and_the_iteration_in_effect_at_any_instant() -> None:
    frames: list[dict[str, Any]] = []
    board = Board(frames.append, frame_hz=1e9)  # a frame every iteration
    board.control("pace", "max")
    result = Session(ROBOT4, seed=3, duration_s=5.0, observers=[board], realtime=True).run_sync()
    assert result.iterations == len(board.rows) == 100
    last = frames[-1]
    assert last["t"] == pytest.approx(5.0) and board.status()["ended"] == "duration"
    names = [layer["name"] for layer in last["layers"]]
    assert names == ["bucket_avoidance", "slip_recovery", "goal_seeking", "random_walk"]
    assert [layer["role"] for layer in last["layers"]].count("winner") == (
        last["winner"] is not None
    )
    at = board.frame_at(2.52)
    assert at is not None and at["t"] == pytest.approx(2.5)  # the iteration in effect
    by_t = {f["t"]: f for f in frames}
    assert at["winner"] == by_t[at["t"]]["winner"]
    keys = ("name", "state", "role", "proposal", "reason")
    assert [{k: a[k] for k in keys} for a in at["layers"]] == [
        {k: b[k] for k in keys} for b in by_t[at["t"]]["layers"]
    ]
    assert board.frame_at(-1.0) is None
    history = board.history(max_points=10)
    assert len(history["t"]) <= 11 and history["t"][-1] == pytest.approx(5.0)


def test_a_wired_robots_frames_say_how_each_pick_was_made() -> None:
    frames: list[dict[str, Any]] = []
    board = Board(frames.append, frame_hz=1e9)
    board.control("pace", "max")
    wired = REPO / "docs" / "arbitration" / "robot4-wired.yaml"
    Session(wired, seed=1, duration_s=30.0, observers=[board], realtime=True).run_sync()
    assert board.setup["wires"], "the setup lists the wires"
    notes = [f["arb"] for f in frames if f["arb"]]
    assert notes, "no iteration said how its pick was made"
    assert any(n.get("inhibited") or n.get("held") or n.get("committed") for n in notes)
    timers = [w["left_s"] for f in frames for w in f["wires"] if w["state"] == "holding"]
    assert timers and all(0 < s <= 2.0 for s in timers), "the wires' timers are shown"
    # A scrubbed frame carries the wins up to its instant, not the run's.
    at = board.frame_at(10.0)
    assert at is not None
    upto = [r for r in board.rows if r[0] <= 10.0 + 1e-9]
    won = {layer["name"]: layer["wins"] for layer in at["layers"]}
    assert won == {name: sum(r[1] == name for r in upto) for name in won}
    assert sum(won.values()) < len(board.rows)


def test_a_backend_without_a_world_is_shown_without_a_pose() -> None:
    frames: list[dict[str, Any]] = []
    board = Board(frames.append, frame_hz=1e9)
    board.control("pace", "max")
    Session(ROBOT4, backend="fake", duration_s=2.0, observers=[board], realtime=True).run_sync()
    assert board.setup["arena"] is None and board.setup["backend"] == "fake"
    assert frames and all(f["pose"] is None for f in frames)
    assert {layer["name"] for layer in frames[-1]["layers"]} >= {"random_walk"}


def _released_at(data: Any, name: str, t: float) -> float:
    """When ``name`` last stopped proposing at or before ``t``, as the trace shows it."""
    i = data.index_at(t)
    column = data.proposals[name]
    assert column[i] is None, f"{name} proposes at {t}"
    while i > 0 and column[i - 1] is None:
        i -= 1
    return float(data.t[i])


def test_each_wire_is_shown_with_its_own_timer(tmp_path: Path) -> None:
    from subsume.observe.trace_data import load_trace

    board = Board(frame_hz=1e9)
    board.control("pace", "max")
    wired = REPO / "docs" / "arbitration" / "robot4-wired.yaml"
    trace = tmp_path / "wired.jsonl"
    # Seed 2 backs off a rock and turns from a bucket at once near 34 s: both wires hold.
    Session(
        wired, seed=2, duration_s=35.0, trace=trace, observers=[board], realtime=True
    ).run_sync()
    data = load_trace(trace)
    at = board.frame_at(34.2)
    assert at is not None
    inhibit, suppress = at["wires"]  # in the robot file's order
    assert (inhibit["kind"], inhibit["by"], inhibit["of"]) == (
        "inhibit",
        "slip_recovery",
        "goal_seeking",
    )
    assert (suppress["kind"], suppress["by"], suppress["of"]) == (
        "suppress",
        "bucket_avoidance",
        "goal_seeking",
    )
    for wire in (inhibit, suppress):
        assert wire["state"] == "holding"
        released = _released_at(data, wire["by"], 34.2)
        # Its own hold, counted from its own layer's release: not the soonest of all.
        assert wire["left_s"] == pytest.approx(wire["hold_s"] - (34.2 - released), abs=1e-3)
    assert inhibit["left_s"] != suppress["left_s"]
    # While a layer proposes its wire is on, with no countdown; the wires of a robot
    # without any are none.
    on = next(f for r in board.rows if (f := board.frame(r))["wires"][1]["state"] == "on")
    assert on["wires"][1]["left_s"] is None
    assert any(layer["proposal"] for layer in on["layers"] if layer["name"] == "bucket_avoidance")
    plain = Board(frame_hz=1e9)
    plain.control("pace", "max")
    Session(ROBOT4, seed=1, duration_s=1.0, observers=[plain], realtime=True).run_sync()
    assert plain.latest is not None and plain.latest["wires"] == []
