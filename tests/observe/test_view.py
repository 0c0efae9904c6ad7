"""``subsume view``: the self-contained replay page, checked as data and in a real browser.

The browser tests open the page in Debian's headless Chromium through Playwright (see
``tests/observe/browser.py``); they skip, saying what to install, where either is missing.
"""

from __future__ import annotations

import itertools
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from browser import canvas_signature, chromium, open_page, unavailable

from subsume.cli import main
from subsume.core.trace import read_trace
from subsume.observe.view import write_view

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"
DATA_RE = re.compile(r'<script type="application/json" id="trace-data">(.*?)</script>', re.S)


def _run(tmp: Path, name: str, *extra: str) -> Path:
    trace = tmp / f"{name}.jsonl"
    code = main(["run", str(ROBOT4), *extra, "--trace", str(trace), "--json"])
    assert code == 0
    return trace


@pytest.fixture(scope="module")
def traces(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Seed 1 for 30 s (a bulb is reached early on) and a fake-backend run."""
    tmp = tmp_path_factory.mktemp("view")
    return {
        "sim": _run(tmp, "sim", "--seed", "1", "--duration", "30"),
        "fake": _run(tmp, "fake", "--backend", "fake", "--duration", "2"),
    }


@pytest.fixture(scope="module")
def pages(traces: dict[str, Path]) -> dict[str, Path]:
    out = {}
    for name, trace in traces.items():
        out[name] = trace.with_suffix(".html")
        assert main(["view", str(trace), "-o", str(out[name])]) == 0
    return out


def _embedded(page: Path) -> dict[str, Any]:
    match = DATA_RE.search(page.read_text(encoding="utf-8"))
    assert match is not None
    data: dict[str, Any] = json.loads(match.group(1))
    return data


def _iterations(trace: Path) -> list[dict[str, Any]]:
    return [r for r in read_trace(trace)[1] if r["type"] == "it"]


# -- the page as a file ----------------------------------------------------------------------


def test_page_is_self_contained(pages: dict[str, Path]) -> None:
    text = pages["sim"].read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert not re.search(r"\b(src|href)\s*=", text), "the page loads nothing from elsewhere"
    assert "http://" not in text and "https://" not in text
    assert "default-src 'none'" in text  # the CSP forbids any request, should one slip in
    assert "__SUBSUME_" not in text


def test_embedded_data_matches_the_trace(traces: dict[str, Path], pages: dict[str, Path]) -> None:
    its = _iterations(traces["sim"])
    data = _embedded(pages["sim"])
    names = [b["name"] for b in data["behaviours"]]
    assert names == ["bucket_avoidance", "slip_recovery", "goal_seeking", "random_walk"]
    assert data["stride"] == 1 and len(data["t"]) == len(its) == 600
    for i in (0, 123, 599):
        rec = its[i]
        assert data["t"][i] == rec["t"] and data["k"][i] == rec["k"]
        w = data["winner"][i]
        assert (names[w] if w >= 0 else None) == rec["winner"]
        assert [data["x"][i], data["y"][i]] == pytest.approx(rec["pose"][:2], abs=6e-4)
        assert data["motor"][i] == pytest.approx(rec["motor"])
        for j, name in enumerate(names):
            p = data["proposals"][j][i]
            assert (data["labels"][p] if p >= 0 else None) == rec["proposals"][name]
    assert data["arena"]["name"] == "seed" and len(data["arena"]["lamps"]) == 4
    reached = [e for e in data["events"] if e["kind"] == "bulb_reached"]
    recorded = [r for r in read_trace(traces["sim"])[1] if r.get("kind") == "bulb_reached"]
    assert reached and [e["t"] for e in reached] == pytest.approx([r["t"] for r in recorded])
    assert data["lit"][0] == 0 and data["lit"][-1] == reached[-1]["next"]


def test_script_breaking_strings_are_escaped(traces: dict[str, Path], tmp_path: Path) -> None:
    evil = "</script><script>alert(1)</script><!--"
    lines = traces["fake"].read_text(encoding="utf-8").splitlines(keepends=True)
    event = {"type": "event", "t": 0.05, "kind": "behaviour_failed", "error": evil}
    lines.insert(1, json.dumps(event) + "\n")
    trace = tmp_path / "evil.jsonl"
    trace.write_text("".join(lines), encoding="utf-8")
    html = write_view(trace, tmp_path / "evil.html").path.read_text(encoding="utf-8")
    assert evil not in html and html.count("</script>") == 2
    assert _embedded(tmp_path / "evil.html")["events"][0]["error"] == evil


def test_long_run_page_stays_small(tmp_path: Path) -> None:
    trace = _run(tmp_path, "long", "--seed", "0", "--duration", "300")
    result = write_view(trace, tmp_path / "long.html")
    assert result.frames == result.iterations == 6000 and result.complete
    assert result.bytes < 1_000_000, f"{result.bytes} bytes for a 300 s run"


def test_large_traces_are_downsampled(traces: dict[str, Path], tmp_path: Path) -> None:
    result = write_view(traces["sim"], tmp_path / "small.html", max_frames=50)
    data = _embedded(result.path)
    assert result.stride == 13 and result.frames == len(data["t"]) == 48
    assert data["t"][-1] == _iterations(traces["sim"])[-1]["t"]  # the last one is kept


def _fail(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err
    return err


def test_bad_input_is_one_line_and_exit_2(
    traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "x.html")
    assert "no such trace file" in _fail(["view", str(tmp_path / "none.jsonl"), "-o", out], capsys)
    text = traces["sim"].read_text(encoding="utf-8")
    cut = tmp_path / "cut.jsonl"
    cut.write_text(text[: len(text) // 2], encoding="utf-8")
    assert "truncated" in _fail(["view", str(cut), "-o", out], capsys)
    other = tmp_path / "notes.txt"
    other.write_text("hello\n", encoding="utf-8")
    assert "not a subsume trace" in _fail(["view", str(other), "-o", out], capsys)
    empty = tmp_path / "empty.jsonl"
    empty.write_text("", encoding="utf-8")
    assert "empty" in _fail(["view", str(empty), "-o", out], capsys)
    header_only = tmp_path / "header.jsonl"
    header_only.write_text(text.splitlines(keepends=True)[0], encoding="utf-8")
    assert "no control iterations" in _fail(["view", str(header_only), "-o", out], capsys)
    assert "cannot write" in _fail(["view", str(traces["sim"]), "-o", str(tmp_path)], capsys)
    assert not Path(out).exists()


def test_a_trace_cut_between_lines_is_replayed_with_a_warning(
    traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = traces["sim"].read_text(encoding="utf-8").splitlines(keepends=True)
    cut = tmp_path / "cut.jsonl"
    cut.write_text("".join(lines[:101]), encoding="utf-8")
    assert main(["view", str(cut), "-o", str(tmp_path / "cut.html")]) == 0
    assert "no 'end' record" in capsys.readouterr().err
    assert _embedded(tmp_path / "cut.html")["end"] is None


# -- the page in a browser -------------------------------------------------------------------


@pytest.fixture(scope="module")
def browser(pages: dict[str, Path]) -> Iterator[Any]:
    """Chromium, started after the pages are made: Playwright's sync API runs an event loop
    of its own in this thread, and ``subsume run`` could not run its loop beside it."""
    reason = unavailable()
    if reason is not None:
        pytest.skip(reason)
    with chromium() as context:
        yield context


@pytest.fixture
def page(browser: Any, pages: dict[str, Path]) -> Iterator[Any]:
    """The seed-1 page, fresh, its clock paused (only a test moves it); afterwards: no script
    errors, no request but the page."""
    requests: list[str] = []
    errors: list[str] = []

    def on_request(request: Any) -> None:
        requests.append(request.url)

    browser.on("request", on_request)
    try:
        p = open_page(browser, pages["sim"], errors=errors, clock_paused=True)
        yield p
        p.close()
    finally:
        browser.remove_listener("request", on_request)
    assert errors == [], errors
    assert requests == [pages["sim"].resolve().as_uri()], "the page made network requests"


def _state(page: Any) -> dict[str, Any]:
    state: dict[str, Any] = page.evaluate("window.subsume.state()")
    return state


def test_page_draws_the_arena_and_robot(page: Any) -> None:
    sig = canvas_signature(page)
    assert sig["width"] >= 400 and sig["height"] >= 400
    assert sig["other"] > 0.1 * sig["width"] * sig["height"], "the canvas is (nearly) blank"
    assert canvas_signature(page, "timeline")["other"] > 1000
    state = _state(page)
    assert state["frame"] == 0 and state["pose"] == pytest.approx([1.5, 1.5, 1.571], abs=1e-3)
    assert page.locator("#proposals tr").count() == 4


def test_scrubbing_moves_the_robot(page: Any, traces: dict[str, Path]) -> None:
    its = _iterations(traces["sim"])
    before = canvas_signature(page)
    page.locator("#scrub").evaluate(
        "(s, v) => { s.value = String(v); s.dispatchEvent(new Event('input')); }", 399
    )
    state = _state(page)
    assert state["frame"] == 399 and state["k"] == its[399]["k"]
    assert state["pose"][:2] == pytest.approx(its[399]["pose"][:2], abs=6e-4)
    assert state["pose"][:2] != pytest.approx([1.5, 1.5], abs=0.05)
    after = canvas_signature(page)
    assert after["hash"] != before["hash"]
    assert page.locator("#time").inner_text().startswith(f"t {its[399]['t']:.2f} s")


def test_the_panel_shows_the_winner_at_a_time(page: Any, traces: dict[str, Path]) -> None:
    its = _iterations(traces["sim"])
    # Pick one moment won by each behaviour that ever won, and check the whole panel.
    firsts: dict[str, int] = {}
    for i, rec in enumerate(its):
        firsts.setdefault(rec["winner"], i)
    assert len(firsts) >= 3
    for winner, i in firsts.items():
        rec = its[i]
        state = page.evaluate("(t) => window.subsume.seek(t)", rec["t"] + 0.01)
        assert state["frame"] == i and state["winner"] == winner
        assert page.locator("#winner").inner_text() == (winner or "none")
        row = page.locator("#proposals tr.win")
        assert row.count() == 1 and row.get_attribute("data-behaviour") == winner
        assert row.locator(".pv").inner_text() == rec["proposals"][winner]
        assert page.locator("#move").inner_text().endswith(rec["move"])
        motor = page.locator("#motor")
        left, right = rec["motor"]
        assert f"left {left:.2f}" in motor.inner_text()
        assert f"right {right:.2f}" in motor.inner_text()
        light = page.locator('#sensors tr[data-sensor="light"] .sv').inner_text()
        shown = [float(v) for v in light.split()]
        assert shown == pytest.approx(rec["sensors"]["light"], abs=6e-4)
        encoder = page.locator('#sensors tr[data-sensor="encoder"]').inner_text()
        assert f"{rec['sensors']['encoder']} ticks" in encoder


def test_clicking_the_timeline_jumps_there(page: Any, traces: dict[str, Path]) -> None:
    its = _iterations(traces["sim"])
    box = page.locator("#timeline").bounding_box()
    t0, t1 = its[0]["t"], its[-1]["t"]
    for fraction in (0.25, 0.8):
        page.mouse.click(box["x"] + fraction * box["width"], box["y"] + 10)
        state = _state(page)
        assert state["t"] == pytest.approx(t0 + fraction * (t1 - t0), abs=0.15)
        rec = its[state["frame"]]
        assert state["k"] == rec["k"] and state["winner"] == rec["winner"]
        assert page.locator("#winner").inner_text() == (rec["winner"] or "none")


def test_the_lit_lamp_changes_when_a_bulb_is_reached(page: Any) -> None:
    before = page.evaluate("window.subsume.seek(11.5)")
    pixels_before = canvas_signature(page)["hash"]
    after = page.evaluate("window.subsume.seek(12.0)")
    assert (before["lit"], after["lit"]) == (0, 1)
    assert canvas_signature(page)["hash"] != pixels_before
    assert "bulb_reached" in page.locator("#events").inner_text()


#: Counts the page's animation frames (its own requestAnimationFrame callbacks).
COUNT_FRAMES_JS = """() => {
  window.animationFrames = 0;
  const count = () => { window.animationFrames++; requestAnimationFrame(count); };
  requestAnimationFrame(count);
}"""


def _animation_frames(page: Any) -> int:
    frames: int = page.evaluate("window.animationFrames")
    return frames


def test_play_advances_and_pause_stops(page: Any) -> None:
    # The page's clock moves only by run_for, so what a step shows does not depend on how
    # fast the machine is: 100 ms of it is six animation frames, 0.4 s of the run at 4x.
    page.evaluate(COUNT_FRAMES_JS)
    page.evaluate("window.subsume.setSpeed(4)")
    page.locator("#play").click()
    start = _state(page)
    frames = [start["frame"]]
    for _ in range(5):
        page.clock.run_for(100)
        frames.append(_state(page)["frame"])
    played = _state(page)
    assert played["playing"]
    assert all(a < b for a, b in itertools.pairwise(frames)), frames
    assert 4 * 0.45 <= played["clock"] - start["clock"] <= 4 * 0.5  # the speed chosen
    page.locator("#play").click()
    stopped = _state(page)
    assert not stopped["playing"]
    counted = _animation_frames(page)
    page.clock.run_for(500)
    assert _animation_frames(page) - counted >= 30  # the page went on drawing frames ...
    assert _state(page)["frame"] == stopped["frame"]  # ... none of which moved the replay
    assert _state(page)["clock"] == stopped["clock"]


def test_a_trace_without_poses_still_replays(browser: Any, pages: dict[str, Path]) -> None:
    errors: list[str] = []
    p = open_page(browser, pages["fake"], errors=errors)
    state = p.evaluate("window.subsume.seek(1.0)")
    assert state["pose"] is None and state["winner"] == "slip_recovery"
    assert p.locator("#winner").inner_text() == "slip_recovery"
    p.close()
    assert errors == []
