"""The dashboard's web server, on aiohttp: the page, a JSON API and one websocket per viewer.

aiohttp was chosen because one package gives all three things the dashboard needs: the
HTTP server, websockets on the same port, and an asynchronous client (the tests and the
bench open 30 viewers with it). An ASGI stack needs three (Starlette, uvicorn, websockets).

Each frame is encoded and framed once and the same bytes written to every viewer. Each
viewer has one slot holding the latest frame, not a queue: a viewer that reads slowly gets
fewer frames (thinned), one whose socket takes longer than :data:`SEND_TIMEOUT_S` to take a
frame is dropped, and neither is ever waited on by the run, which only hands frames to the
server's loop (see :class:`Hub`).

Safe by default: on 127.0.0.1 a request must name this server as its host (a page from
elsewhere cannot reach it by a DNS trick) and a write must come from the page's own origin;
on any other address every request must carry the token the command printed as well.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import secrets
import struct
import threading
import time
from collections.abc import Awaitable, Callable
from importlib import resources
from typing import TYPE_CHECKING, Any

import orjson
from aiohttp import WSMsgType, web

if TYPE_CHECKING:
    from subsume.serve.board import Board
    from subsume.serve.editor import Editor

__all__ = ["LOCAL_HOSTS", "SEND_TIMEOUT_S", "Hub", "Server", "make_app", "page_bytes", "text_frame"]

#: Addresses that need no token: only this machine can reach them.
LOCAL_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})
#: A viewer whose socket has not taken a frame in this long is dropped (seconds, wall).
SEND_TIMEOUT_S = 5.0
#: How soon a frame a socket could not take is tried again (seconds, wall; only while one
#: waits): well inside the 100 ms a frame may be late.
SWEEP_S = 0.025
#: The largest message a viewer may send (a control is a few dozen bytes).
MAX_MESSAGE_BYTES = 4096
#: The page and its assets, from the package (no network at run time).
ASSETS = {
    "/": ("page.html", "text/html"),
    "/dashboard.js": ("dashboard.js", "text/javascript"),
    "/dashboard.css": ("dashboard.css", "text/css"),
}
_CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:;"
    " connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)
_TOKEN = web.AppKey("token", str)
_BOARD: web.AppKey[Board] = web.AppKey("board")
_EDITOR: web.AppKey[Editor] = web.AppKey("editor")
_HUB: web.AppKey[Hub] = web.AppKey("hub")
_HOSTS: web.AppKey[set[str]] = web.AppKey("hosts")
_RERUN: web.AppKey[dict[str, Any]] = web.AppKey("rerun")
# A websocket frame's header: FIN and opcode, then a 7-bit length, or 126 and 16 bits, or
# 127 and 64 bits (RFC 6455 5.2).
_LEN1, _LEN2, _LEN3 = struct.Struct("!BB"), struct.Struct("!BBH"), struct.Struct("!BBQ")


def page_bytes(name: str) -> bytes:
    return resources.files("subsume.serve").joinpath(name).read_bytes()


def _encode(value: Any) -> bytes:
    """``value`` as compact JSON, UTF-8: a NaN or an infinity as null (JSON has no word for
    them), a key that is not a string as its text, anything else as ``str``."""
    try:
        return orjson.dumps(value, default=str, option=orjson.OPT_NON_STR_KEYS)
    except TypeError:  # what orjson refuses (an integer over 64 bits, say): the stdlib
        return json.dumps(_safe_json(value), separators=(",", ":"), default=str).encode()


def text_frame(payload: bytes) -> bytes:
    """``payload`` as one whole websocket text frame from a server (RFC 6455 5.2: FIN, no
    mask, no compression): the same bytes for every viewer, so each frame is framed once."""
    n = len(payload)
    if n < 126:
        return _LEN1.pack(0x81, n) + payload
    if n < 65536:
        return _LEN2.pack(0x81, 126, n) + payload
    return _LEN3.pack(0x81, 127, n) + payload


class _Viewer:
    """One browser: its socket, the newest frame its socket could not take yet, and what it
    got."""

    __slots__ = ("sent", "stuck_since", "thinned", "transport", "waiting", "ws")

    def __init__(self, ws: web.WebSocketResponse, transport: asyncio.Transport) -> None:
        self.ws, self.transport = ws, transport
        self.waiting: bytes | None = None
        #: When a frame first had to wait for this socket (monotonic seconds), or None.
        self.stuck_since: float | None = None
        self.sent = 0
        self.thinned = 0


class Hub:
    """Every viewer of one run, fed from the run's thread through :meth:`offer_threadsafe`.

    Each frame is encoded and framed once and the same bytes written to every socket that
    has taken the last frame whole (its transport holds nothing back); the others keep the
    newest frame for later (thinned). No task per viewer, no timeout per send: one sweep,
    armed only while a socket is backed up, retries them and drops those stuck for
    :data:`SEND_TIMEOUT_S`."""

    def __init__(self) -> None:
        self.viewers: set[_Viewer] = set()
        self.loop: asyncio.AbstractEventLoop | None = None
        #: Messages from viewers that were not a control the board takes: ignored, counted.
        self.bad_messages = 0
        self.dropped = 0
        self.frames = 0
        #: The wall clock a stuck socket is timed by (monotonic seconds).
        self.clock: Callable[[], float] = time.monotonic
        self._sweep_at: asyncio.TimerHandle | None = None

    def offer_threadsafe(self, frame: dict[str, Any]) -> None:
        """Called by the run's thread: hand ``frame`` to the server's loop and return."""
        loop = self.loop
        if loop is None or loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):  # the server is shutting down
            loop.call_soon_threadsafe(self.offer, frame)

    def offer(self, frame: dict[str, Any]) -> None:
        """Send ``frame`` to every viewer (on the server's loop)."""
        self.frames += 1
        frame["viewers"] = {
            "count": len(self.viewers),
            "bad_messages": self.bad_messages,
            "dropped": self.dropped,
        }
        if self.viewers:
            self.send_all(text_frame(_encode(frame)))

    def send_all(self, wire: bytes) -> None:
        """Write one framed message to every viewer that can take it now; the others keep
        it as their newest (it replaces one still waiting: that one is thinned out)."""
        now = self.clock()
        backed_up = False
        for viewer in tuple(self.viewers):
            backed_up = self._give(viewer, wire, now) or backed_up
        if backed_up:
            self._arm()

    def send_to(self, viewer: _Viewer, wire: bytes) -> None:
        """Write one framed message to one viewer, as :meth:`send_all` would."""
        if self._give(viewer, wire, self.clock()):
            self._arm()

    def _give(self, viewer: _Viewer, wire: bytes, now: float) -> bool:
        """Make ``wire`` the viewer's newest frame and write it if its socket can take it;
        whether one still waits."""
        if viewer.waiting is not None:
            viewer.thinned += 1
        viewer.waiting = wire
        return self._flush(viewer, now)

    def sweep(self) -> None:
        """Try again each frame a socket could not take; drop the viewers stuck too long."""
        self._sweep_at = None
        now = self.clock()
        backed_up = False
        for viewer in tuple(self.viewers):
            if viewer.waiting is not None:
                backed_up = self._flush(viewer, now) or backed_up
        if backed_up:
            self._arm()

    def _flush(self, viewer: _Viewer, now: float) -> bool:
        """Write the viewer's waiting frame if its socket took the last one whole; whether
        one still waits."""
        transport = viewer.transport
        if viewer.ws.closed or transport.is_closing():
            # Going (nothing may follow a closing frame): its handler's end forgets it too.
            self.viewers.discard(viewer)
            viewer.waiting = None
            return False
        if not transport.get_write_buffer_size():
            wire, viewer.waiting, viewer.stuck_since = viewer.waiting, None, None
            if wire is not None:
                transport.write(wire)
                viewer.sent += 1
            return False
        if viewer.stuck_since is None:
            viewer.stuck_since = now
        elif now - viewer.stuck_since >= SEND_TIMEOUT_S:
            self.dropped += 1
            self.viewers.discard(viewer)
            viewer.waiting = None
            # It takes nothing, a closing handshake included: the connection is cut, and
            # the viewer's handler ends with its socket.
            transport.abort()
            return False
        return True

    def _arm(self) -> None:
        if self._sweep_at is None:
            self._sweep_at = asyncio.get_running_loop().call_later(SWEEP_S, self.sweep)


def _safe_json(value: Any) -> Any:
    """NaN and infinities as null: JSON has no word for them."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _safe_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_safe_json(v) for v in value]
    return value


def _json(value: Any, status: int = 200) -> web.Response:
    return web.json_response(_safe_json(value), status=status, dumps=json.dumps)


def _refuse(status: int, message: str) -> web.Response:
    return web.json_response({"error": message}, status=status)


@web.middleware
async def _guard(
    request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
) -> web.StreamResponse:
    app = request.app
    hosts = app[_HOSTS]
    if hosts and request.host not in hosts:
        return _refuse(403, "this server answers only at the address it printed")
    token = app[_TOKEN]
    if token:
        given = (
            request.query.get("token")
            or request.headers.get("X-Subsume-Token")
            or request.cookies.get("subsume_token")
            or ""
        )
        if not secrets.compare_digest(given.encode(), token.encode()):
            return _refuse(401, "this dashboard needs the token the command printed (?token=...)")
    origin = request.headers.get("Origin")
    if origin is not None and origin not in {f"http://{request.host}"}:
        return _refuse(403, "requests from another site are refused")
    if request.method == "POST" and request.content_type != "application/json":
        return _refuse(415, "send JSON (Content-Type: application/json)")
    response = await handler(request)
    response.headers.setdefault("Content-Security-Policy", _CSP)
    response.headers.setdefault("X-Content-Type-Options", "nosniff")
    response.headers.setdefault("Referrer-Policy", "no-referrer")
    response.headers.setdefault("Cache-Control", "no-store")
    if token and request.path == "/":
        # The page's own requests (its script, its style) carry the token from here on.
        response.set_cookie("subsume_token", token, httponly=True, samesite="Strict")
    return response


async def _asset(request: web.Request) -> web.StreamResponse:
    name, kind = ASSETS[request.path]
    return web.Response(body=page_bytes(name), content_type=kind, charset="utf-8")


async def _nothing(request: web.Request) -> web.StreamResponse:
    return web.Response(status=204)  # the browser's favicon: the page has none


async def _setup(request: web.Request) -> web.StreamResponse:
    board = request.app[_BOARD]
    return _json({**board.setup, "files": request.app[_EDITOR].names, "status": board.status()})


async def _history(request: web.Request) -> web.StreamResponse:
    return _json(request.app[_BOARD].history())


async def _latest(request: web.Request) -> web.StreamResponse:
    return _json(request.app[_BOARD].latest)


async def _at(request: web.Request) -> web.StreamResponse:
    try:
        t = float(request.query.get("t", ""))
    except ValueError:
        return _refuse(400, "t must be a number of seconds")
    frame = request.app[_BOARD].frame_at(t)
    if frame is None:
        return _refuse(404, f"no control iteration kept at {t:g} s")
    return _json(frame)


def _file_of(request: web.Request, name: object) -> str | None:
    editor = request.app[_EDITOR]
    return name if isinstance(name, str) and editor.path_of(name) is not None else None


_NOT_YOURS = "the editor reads and writes only the robot file it was started with"


async def _read_file(request: web.Request) -> web.StreamResponse:
    name = _file_of(request, request.query.get("path"))
    if name is None:
        return _refuse(403, _NOT_YOURS)
    return _json({"path": name, "text": request.app[_EDITOR].read(name)})


async def _body(request: web.Request) -> dict[str, Any] | None:
    try:
        body = await request.json()
    except (ValueError, UnicodeDecodeError):
        return None
    return body if isinstance(body, dict) else None


async def _edit(request: web.Request, *, write: bool) -> web.StreamResponse:
    body = await _body(request)
    if body is None or not isinstance(body.get("text"), str):
        return _refuse(400, "send {path, text}")
    name = _file_of(request, body.get("path"))
    if name is None:
        return _refuse(403, _NOT_YOURS)
    editor = request.app[_EDITOR]
    work = editor.apply if write else editor.check
    checked = await asyncio.to_thread(work, name, body["text"])
    return _json(checked.to_json())


async def _check(request: web.Request) -> web.StreamResponse:
    return await _edit(request, write=False)


async def _apply(request: web.Request) -> web.StreamResponse:
    return await _edit(request, write=True)


async def _whatif(request: web.Request) -> web.StreamResponse:
    from subsume.serve.whatif import what_if

    body = await _body(request)
    if body is None or not isinstance(body.get("text"), str):
        return _refuse(400, "send {path, text, seconds}")
    name = _file_of(request, body.get("path"))
    if name is None:
        return _refuse(403, _NOT_YOURS)
    seconds = body.get("seconds", 30)
    if isinstance(seconds, bool) or not isinstance(seconds, int | float) or not seconds > 0:
        return _refuse(400, "seconds must be a number above 0")
    board, editor = request.app[_BOARD], request.app[_EDITOR]
    # Checked as Apply checks it: the edited run takes it over by a hot reload.
    checked = await asyncio.to_thread(editor.check, name, body["text"])
    if not checked.ok or checked.config is None:
        return _json({"ok": False, **checked.to_json(), "text": ""})
    if not board.virtual:
        return _refuse(409, "what-if reruns a simulation: this run is not simulated")
    now_s = board.now
    start, reloads = board.replay()
    if start is None or now_s <= 0:
        return _refuse(409, "the run has not made a control iteration yet: nothing to rerun")
    rerun = request.app[_RERUN]
    try:
        result = await asyncio.to_thread(
            what_if,
            start,
            checked.config,
            seed=board.seed,
            now_s=now_s,
            seconds=float(seconds),
            reloads=reloads,
            seen=board.winners(now_s - float(seconds), now_s),
            **rerun,
        )
    except ValueError as exc:  # the run restarted meanwhile, as another robot
        return _refuse(409, f"what-if cannot hand this file over: {exc}")
    if result is None:
        return _refuse(429, "a what-if is running already; wait for it")
    return _json({"ok": True, "problems": [], **result.to_json()})


async def _control(request: web.Request) -> web.StreamResponse:
    body = await _body(request)
    board = request.app[_BOARD]
    try:
        if body is None or not isinstance(body.get("op"), str):
            raise ValueError("send {op, value}")
        board.control(body["op"], body.get("value"))
    except ValueError as exc:
        return _refuse(400, str(exc))
    return _json(board.status())


async def _socket(request: web.Request) -> web.StreamResponse:
    app = request.app
    hub, board = app[_HUB], app[_BOARD]
    # No per-message deflate: it would compress every frame once per viewer.
    # (The hub writes frames it framed itself: uncompressed, as this socket's are.)
    ws = web.WebSocketResponse(max_msg_size=MAX_MESSAGE_BYTES, heartbeat=None, compress=False)
    await ws.prepare(request)
    transport = request.transport
    if transport is None:  # the browser went already
        return ws
    viewer = _Viewer(ws, transport)
    hub.viewers.add(viewer)
    if board.latest is not None:
        hub.send_to(viewer, text_frame(_encode(board.latest)))
    try:
        async for msg in ws:
            if msg.type != WSMsgType.TEXT:
                hub.bad_messages += 1
                continue
            try:
                data = json.loads(msg.data)
                if not isinstance(data, dict) or not isinstance(data.get("op"), str):
                    raise ValueError("not a control")
                if data["op"] == "ping":  # a round trip, for a client to time
                    hub.send_to(viewer, text_frame(_encode({"type": "pong", "wall": time.time()})))
                    continue
                board.control(data["op"], data.get("value"))
            except (ValueError, TypeError, RecursionError):
                hub.bad_messages += 1
    finally:
        hub.viewers.discard(viewer)
    return ws


def make_app(
    board: Board,
    editor: Editor,
    hub: Hub,
    *,
    token: str = "",
    hosts: set[str] | None = None,
    rerun: dict[str, Any] | None = None,
) -> web.Application:
    """The dashboard's application. ``token``: asked of every request when not empty;
    ``hosts``: the ``Host`` headers answered (empty: any, as on a public address; the set may
    be filled in once the port is bound); ``rerun``: how a what-if builds its runs
    (``options`` for the backend, ``backend`` by name)."""
    app = web.Application(middlewares=[_guard], client_max_size=2 * 1024 * 1024)
    app[_TOKEN], app[_BOARD], app[_EDITOR], app[_HUB], app[_HOSTS] = (
        token,
        board,
        editor,
        hub,
        (set() if hosts is None else hosts),
    )
    app[_RERUN] = dict(rerun or {})
    for path in ASSETS:
        app.router.add_get(path, _asset)
    app.router.add_get("/favicon.ico", _nothing)
    app.router.add_get("/api/setup", _setup)
    app.router.add_get("/api/history", _history)
    app.router.add_get("/api/latest", _latest)
    app.router.add_get("/api/at", _at)
    app.router.add_get("/api/file", _read_file)
    app.router.add_post("/api/check", _check)
    app.router.add_post("/api/apply", _apply)
    app.router.add_post("/api/control", _control)
    app.router.add_post("/api/whatif", _whatif)
    app.router.add_get("/ws", _socket)
    return app


class Server:
    """The application served from a thread of its own, on an ordinary event loop: the run
    keeps the main thread (and its virtual time), the viewers never wait on it."""

    def __init__(self, app: web.Application, hub: Hub, host: str, port: int) -> None:
        self.app, self.hub, self.host, self.port = app, hub, host, port
        self._listening = threading.Event()
        self._error: BaseException | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: web.AppRunner | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> int:
        """Bind and serve; the port bound (``port`` 0 picks a free one). Raises OSError."""
        self._thread = threading.Thread(target=self._serve, name="subsume-serve", daemon=True)
        self._thread.start()
        self._listening.wait()
        if self._error is not None:
            raise self._error
        return self.port

    def _serve(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            runner = web.AppRunner(self.app, access_log=None, handle_signals=False)
            loop.run_until_complete(runner.setup())
            site = web.TCPSite(runner, self.host, self.port, reuse_address=True)
            loop.run_until_complete(site.start())
            self._runner = runner
            bound = runner.addresses[0]
            self.port = int(bound[1])
            self.hub.loop = loop
        except BaseException as exc:  # reported by start() on the caller's thread
            self._error = exc
            self._listening.set()
            loop.close()
            return
        self._listening.set()
        try:
            loop.run_forever()
        finally:
            self.hub.loop = None
            loop.run_until_complete(runner.cleanup())
            loop.close()

    def cpu_s(self) -> float:
        """CPU seconds the server's thread has used so far (0.0 before it starts), from the
        thread's own CPU clock (where the system has one: Linux has)."""
        thread = self._thread
        if thread is None or thread.ident is None or not thread.is_alive():
            return 0.0
        return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))

    def stop(self) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(timeout=10.0)
