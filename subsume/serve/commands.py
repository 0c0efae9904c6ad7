"""``subsume serve ROBOT``: run a robot and show it live in a browser (the dashboard).

The run is a :class:`~subsume.core.session.Session` like every other; the dashboard watches
it as an observer (:class:`~subsume.serve.board.Board`) and serves the page from a thread of
its own. With the simulator the page can pause, step, change the pace and restart with a new
seed; with every backend it shows the stack, the sensors and the motors, and edits the robot
file with hot reload.
"""

from __future__ import annotations

import argparse
import math
import secrets
import signal
import sys
from pathlib import Path
from typing import Any

from subsume.errors import UsageError

__all__ = ["add_parsers", "cmd_serve", "dashboard_url"]

#: The port tried first; 0 asks the system for a free one.
DEFAULT_PORT = 8765


def dashboard_url(host: str, port: int, token: str = "") -> str:
    """The address the command prints: the token in it when one is needed."""
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/" + (f"?token={token}" if token else "")


def cmd_serve(args: argparse.Namespace) -> int:
    from subsume.core.files import check_named_files, load_robot

    config = load_robot(args.config)  # a config error: one located line, before any server
    check_named_files(config, args.config, given={"arena"} if args.arena else set())
    from subsume.core.session import backend_config

    if args.trace is not None:
        from subsume.core.trace import check_trace_target

        # Before any work (docs/outputs.md): a file there that is not a trace is kept.
        check_trace_target(args.trace, force=False, inputs=[args.config, args.arena])
    virtual = backend_config(config, args.backend).virtual_time
    if args.speed != "1x" and not virtual:
        raise UsageError(f"--speed {args.speed} needs the simulator: hardware runs in real time")
    # Without aiohttp, the command line names the extra that installs it (OPTIONAL_MODULES).
    from subsume.serve.app import LOCAL_HOSTS, Hub, Server, make_app
    from subsume.serve.board import Board
    from subsume.serve.editor import Editor

    local = args.host in LOCAL_HOSTS
    token = "" if local else secrets.token_urlsafe(18)
    hub = Hub()
    board = Board(hub.offer_threadsafe)
    board.control("pace", args.speed)
    if args.paused:
        board.control("pause")
    session_box: list[Any] = []
    editor = Editor(
        [str(args.config)], running=lambda: session_box[0].config if session_box else None
    )
    hosts: set[str] = set()
    rerun = {"options": {"arena": args.arena}, "backend": args.backend, "robot_file": args.config}
    app = make_app(board, editor, hub, token=token, hosts=hosts, rerun=rerun)
    server = Server(app, hub, args.host, args.port)
    try:
        port = server.start()
    except OSError as exc:
        raise UsageError(
            f"cannot listen on {args.host}:{args.port} ({exc.strerror or exc}); is another"
            " dashboard running there? pick another --port (0: any free one)"
        ) from None
    if local:
        # Only these Host headers: a page elsewhere cannot reach us through a DNS trick.
        hosts.update(f"{h}:{port}" for h in ("127.0.0.1", "localhost", "[::1]"))
    print(dashboard_url(args.host, port, token), flush=True)
    if not local:
        print(
            "subsume: serving on a non-local address: anyone who can reach it and has the"
            " token can steer the robot and edit its file",
            file=sys.stderr,
            flush=True,
        )
    # Our own handlers, not the run loop's: a paused run holds its loop inside an
    # iteration, where a loop's handler would never run.
    stops = (signal.SIGHUP, signal.SIGINT, signal.SIGQUIT, signal.SIGTERM)
    previous = {sig: signal.getsignal(sig) for sig in stops}
    for sig in stops:
        signal.signal(sig, lambda signum, frame: board.halt(signal.Signals(signum).name.lower()))
    try:
        return _serve_runs(args, board, session_box)
    except KeyboardInterrupt:
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        server.stop()


def _serve_runs(args: argparse.Namespace, board: Any, session_box: list[Any]) -> int:
    """Run the robot, and again with each new seed the page asks for, until stopped."""
    from subsume.core.session import Session

    seed = args.seed
    options = {"arena": args.arena, "port": args.port_device, "baud": args.baud}
    while True:
        trace = None
        if args.trace is not None:
            from subsume.core.trace import TraceWriter

            trace = TraceWriter(args.trace)  # the latest run's: it replaces the one before
        session = Session(
            args.config,
            backend=args.backend,
            seed=seed,
            options=options,
            trace=trace,
            duration_s=args.duration,
            observers=[board],
            realtime=True,
            watch=True,
        )
        session_box[:] = [session]
        board.keep_alive = session.keep_alive  # a paused run is not a hung one
        board.stop_run = session.request_stop
        result = session.run_sync()
        if board.halted is not None:
            return 0
        again = board.take_restart()
        if result.stopped_by == "restart" and again is not None:
            seed = again
            continue
        if result.stopped_by in ("sighup", "sigint", "sigquit", "sigterm"):
            return 0
        if result.stopped_by == "error":
            print("subsume: the run failed (see the log above)", file=sys.stderr, flush=True)
        # The page stays up on the run as it ended, until a restart or Ctrl-C.
        while (again := board.wait_for_restart(1.0)) is None:
            if board.halted is not None:
                return 0
        seed = again


def add_parsers(sub: Any) -> None:
    from subsume.argtypes import number, run_duration

    p = sub.add_parser(
        "serve",
        help="run a robot and watch, steer and edit it in a browser (needs the 'serve' extra)",
    )
    p.add_argument("config", type=Path, metavar="ROBOT", help="robot file")
    p.add_argument("--arena", type=Path, help="arena file (sim and firmware backends)")
    p.add_argument("--backend", metavar="NAME", help="another backend than the robot file's")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--duration",
        type=run_duration,
        default=math.inf,
        metavar="SECONDS",
        help="seconds of the run's clock (default: until Ctrl-C)",
    )
    p.add_argument(
        "--speed",
        choices=("1x", "10x", "max"),
        default="1x",
        help="the simulator's pace to start with (the page can change it)",
    )
    p.add_argument("--paused", action="store_true", help="start paused (simulator)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1;"
        " any other needs the token the command prints)",
    )
    p.add_argument(
        "--port",
        type=number(int, ge=0, le=65535),
        default=DEFAULT_PORT,
        help=f"port to listen on (default {DEFAULT_PORT}; 0: any free one)",
    )
    p.add_argument(
        "--device", dest="port_device", metavar="PORT", help="serial port (serial backend)"
    )
    p.add_argument("--baud", type=int, help="serial baud rate (serial backend)")
    p.add_argument("--trace", type=Path, help="write the latest run's trace here")
    p.set_defaults(func=cmd_serve)
