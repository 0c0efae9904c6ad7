"""The dashboard's cost to the run: the simulator's real-time factor with 0, 1 and 30
viewers, the frame latency at the viewers, and the page's weight.

robot4 (``robots/robot4.yaml``, seed 1) runs ``--duration`` simulated seconds as fast as it
can (the page's "max" pace) in a :class:`~subsume.core.session.Session` watched by the
dashboard's :class:`~subsume.serve.board.Board`, served by its aiohttp server from its own
thread, exactly as ``subsume serve`` runs it. The viewers are websocket clients (aiohttp's)
in a child process, as browsers would be; each records how long after the run built a frame
it arrived. Rounds alternate 0, 1 and 30 viewers, ``--repeats`` times, every other repeat in
the reverse order (so that no count always runs first or last); the real-time factor of each
count is the best of its rounds (on a shared machine the other rounds measure the
neighbours), the median is printed too, and a run without the dashboard (``plain``) is the
reference of the same rounds. As the wall clock of a shared machine measures its load more
than the run, each round also gives its real-time factor per CPU second of the process
that runs the robot and serves the page (every thread of it: the server's too; not the
viewers', who stand for browsers on other machines), medians (``rtf_cpu_30_over_0``). Within
each round the server thread's own CPU time is taken too: its share of the process's
(``serve_cpu_share_0`` and ``_30``, medians) is what the viewers cost, measured in the same
round, so it does not move with the machine's load from one round to the next as the ratio of
two rounds does.

Last, the viewers' cost measured inside one run: 30 viewers stay connected while the hub's
set of viewers is swapped for an empty one and back every 2000 control iterations (100
simulated seconds), and the process's CPU time is added up for each state; the run is made
twice, its turns the other way round the second time, so that the same simulated seconds
are measured both ways (``rtf_cpu_30_over_0_interleaved``). The turns are a fifth of a
second of wall time apart, so the machine's load falls on both states alike, and the goal
is judged on it: on a shared machine the CPU time per simulated second moves by a tenth and
more from one round to the next, so the ratio of two rounds' medians moves by several
hundredths from one run of the bench to the next, where the viewers cost a few hundredths.

A round is 300 simulated seconds: as fast as it can go a robot4 run takes about 0.1 s of
CPU time for 60 simulated seconds, and a round that short, of half a dozen frames, measured
the machine's swings more than the viewers.

Goals: at most 10% slower with 30 viewers than with none
(``rtf_cpu_30_over_0_interleaved >= 0.90``, printed as ``slowdown_30``); frame latency p95 at
the viewers at most 100 ms, measured both in the fast runs and in a run at real-time pace
(``--realtime-s`` seconds), where a class watches; every viewer gets at least 10 frames a
second.

    python bench/bench_serve_viewers.py [--duration S] [--repeats R] [--realtime-s S]
        [--interleaved-s S]
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import gzip
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
ROBOT_FILE = REPO / "robots" / "robot4.yaml"
GOAL_SLOWDOWN = 0.10
GOAL_P95_S = 0.100
GOAL_FRAMES_PER_S = 10.0


# -- the viewers' process --------------------------------------------------------------------


async def _viewer(url: str, lags: list[float], counts: list[int], i: int) -> None:
    import aiohttp

    async with aiohttp.ClientSession() as http, http.ws_connect(url, max_msg_size=0) as ws:
        async for msg in ws:
            if msg.type != aiohttp.WSMsgType.TEXT:
                break
            arrived = time.time()
            # Only the stamp: the viewers stand in for browsers on other machines, so their
            # parsing of the whole frame is not charged to the machine that runs the robot.
            data = msg.data
            at = data.find('"wall":')
            if data.startswith('{"type":"frame"') and at >= 0:
                end = data.find(",", at)
                lags.append(arrived - float(data[at + 7 : end]))
                counts[i] += 1


async def _viewers(url: str, n: int) -> None:
    lags: list[float] = []
    counts = [0] * n
    tasks = [asyncio.create_task(_viewer(url, lags, counts, i)) for i in range(n)]
    print("connected", flush=True)
    # Until the parent closes our stdin (the run is over).
    await asyncio.get_running_loop().run_in_executor(None, sys.stdin.read)
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)
    print(json.dumps({"lags": lags, "counts": counts}), flush=True)


def viewers_main(url: str, n: int) -> None:
    asyncio.run(_viewers(url, n))


# -- the run -------------------------------------------------------------------------------------


def _wait(cond: Any, what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise SystemExit(f"bench_serve_viewers: {what} did not happen in {timeout:g} s")
        time.sleep(0.01)


def one_run(viewers: int | None, duration_s: float, pace: str) -> dict[str, Any]:
    """One run of robot4; ``viewers`` None: no dashboard at all (the reference)."""
    from subsume.core.session import Session

    if viewers is None:
        session = Session(ROBOT_FILE, seed=1, duration_s=duration_s)
        gc.collect()
        t0, c0 = time.perf_counter(), time.process_time()
        result = session.run_sync()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return {"rtf": result.sim_time_s / wall, "rtf_cpu": result.sim_time_s / cpu, "wall_s": wall}
    from subsume.serve.app import Hub, Server, make_app
    from subsume.serve.board import Board
    from subsume.serve.editor import Editor

    hub = Hub()
    board = Board(hub.offer_threadsafe)
    board.control("pace", pace)
    app = make_app(board, Editor([str(ROBOT_FILE)]), hub)
    server = Server(app, hub, "127.0.0.1", 0)
    port = server.start()
    child = None
    try:
        if viewers:
            child = subprocess.Popen(
                [
                    sys.executable,
                    __file__,
                    "--viewers-child",
                    f"ws://127.0.0.1:{port}/ws",
                    str(viewers),
                ],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
                env={**os.environ, "PYTHONPATH": str(REPO)},
            )
            assert child.stdout is not None
            child.stdout.readline()
            _wait(lambda: len(hub.viewers) == viewers, f"{viewers} viewers connecting")
        session = Session(
            ROBOT_FILE, seed=1, duration_s=duration_s, observers=[board], realtime=True
        )
        board.keep_alive = lambda: None
        gc.collect()  # what earlier rounds left is not collected in this one
        t0, c0, s0 = time.perf_counter(), time.process_time(), server.cpu_s()
        result = session.run_sync()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        out: dict[str, Any] = {
            "rtf": result.sim_time_s / wall,
            "rtf_cpu": result.sim_time_s / cpu,
            "wall_s": wall,
            "serve_cpu_share": (server.cpu_s() - s0) / cpu,
            "frames": hub.frames,
        }
        if child is not None:
            assert child.stdin is not None and child.stdout is not None
            child.stdin.close()
            got = json.loads(child.stdout.readline())
            child.wait(timeout=60)
            out["lags"] = got["lags"]
            out["frames_per_s"] = [c / wall for c in got["counts"]]
        out["bad_messages"] = hub.bad_messages
        out["dropped"] = hub.dropped
        return out
    finally:
        if child is not None and child.poll() is None:
            child.kill()
            child.wait()
        server.stop()


class _Halves:
    """An observer that turns the 30 viewers off and on every ``every`` control iterations
    (the hub's set of viewers swapped for an empty one: the hub with no viewer) and adds up
    the process's CPU seconds and the simulated seconds in each state (an observer by its
    hooks' names, as the session takes one)."""

    def __init__(self, hub: Any, every: int, first_on: bool) -> None:
        self.hub, self.every, self.on = hub, every, first_on
        self.viewers = hub.viewers
        self.cpu = {True: 0.0, False: 0.0}
        self.sim = {True: 0.0, False: 0.0}
        self._n, self._cpu0, self._sim0 = 0, 0.0, 0.0

    def _switch(self, now: float, flip: bool) -> None:
        cpu = time.process_time()
        self.cpu[self.on] += cpu - self._cpu0
        self.sim[self.on] += now - self._sim0
        self._cpu0, self._sim0 = cpu, now
        if flip:
            self.on = not self.on
            self.hub.viewers = self.viewers if self.on else set()

    def start(self, run: Any) -> None:
        self.hub.viewers = self.viewers if self.on else set()
        self._cpu0, self._sim0 = time.process_time(), 0.0

    def iteration(self, now: float, state: Any) -> None:
        self._n += 1
        if self._n % self.every == 0:
            self._switch(now, flip=True)

    def end(self, result: Any) -> None:
        self._switch(result.sim_time_s, flip=False)
        self.hub.viewers = self.viewers


def interleaved(duration_s: float, every: int) -> dict[str, float]:
    """30 viewers on and off by turns in one run, then the run again with the turns the other
    way round (the same seed: the same simulated seconds are measured both ways)."""
    from subsume.core.session import Session
    from subsume.serve.app import Hub, Server, make_app
    from subsume.serve.board import Board
    from subsume.serve.editor import Editor

    cpu = {True: 0.0, False: 0.0}
    sim = {True: 0.0, False: 0.0}
    for first_on in (True, False):
        hub = Hub()
        board = Board(hub.offer_threadsafe)
        board.control("pace", "max")
        server = Server(make_app(board, Editor([str(ROBOT_FILE)]), hub), hub, "127.0.0.1", 0)
        port = server.start()
        child = subprocess.Popen(
            [sys.executable, __file__, "--viewers-child", f"ws://127.0.0.1:{port}/ws", "30"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONPATH": str(REPO)},
        )
        try:
            assert child.stdout is not None and child.stdin is not None
            child.stdout.readline()
            _wait(lambda hub=hub: len(hub.viewers) == 30, "30 viewers connecting")
            halves = _Halves(hub, every, first_on)
            session = Session(
                ROBOT_FILE,
                seed=1,
                duration_s=duration_s,
                observers=[board, halves],
                realtime=True,
            )
            gc.collect()
            session.run_sync()
            for on in (True, False):
                cpu[on] += halves.cpu[on]
                sim[on] += halves.sim[on]
            child.stdin.close()
            child.stdout.readline()
            child.wait(timeout=60)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
            server.stop()
    return {"rtf_cpu_on": sim[True] / cpu[True], "rtf_cpu_off": sim[False] / cpu[False]}


def p95(values: list[float]) -> float:
    values = sorted(values)
    return values[int(0.95 * (len(values) - 1))] if values else float("nan")


def page_weight() -> dict[str, int]:
    from subsume.serve.app import ASSETS, page_bytes

    raw = b"".join(page_bytes(name) for name, _ in ASSETS.values())
    return {"page_bytes": len(raw), "page_gzip_bytes": len(gzip.compress(raw, 9))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=300.0, help="simulated seconds a run")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--realtime-s", type=float, default=5.0, help="the real-time run's length")
    parser.add_argument(
        "--interleaved-s",
        type=float,
        default=3000.0,
        help="simulated seconds of each run with the viewers on and off by turns",
    )
    parser.add_argument("--viewers-child", nargs=2, metavar=("URL", "N"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.viewers_child:
        viewers_main(args.viewers_child[0], int(args.viewers_child[1]))
        return
    counts: list[int | None] = [None, 0, 1, 30]
    rtf: dict[str, list[float]] = {str(c) if c is not None else "plain": [] for c in counts}
    rtf_cpu: dict[str, list[float]] = {k: [] for k in rtf}
    share: dict[str, list[float]] = {"0": [], "30": []}
    lags_fast: list[float] = []
    one_run(0, 5.0, "max")  # warm up: imports, the arena built once
    for repeat in range(args.repeats):
        for c in counts if repeat % 2 == 0 else counts[::-1]:
            r = one_run(c, args.duration, "max")
            key = str(c) if c is not None else "plain"
            rtf[key].append(r["rtf"])
            rtf_cpu[key].append(r["rtf_cpu"])
            if key in share:
                share[key].append(r["serve_cpu_share"])
            if c == 30:
                lags_fast += r["lags"]
            served = (
                f", server thread {100 * r['serve_cpu_share']:.1f}% of it, {r['frames']} frames"
                if c is not None
                else ""
            )
            print(
                f"viewers {c}: real-time factor {r['rtf']:.1f}"
                f" (per CPU second {r['rtf_cpu']:.1f}{served})",
                file=sys.stderr,
                flush=True,
            )
    halves = interleaved(args.interleaved_s, every=2000)
    print(
        f"30 viewers on and off by turns: per CPU second {halves['rtf_cpu_on']:.1f} on,"
        f" {halves['rtf_cpu_off']:.1f} off",
        file=sys.stderr,
        flush=True,
    )
    live = one_run(30, args.realtime_s, "1x")
    best = {k: max(v) for k, v in rtf.items()}
    med = {k: statistics.median(v) for k, v in rtf.items()}
    cpu = {k: statistics.median(v) for k, v in rtf_cpu.items()}
    slowdown = 1.0 - halves["rtf_cpu_on"] / halves["rtf_cpu_off"]
    figures = {
        "bench": "serve_viewers",
        "duration_s": args.duration,
        "repeats": args.repeats,
        "rtf_plain": round(best["plain"], 1),
        "rtf_0": round(best["0"], 1),
        "rtf_1": round(best["1"], 1),
        "rtf_30": round(best["30"], 1),
        "rtf_0_over_plain": round(best["0"] / best["plain"], 3),
        "rtf_1_over_0": round(best["1"] / best["0"], 3),
        "rtf_30_over_0": round(best["30"] / best["0"], 3),
        "rtf_30_over_0_median": round(med["30"] / med["0"], 3),
        "rtf_cpu_plain": round(cpu["plain"], 1),
        "rtf_cpu_0": round(cpu["0"], 1),
        "rtf_cpu_1": round(cpu["1"], 1),
        "rtf_cpu_30": round(cpu["30"], 1),
        "rtf_cpu_30_over_0": round(cpu["30"] / cpu["0"], 3),
        "rtf_cpu_30_over_0_interleaved": round(halves["rtf_cpu_on"] / halves["rtf_cpu_off"], 3),
        "rtf_cpu_0_over_plain": round(cpu["0"] / cpu["plain"], 3),
        "serve_cpu_share_0": round(statistics.median(share["0"]), 4),
        "serve_cpu_share_30": round(statistics.median(share["30"]), 4),
        "slowdown_30": round(slowdown, 3),
        "goal_slowdown_30": GOAL_SLOWDOWN,
        "latency_p95_ms_fast": round(p95(lags_fast) * 1000, 1),
        "latency_p50_ms_fast": round(statistics.median(lags_fast) * 1000, 1),
        "latency_p95_ms_realtime": round(p95(live["lags"]) * 1000, 1),
        "latency_p50_ms_realtime": round(statistics.median(live["lags"]) * 1000, 1),
        "goal_latency_p95_ms": GOAL_P95_S * 1000,
        "frames_per_s_min_realtime": round(min(live["frames_per_s"]), 1),
        "goal_frames_per_s": GOAL_FRAMES_PER_S,
        "dropped_viewers": live["dropped"],
        **page_weight(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
    }
    figures["goals_met"] = bool(
        slowdown <= GOAL_SLOWDOWN
        and figures["latency_p95_ms_realtime"] <= GOAL_P95_S * 1000
        and figures["frames_per_s_min_realtime"] >= GOAL_FRAMES_PER_S
    )
    print(json.dumps(figures, sort_keys=True))


if __name__ == "__main__":
    main()
