"""Many viewers of one run: 30 websockets at once, each fed from its own latest-frame slot;
a viewer that does not take its frames is thinned, and one that stalls is dropped. Each
frame is encoded and framed once, and the same bytes go to every viewer."""

from __future__ import annotations

import asyncio
import json
import statistics
import time
from pathlib import Path
from typing import Any

import aiohttp
import pytest
from aiohttp import web
from served import WAIT_S, robot_folder, serving

from subsume.serve import app as served_app
from subsume.serve.app import Hub, _Viewer, text_frame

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


class _Socket:
    """A viewer's websocket and transport in one: it takes ``takes`` frames whole, then holds
    back whatever is written to it (a viewer that stopped reading) until ``drain()``."""

    def __init__(self, takes: int = 1_000_000) -> None:
        self.takes = takes
        self.written: list[bytes] = []
        self.held = 0
        self.closed = False
        self.aborted = False

    def write(self, data: bytes) -> None:
        self.written.append(data)
        if len(self.written) > self.takes:
            self.held += len(data)

    def get_write_buffer_size(self) -> int:
        return self.held

    def drain(self) -> None:
        """The viewer reads again: it takes what was held back, and every frame after."""
        self.held, self.takes = 0, 1_000_000

    def is_closing(self) -> bool:
        return self.aborted

    def abort(self) -> None:
        self.aborted = True


def _hub(*sockets: _Socket) -> tuple[Hub, list[_Viewer], list[float]]:
    """A hub with a viewer on each socket, timed by a clock the test moves."""
    hub = Hub()
    now = [100.0]
    hub.clock = lambda: now[0]
    viewers = [_Viewer(s, s) for s in sockets]  # type: ignore[arg-type]
    hub.viewers |= set(viewers)
    return hub, viewers, now


def _frame_t(data: bytes) -> float:
    return float(json.loads(data[4:] if data[1] == 126 else data[2:])["t"])


def test_each_frame_is_encoded_once_and_the_same_bytes_go_to_every_viewer() -> None:
    async def go() -> list[_Socket]:
        sockets = [_Socket() for _ in range(VIEWERS)]
        hub, _, _ = _hub(*sockets)
        for t in range(3):
            hub.offer({"type": "frame", "t": t, "pad": "x" * 200})
        return sockets

    sockets = asyncio.run(go())
    assert all(len(s.written) == 3 for s in sockets)
    for i in range(3):
        assert len({id(s.written[i]) for s in sockets}) == 1  # one object, written 30 times
    assert [_frame_t(d) for d in sockets[0].written] == [0, 1, 2]


def test_a_slow_viewer_is_thinned_then_dropped_and_the_others_fed() -> None:
    async def go() -> tuple[Hub, _Viewer, _Socket, _Socket]:
        stuck, quick = _Socket(takes=1), _Socket()
        hub, (slow, _), now = _hub(stuck, quick)
        for t in range(10):
            hub.offer({"type": "frame", "t": t})
            now[0] += 0.05
        assert slow in hub.viewers and not stuck.aborted  # half a second stuck: kept
        now[0] += served_app.SEND_TIMEOUT_S
        hub.sweep()
        hub.offer({"type": "frame", "t": 10})
        return hub, slow, stuck, quick

    hub, slow, stuck, quick = asyncio.run(go())
    assert [_frame_t(d) for d in quick.written] == list(range(11))
    assert len(stuck.written) == 2  # one taken, one it never finished taking
    assert slow.thinned == 7  # frames 2 to 8, each replaced by the next while it was stuck
    assert stuck.aborted and hub.dropped == 1 and slow not in hub.viewers


def test_a_viewer_that_catches_up_gets_the_newest_frame_and_is_kept() -> None:
    async def go() -> tuple[Hub, _Viewer, _Socket]:
        lagging = _Socket(takes=1)
        hub, (viewer,), now = _hub(lagging)
        for t in range(4):
            hub.offer({"type": "frame", "t": t})
            now[0] += 0.05
        hub.sweep()  # still held back: nothing more written
        assert len(lagging.written) == 2
        lagging.drain()
        hub.sweep()
        now[0] += served_app.SEND_TIMEOUT_S  # long after: it took its frames meanwhile
        hub.offer({"type": "frame", "t": 4})
        return hub, viewer, lagging

    hub, viewer, lagging = asyncio.run(go())
    assert [_frame_t(d) for d in lagging.written] == [0, 1, 3, 4]
    assert viewer.thinned == 1 and viewer in hub.viewers and hub.dropped == 0


def test_a_viewer_whose_socket_is_closing_gets_nothing_more_and_is_forgotten() -> None:
    async def go() -> tuple[Hub, _Viewer, _Socket, _Socket]:
        going, staying = _Socket(), _Socket()
        hub, (gone, _), _ = _hub(going, staying)
        going.closed = True  # it sent its closing frame: nothing may follow it
        hub.offer({"type": "frame", "t": 0})
        return hub, gone, going, staying

    hub, gone, going, staying = asyncio.run(go())
    assert going.written == [] and gone not in hub.viewers and hub.dropped == 0
    assert [_frame_t(d) for d in staying.written] == [0]


def test_a_frame_orjson_refuses_is_sent_all_the_same() -> None:
    async def go() -> _Socket:
        socket = _Socket()
        hub, _, _ = _hub(socket)
        hub.offer({"type": "frame", "t": 1, "status": {"seed": 2**70, "x": float("nan")}})
        return socket

    (data,) = asyncio.run(go()).written
    frame = json.loads(data[2:] if data[1] < 126 else data[4:])
    assert frame["status"] == {"seed": 2**70, "x": None}


@pytest.mark.parametrize("size", [5, 125, 126, 3000, 65535, 65536, 200_000])
def test_a_frame_framed_by_the_hub_reads_back_whole_at_a_websocket_client(size: int) -> None:
    text = ("é→" * size)[:size]  # the length counted in bytes of UTF-8, not characters

    async def go() -> list[Any]:
        hub = Hub()

        async def handler(request: web.Request) -> web.WebSocketResponse:
            ws = web.WebSocketResponse(compress=False)
            await ws.prepare(request)
            assert request.transport is not None
            hub.send_to(_Viewer(ws, request.transport), text_frame(text.encode()))
            async for _ in ws:
                pass
            return ws

        app = web.Application()
        app.router.add_get("/ws", handler)
        runner = web.AppRunner(app)
        await runner.setup()
        site = web.TCPSite(runner, "127.0.0.1", 0)
        await site.start()
        port = runner.addresses[0][1]
        try:
            async with (
                aiohttp.ClientSession() as http,
                http.ws_connect(f"http://127.0.0.1:{port}/ws", max_msg_size=0) as ws,
            ):
                msg = await ws.receive(timeout=WAIT_S)
                return [msg.type, msg.data]
        finally:
            await runner.cleanup()

    kind, data = asyncio.run(go())
    assert kind == aiohttp.WSMsgType.TEXT and data == text
