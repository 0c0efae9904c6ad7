"""A switch reads the same in every view: ``off``/``on``, as its kind's SensorView says."""

from __future__ import annotations

from pathlib import Path

import pytest
from browser import chromium, open_page, unavailable
from conftest import run_fake
from conftest_data import REPO

from subsume.core.files import load_robot
from subsume.core.motor import MotorState
from subsume.core.runtime import Runtime
from subsume.core.trace import TraceWriter, read_trace
from subsume.observe.explain import explain_at, format_explanation
from subsume.observe.live import LiveSnapshot, snapshot
from subsume.observe.trace_data import load_trace
from subsume.observe.view import build_view_data


def _bump_trace(path: Path, on_iteration: object = None) -> None:
    """The wall follower on the fake backend, its right bumper switch closed from 0.5 s."""
    config = load_robot(REPO / "robots" / "wallfollower.yaml")
    run_fake(
        config,
        1.0,
        script={"bump": lambda t: (False, t >= 0.5)},
        trace=TraceWriter(path),
        on_iteration=on_iteration,
    )


def test_the_bumper_shows_off_and_on_in_explain_the_live_view_the_gif_and_the_page(
    tmp_path: Path,
) -> None:
    from subsume.observe.animate import _Frame

    taken: list[LiveSnapshot] = []

    def take(runtime: Runtime, state: MotorState) -> None:
        if not taken and runtime.bus["bump"].value == (False, True):
            taken.append(snapshot(runtime, state))

    path = tmp_path / "bump.jsonl"
    _bump_trace(path, take)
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


def test_the_replay_page_prints_the_bumper_off_and_on(tmp_path: Path) -> None:
    reason = unavailable()
    if reason is not None:
        pytest.skip(reason)
    from subsume.cli import main

    path = tmp_path / "bump.jsonl"
    _bump_trace(path)
    page_path = tmp_path / "bump.html"
    assert main(["view", str(path), "-o", str(page_path)]) == 0
    with chromium() as browser:
        page = open_page(browser, page_path)
        shown = []
        for t in (0.2, 0.8):
            page.evaluate("(t) => window.subsume.seek(t)", t)
            shown.append(page.locator('#sensors tr[data-sensor="bump"] .sv').inner_text().split())
        page.close()
    assert shown == [["off", "off"], ["off", "on"]]
