"""The live terminal view: rendered without a terminal, throttled in wall time."""

from __future__ import annotations

import io
from pathlib import Path

from conftest import make_config, run_fake
from conftest_data import REPO, ROBOT4, iterations
from rich.console import Console

from subsume.backends.sim.backend import SimBackend
from subsume.config.files import load_robot, validate_arena
from subsume.config.loader import read_document
from subsume.motor import MotorState
from subsume.observe.live import LiveSnapshot, LiveView, render_live, snapshot
from subsume.runtime import Runtime
from subsume.trace import TraceWriter
from subsume.vtime import run_virtual


def _text(snap: LiveSnapshot) -> str:
    console = Console(record=True, width=100)
    console.print(render_live(snap))
    return console.export_text()


def test_the_view_shows_the_winner_and_the_motor_powers(tmp_path: Path) -> None:
    config = load_robot(ROBOT4)
    arena = validate_arena(read_document(REPO / "sims" / "arena.yaml"))
    taken: dict[int, LiveSnapshot] = {}

    def take(runtime: Runtime, state: MotorState) -> None:
        if state.iteration in (28, 301, 309):
            taken[state.iteration] = snapshot(runtime, state, duration_s=16.0)

    trace = tmp_path / "live.jsonl"
    runtime = Runtime(
        config, SimBackend(config, arena, seed=3), seed=3, trace=TraceWriter(trace),
        on_iteration=take,
    )  # fmt: skip
    run_virtual(runtime.run(16.0))
    records = {r["k"]: r for r in iterations(trace)}
    assert set(taken) == {28, 301, 309}
    for k, snap in taken.items():
        rec = records[k]
        text = _text(snap)
        assert (snap.winner, snap.move) == (rec["winner"], rec["move"])
        left, right = rec["motor"]
        assert (
            f"winner: {rec['winner']}  move {rec['move']}  motors [{left:.2f}, {right:.2f}]" in text
        )
        assert "left   " in text and f"{left:+.2f}" in text and f"{right:+.2f}" in text
        winner_line = next(line for line in text.splitlines() if line.startswith(">"))
        assert rec["winner"] in winner_line and "WINS" in winner_line
        assert f"iteration {k}" in text and "/ 16 s" in text
        for name, proposal in rec["proposals"].items():
            line = next(line for line in text.splitlines() if f" {name} " in line)
            assert ("silent" in line) == (proposal is None)
            if proposal is not None:
                assert str(proposal) in line
        assert f"{rec['sensors']['light'][0]:.3f}" in text
        assert f"{rec['sensors']['encoder']}" in text
    assert "gated: motors off" in _text(taken[309]) or not records[309]["gated"]
    assert "link" not in _text(taken[28])  # no link on the simulator


def test_a_failed_behaviour_is_shown_failed() -> None:
    config = make_config(
        [
            {"name": "breaks", "type": "t_scripted", "priority": 20,
             "params": {"script": [[0.0, "forward"]], "fail_at": 0.5}},
            {"name": "cruise", "type": "t_scripted", "priority": 10,
             "params": {"script": [[0.0, "spin_left"]]}},
        ]
    )  # fmt: skip
    last: list[LiveSnapshot] = []
    run_fake(config, 1.0, on_iteration=lambda rt, st: last.append(snapshot(rt, st)))
    text = _text(last[-1])
    assert "failed" in next(line for line in text.splitlines() if " breaks " in line)
    assert "RuntimeError: scripted failure" in text
    assert "winner: cruise  move spin_left  motors [-0.60, 0.60]" in text


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_live_view_redraws_about_five_times_a_second() -> None:
    config = make_config(
        [{"name": "cruise", "type": "t_scripted", "priority": 10,
          "params": {"script": [[0.0, "forward"]]}}]
    )  # fmt: skip
    clock = _Clock()
    out = io.StringIO()
    view = LiveView(
        duration_s=4.0,
        console=Console(file=out, force_terminal=True, width=100),
        clock=clock,
    )

    def update(runtime: Runtime, state: MotorState) -> None:
        clock.now += 0.05  # iterations 20 times a second of wall time, as with --realtime
        view.update(runtime, state)

    run_fake(config, 4.0, on_iteration=update)
    view.close()
    view.close()  # twice is fine
    assert 19 <= view.renders <= 21  # 4 s at 5 Hz
    assert "cruise" in out.getvalue()
    assert "+0.80" in out.getvalue()


def test_the_last_frame_after_a_stop_shows_the_last_iteration_not_the_stopped_runtime() -> None:
    # Ctrl-C ends the run between two redraws: the frame close() draws is the last
    # iteration's, when the layer that always proposes was proposing, not the stopped
    # runtime's, where every layer has released.
    config = make_config(
        [{"name": "cruise", "type": "t_scripted", "priority": 10,
          "params": {"script": [[0.0, "forward"]]}}]
    )  # fmt: skip
    out = io.StringIO()
    view = LiveView(console=Console(file=out, force_terminal=True, width=100), clock=_Clock())
    run_fake(config, 1.0, on_iteration=view.update)  # the clock stands still: one redraw
    view.close()
    assert view.renders == 2
    last = view._latest
    assert last is not None and last.iteration == 20
    [cruise] = last.behaviours
    assert (cruise.state, cruise.proposal) == ("proposing", "forward")
