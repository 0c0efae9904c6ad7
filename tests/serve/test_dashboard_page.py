"""``subsume serve``'s page in a real browser: Debian's headless Chromium driven by
Playwright (``tests/observe/browser.py``; skipped, saying what to install, where missing).

Screenshots are saved under the folder the tests print (``SUBSUME_TEST_ARTIFACTS``, default
``build/test-artifacts/serve``).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from served import ARTIFACTS, WAIT_S, Served, robot_folder, serving, wired_robot_folder

from subsume.core.trace import read_trace
from subsume.observe.explain import explain_trace_at

HOSTILE = '<img src=x onerror="window.pwned=1"><script>window.pwned=2</script>'
TIMEOUT_MS = WAIT_S * 1000


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from browser import chromium, unavailable

    reason = unavailable()
    if reason is not None:
        pytest.skip(reason)
    with chromium(width=1600, height=1000) as context:
        yield context


def _open(browser: Any, served: Served, errors: list[str], requests: list[str]) -> Any:
    page = browser.new_page()
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("request", lambda r: requests.append(r.url))
    page.goto(served.url)
    return page


def _shot(page: Any, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    out = ARTIFACTS / name
    page.screenshot(path=str(out), full_page=True)
    print(f"screenshot: {out}")
    return out


def _local_only(served: Served, requests: list[str]) -> None:
    others = [
        u for u in requests if not u.startswith(served.base) and not u.startswith("ws://127.0.0.1")
    ]
    assert others == [], "the page asked the network for something"


def test_the_winner_shown_is_the_traces_at_the_same_instant(browser: Any, tmp_path: Path) -> None:
    from playwright.sync_api import expect

    robot = robot_folder(tmp_path)
    trace = tmp_path / "run.jsonl"
    errors: list[str] = []
    requests: list[str] = []
    with serving(
        robot, "--seed", "1", "--duration", "30", "--speed", "max", "--trace", str(trace)
    ) as served:
        page = _open(browser, served, errors, requests)
        expect(page.locator("#runstate")).to_contain_text("ended (duration)", timeout=TIMEOUT_MS)
        expect(page.locator("#robot")).to_have_text("robot4")
        _, records = read_trace(trace)
        last = [r for r in records if r.get("type") == "it"][-1]
        # The live view stands on the run's last iteration: the trace's.
        expect(page.locator("#t")).to_have_text(f"t = {last['t']:.3f} s", timeout=TIMEOUT_MS)
        expect(page.locator("#winner")).to_have_text(last["winner"] or "nobody")
        assert page.locator("#stack tr.win td.name").inner_text() == last["winner"]
        # Scrubbed back: the page shows the iteration in effect, as subsume explain does.
        page.evaluate("() => window.subsumeDashboard.scrubTo(0.37)")
        expect(page.locator("#t")).to_contain_text("scrubbed back", timeout=TIMEOUT_MS)
        shown_t = float(re.findall(r"t = ([0-9.]+) s", page.locator("#t").inner_text())[0])
        e = explain_trace_at(trace, shown_t)
        assert abs(e.t - shown_t) < 1e-6
        expect(page.locator("#winner")).to_have_text(e.winner or "nobody")
        for layer in e.layers:
            row = page.locator(f'#stack tr:not(.why)[data-name="{layer.name}"]')
            state = layer.role or layer.state
            expect(row.locator("td.state")).to_have_text(state)
            if layer.reason:
                why = page.locator(f'#stack tr.why[data-name="{layer.name}"] td')
                expect(why).to_have_text(layer.reason)
        _shot(page, "dashboard-scrubbed.png")
        page.close()
    assert errors == []
    _local_only(served, requests)


def test_the_editor_locates_an_error_and_applies_a_good_edit(browser: Any, tmp_path: Path) -> None:
    from playwright.sync_api import expect

    robot = robot_folder(tmp_path)
    original = robot.read_text(encoding="utf-8")
    errors: list[str] = []
    requests: list[str] = []
    with serving(robot, "--seed", "2", "--speed", "10x") as served:
        page = _open(browser, served, errors, requests)
        expect(page.locator('#stack tr[data-name="goal_seeking"] td.prio')).to_have_text(
            "20", timeout=TIMEOUT_MS
        )
        editor = page.locator("#editor")
        expect(editor).to_have_value(original, timeout=TIMEOUT_MS)
        lines = original.splitlines()
        line = next(i for i, s in enumerate(lines, 1) if s.strip() == "priority: 20")
        broken = original.replace("    priority: 20\n", "    priority: twenty\n", 1)
        editor.fill(broken)
        problem = page.locator("#problems li").first
        expect(problem).to_contain_text(f"robot4.yaml:{line}:", timeout=TIMEOUT_MS)
        expect(problem).to_contain_text("behaviours.2.priority")
        assert problem.get_attribute("data-line") == str(line)
        assert f"\u25b6 {line}" in page.locator("#gutter").inner_text()
        page.locator("#apply").click()
        expect(page.locator("#edit-status")).to_contain_text("refused", timeout=TIMEOUT_MS)
        assert robot.read_text(encoding="utf-8") == original, "a broken file was written"
        _shot(page, "dashboard-editor-error.png")
        # A good edit: goal seeking moves above slip recovery; the running stack follows.
        editor.fill(original.replace("    priority: 20\n", "    priority: 35\n", 1))
        expect(page.locator("#edit-status")).to_contain_text("valid", timeout=TIMEOUT_MS)
        page.locator("#apply").click()
        expect(page.locator("#edit-status")).to_contain_text("applied", timeout=TIMEOUT_MS)
        row = page.locator('#stack tr[data-name="goal_seeking"] td.prio')
        expect(row).to_have_text("35", timeout=TIMEOUT_MS)
        names = page.locator("#stack tr:not(.why) td.name").all_inner_texts()
        assert names.index("goal_seeking") < names.index("slip_recovery")
        assert "priority: 35" in robot.read_text(encoding="utf-8")
        _shot(page, "dashboard.png")
        # What if random walk went forward in shorter bursts? Both runs, and the diff.
        shorter = robot.read_text(encoding="utf-8").replace(
            "forward_s: [2.0, 6.0]", "forward_s: [0.2, 0.5]"
        )
        editor.fill(shorter)
        page.locator("#whatif-s").fill("30")
        page.locator("#whatif").click()
        out = page.locator("#whatif-out")
        expect(out).to_contain_text("first divergence at", timeout=TIMEOUT_MS)
        expect(out).to_contain_text("random_walk")
        # It says which stretch it compared: the last 30 s, up to the instant it was asked.
        window = re.search(r"the last ([0-9.]+) s: ([0-9.]+)\u2013([0-9.]+) s", out.inner_text())
        assert window is not None, out.inner_text()
        span, t0, t1 = (float(g) for g in window.groups())
        assert span == pytest.approx(t1 - t0, abs=0.11) and span == pytest.approx(
            min(30.0, t1), abs=0.11
        )
        first = re.search(r"first divergence at ([0-9.]+) s", out.inner_text())
        assert first is not None and float(first.group(1)) >= t0 - 1e-6
        _shot(page, "dashboard-whatif.png")
        page.close()
    assert errors == []
    _local_only(served, requests)


def test_each_wire_is_drawn_with_its_own_timer(browser: Any, tmp_path: Path) -> None:
    from playwright.sync_api import expect

    robot = wired_robot_folder(tmp_path)
    errors: list[str] = []
    requests: list[str] = []
    # Seed 2: near 34 s both wires hold at once, each with its own time left.
    with serving(robot, "--seed", "2", "--duration", "35", "--speed", "max") as served:
        page = _open(browser, served, errors, requests)
        expect(page.locator("#runstate")).to_contain_text("ended (duration)", timeout=TIMEOUT_MS)
        t0, t1 = page.evaluate(
            "() => [window.subsumeDashboard.hist().t[0], window.subsumeDashboard.hist().t.at(-1)]"
        )
        page.evaluate(f"() => window.subsumeDashboard.scrubTo({(34.2 - t0) / (t1 - t0)})")
        expect(page.locator("#t")).to_contain_text("scrubbed back", timeout=TIMEOUT_MS)
        shown_t = float(re.findall(r"t = ([0-9.]+) s", page.locator("#t").inner_text())[0])
        status, frame = served.request(f"/api/at?t={shown_t}")
        assert status == 200
        wires = page.locator("#wires li")
        expect(wires).to_have_count(2)
        assert [w["state"] for w in frame["wires"]] == ["holding", "holding"]
        for i, wire in enumerate(frame["wires"]):
            li = wires.nth(i)
            expect(li.locator(".what")).to_have_text(
                f"{wire['kind']}: {wire['by']} \u2192 {wire['of']}"
            )
            expect(li.locator(".timer")).to_have_text(
                f"holding: {wire['left_s']:.2f} s left of {wire['hold_s']:.2f} s"
            )
            assert "holding" in (li.get_attribute("class") or "")
        left = page.locator("#wires li .timer").all_inner_texts()
        assert left[0] != left[1], "each wire has its own countdown"
        _shot(page, "dashboard-wires.png")
        page.close()
    assert errors == []
    _local_only(served, requests)


def test_hostile_names_are_shown_as_text(browser: Any, tmp_path: Path) -> None:
    from playwright.sync_api import expect

    robot = robot_folder(tmp_path, description=HOSTILE)
    errors: list[str] = []
    requests: list[str] = []
    with serving(robot, "--speed", "10x") as served:
        page = _open(browser, served, errors, requests)
        expect(page.locator("#description")).to_have_text(HOSTILE, timeout=TIMEOUT_MS)
        # A behaviour named with markup: the check's message quotes it, as text.
        text = robot.read_text(encoding="utf-8").replace(
            "name: random_walk", "name: '" + HOSTILE.replace("'", "''") + "'"
        )
        page.locator("#editor").fill(text)
        expect(page.locator("#problems li").first).to_contain_text(
            "behaviours.3.name", timeout=TIMEOUT_MS
        )
        assert (
            page.locator(
                "#description img, #description script, #problems img, #problems script"
            ).count()
            == 0
        )
        assert page.evaluate("() => window.pwned === undefined")
        page.close()
    assert errors == []
    _local_only(served, requests)
