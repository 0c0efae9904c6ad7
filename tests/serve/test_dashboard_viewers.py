"""Many viewers of one run: 30 websockets at once, each fed from its own latest-frame slot;
a viewer that does not take its frames is thinned, and one that stalls is dropped."""

from __future__ import annotations

import asyncio
import json
import statistics
import time
from pathlib import Path
from typing import Any

import aiohttp
import pytest
from served import WAIT_S, robot_folder, serving

from subsume.serve import app as served_app
from subsume.serve.app import Hub, _Viewer

VIEWERS = 30
FRAMES = 20


async def _watch(url: str, n: int) -> list[float]:
    """One viewer: the lag of each of ``n`` frames behind the run, seconds of wall time."""
    lags: list[float] = []
    last_t = -1.0
    async with aiohttp.ClientSession() as http, http.ws_connect(url) as ws:
        while len(lags) < n:
            msg = await ws.receive(timeout=WAIT_S)
            assert msg.type == aiohttp.WSMsgType.TEXT, msg
            frame = json.loads(msg.data)
            if frame.get("type") != "frame":
                continue
            lags.append(time.time() - frame["wall"])
            assert frame["t"] >= last_t  # each viewer sees the run go forward
            last_t = frame["t"]
    return lags


def test_thirty_viewers_get_frames_at_once(tmp_path: Path) -> None:
    robot = robot_folder(tmp_path)
    with serving(robot, "--speed", "1x") as served:
        url = served.base.replace("http", "ws") + "/ws"

        async def all_of_them() -> list[list[float]]:
            return await asyncio.gather(*(_watch(url, FRAMES) for _ in range(VIEWERS)))

        lags = asyncio.run(asyncio.wait_for(all_of_them(), WAIT_S * 2))
        frame = served.latest()
        assert frame is not None and frame["status"]["run"] == 1
    assert len(lags) == VIEWERS and all(len(v) == FRAMES for v in lags)
    flat = sorted(x for v in lags for x in v)
    p95 = flat[int(0.95 * (len(flat) - 1))]
    p50 = statistics.median(flat)
    print(f"30 viewers: frame latency p50 {p50 * 1000:.1f} ms, p95 {p95 * 1000:.1f} ms")
    # The goal (100 ms) is the bench's to measure on a quiet machine; here only that no
    # viewer fell seconds behind while 29 others were fed.
    assert p95 < 2.0


class _StuckSocket:
    """A viewer's socket that takes one frame, then never another."""

    def __init__(self) -> None:
        self.closed = False
        self.sent: list[str] = []

    async def send_str(self, data: str) -> None:
        self.sent.append(data)
        if len(self.sent) > 1:
            await asyncio.Event().wait()

    async def close(self) -> None:
        self.closed = True


def test_a_slow_viewer_is_thinned_then_dropped_and_the_others_fed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(served_app, "SEND_TIMEOUT_S", 0.2)

    async def go() -> tuple[Hub, Any, Any, list[str]]:
        hub = Hub()
        stuck, quick = _StuckSocket(), _StuckSocket()
        slow, fast = _Viewer(stuck), _Viewer(quick)  # type: ignore[arg-type]
        hub.viewers |= {slow, fast}
        feeder = asyncio.create_task(hub.feed(slow))
        got: list[str] = []
        for t in range(10):
            hub.offer({"type": "frame", "t": t})
            await asyncio.sleep(0)
            got.append(fast.latest or "")  # the quick viewer's slot always holds the newest
            fast.latest = None
        await asyncio.wait_for(feeder, WAIT_S)  # ends: the slow viewer is dropped
        return hub, slow, stuck, got

    hub, slow, stuck, got = asyncio.run(go())
    assert [json.loads(g)["t"] for g in got] == list(range(10))
    assert len(stuck.sent) == 2  # one taken, one it never finished taking
    assert slow.thinned >= 7  # the frames that came while it was stuck replaced each other
    assert stuck.closed and hub.dropped == 1
