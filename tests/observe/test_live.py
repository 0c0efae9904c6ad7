"""The live terminal view: rendered without a terminal, throttled in wall time."""

from __future__ import annotations

import io
import logging
from pathlib import Path

import pytest
from conftest import make_config, run_fake
from conftest_data import REPO, ROBOT4, iterations
from rich.console import Console

from subsume.backends.sim.backend import SimBackend
from subsume.core.files import load_robot, validate_arena
from subsume.core.motor import MotorState
from subsume.core.observer import RunView
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.observe.live import LiveSnapshot, LiveView, render_live, snapshot
from subsume.schema.loader import read_document


def _text(snap: LiveSnapshot) -> str:
    console = Console(record=True, width=100)
    console.print(render_live(snap))
    return console.export_text()


#: Iterations of robot4, seed 3, that differ in what the view must show: a gated iteration
#: (goal seeking wins, the motors are off), a spin each way (the two powers of opposite sign,
#: so a view that swapped the wheels or dropped a sign would show it), and random walk
#: winning while goal seeking is silent.
SHOWN = (3, 47, 125, 307)


def _motor_row(text: str, side: str) -> tuple[str, str]:
    """The bar and the power printed on the motor row for ``side``."""
    row = next(line for line in text.splitlines() if line.startswith(f"{side} "))
    _, bar, power = row.split()
    return bar, power


def test_the_view_shows_the_winner_and_the_motor_powers(tmp_path: Path) -> None:
    config = load_robot(ROBOT4)
    arena = validate_arena(read_document(REPO / "sims" / "arena.yaml"))
    taken: dict[int, LiveSnapshot] = {}

    def take(runtime: RunView, state: MotorState) -> None:
        if state.iteration in SHOWN:
            taken[state.iteration] = snapshot(runtime, state, duration_s=16.0)

    trace = tmp_path / "live.jsonl"
    backend = SimBackend(config, arena, seed=3)
    session = Session(
        config, backend=backend, seed=3, trace=trace, on_iteration=take, duration_s=16.0
    )
    run_virtual(session.run())
    records = {r["k"]: r for r in iterations(trace)}
    assert set(taken) == set(SHOWN)
    # The iterations shown do differ in all that the view shows (or the checks below prove
    # little): gated and not, powers of either sign, three winners.
    shown = [records[k] for k in SHOWN]
    assert {r["gated"] for r in shown} == {True, False}
    assert any(r["motor"][0] < 0 < r["motor"][1] for r in shown)
    assert any(r["motor"][1] < 0 < r["motor"][0] for r in shown)
    assert len({r["winner"] for r in shown}) == 3
    for k, snap in taken.items():
        rec = records[k]
        text = _text(snap)
        lines = text.splitlines()
        assert (snap.winner, snap.move) == (rec["winner"], rec["move"])
        left, right = rec["motor"]
        head = f"winner: {rec['winner']}  move {rec['move']}  motors [{left:.2f}, {right:.2f}]"
        assert lines[1] == head + ("  gated: motors off" if rec["gated"] else "")
        for side, power in (("left", left), ("right", right)):
            bar, printed = _motor_row(text, side)
            assert printed == f"{power:+.2f}"
            reverse, forward = bar.split("|")
            # The bar fills from the centre: leftwards in reverse, rightwards forwards.
            assert ("█" in reverse, "█" in forward) == (power < 0, power > 0)
        [winner_line] = [line for line in lines if line.startswith(">")]
        assert f" {rec['winner']} " in winner_line and "WINS" in winner_line
        assert f"iteration {k}" in lines[0] and "/ 16 s" in lines[0]
        for name, proposal in rec["proposals"].items():
            [line] = [line for line in lines[2:] if f" {name} " in line]
            words = line.split()
            assert words[words.index(name) + 1] == ("silent" if proposal is None else "proposing")
            assert ("WINS" in words) == (name == rec["winner"])
            assert words[-2] == (proposal or "-")
        for j, value in enumerate(rec["sensors"]["light"]):
            row = next(line for line in lines if line.startswith(f"light[{j}] "))
            assert row.split()[-1] == f"{value:.3f}"
        assert next(line for line in lines if line.startswith("encoder ")).split()[-1] == str(
            rec["sensors"]["encoder"]
        )
        assert "link" not in text  # no link on the simulator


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

    def update(runtime: RunView, state: MotorState) -> None:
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


def test_a_sensor_that_reads_none_or_a_word_is_shown_as_a_dash() -> None:
    # A plug-in beacon out of view reads None; nothing stops a plug-in reading a word.
    config = make_config(
        [{"name": "cruise", "type": "t_scripted", "priority": 10,
          "params": {"script": [[0.0, "forward"]]}}]
    )  # fmt: skip
    script = {"light": lambda t: (None, 0.5, "dark", float("nan")), "range": lambda t: None}
    last: list[LiveSnapshot] = []
    run_fake(config, 0.5, script=script, on_iteration=lambda rt, st: last.append(snapshot(rt, st)))
    lines = _text(last[-1]).splitlines()
    for label in ("light[0]", "light[2]", "light[3]", "range"):
        [row] = [line for line in lines if line.split()[:1] == [label]]
        assert row.split()[1:] == ["-"]  # no bar, no number
    [lit] = [line for line in lines if line.startswith("light[1]")]
    assert lit.split()[-1] == "0.500" and "█" in lit


def test_a_view_that_fails_is_dropped_once_and_the_run_goes_on(
    caplog: pytest.LogCaptureFixture,
) -> None:
    config = make_config(
        [{"name": "cruise", "type": "t_scripted", "priority": 10,
          "params": {"script": [[0.0, "forward"]]}}]
    )  # fmt: skip
    clock = _Clock()
    calls = 0

    def broken(snap: LiveSnapshot) -> str:
        nonlocal calls
        calls += 1
        raise ValueError("cannot draw")

    view = LiveView(console=Console(file=io.StringIO(), width=100), clock=clock)

    def update(runtime: RunView, state: MotorState) -> None:
        clock.now += 0.25  # a redraw due at every iteration
        view.update(runtime, state)

    view._draw = broken  # type: ignore[method-assign]
    with caplog.at_level(logging.WARNING, logger="subsume.live"):
        result, _, _ = run_fake(config, 2.0, on_iteration=update)
        view.close()
    assert result.iterations == 40  # the whole run, not the first iteration
    assert calls == 1
    assert view.failure == "ValueError: cannot draw"
    [warning] = [r.getMessage() for r in caplog.records if r.name == "subsume.live"]
    assert "ValueError: cannot draw" in warning
