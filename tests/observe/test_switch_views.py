"""A switch reads the same in every view: ``off``/``on``, as its kind's SensorView says."""

from __future__ import annotations

from pathlib import Path

from conftest import run_fake
from conftest_data import REPO

from subsume.config.files import load_robot
from subsume.motor import MotorState
from subsume.observe.explain import explain_at, format_explanation
from subsume.observe.live import LiveSnapshot, snapshot
from subsume.observe.trace_data import load_trace
from subsume.observe.view import build_view_data
from subsume.runtime import Runtime
from subsume.trace import TraceWriter, read_trace


def test_the_bumper_shows_off_and_on_in_explain_the_live_view_the_gif_and_the_page(
    tmp_path: Path,
) -> None:
    from subsume.observe.animate import _Frame

    config = load_robot(REPO / "robots" / "wallfollower.yaml")
    taken: list[LiveSnapshot] = []

    def take(runtime: Runtime, state: MotorState) -> None:
        if not taken and runtime.bus["bump"].value == (False, True):
            taken.append(snapshot(runtime, state))

    path = tmp_path / "bump.jsonl"
    run_fake(
        config,
        1.0,
        script={"bump": lambda t: (False, t >= 0.5)},
        trace=TraceWriter(path),
        on_iteration=take,
    )
    _, records = read_trace(path)
    assert [False, True] in [r["sensors"]["bump"] for r in records if r["type"] == "it"]

    data = load_trace(path)
    e = explain_at(data, 0.8)
    assert "bump [off, on]" in format_explanation(e)
    assert e.to_json()["sensors"]["bump"] == [False, True]  # as the trace holds it

    [live] = [s for s in taken[0].sensors if s.name == "bump"]
    assert live.texts == ("off", "on")

    frame = _Frame(data, 40.0)
    frame.render(data.index_at(0.8), 0.8, 0, 1)
    assert "bump    off on" in frame.values.get_text()

    meta = build_view_data(data)["sensor_meta"]["bump"]
    assert meta["states"] == ["off", "on"]  # what the page's panel prints by
