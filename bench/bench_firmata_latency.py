"""Firmata backend over the StandardFirmata emulator: sensor-to-motor-write latency and the
analog sampling rate held.

robot4's stack is replaced by one behaviour that proposes one of two moves in turn on every
light reading, with the motor trigger ``on_change``, so that every sample the board sends has
a resulting motor write in the same instant. The figure is the host's time from the arrival of
the analog report that closes a sample (in the reader thread, as pyfirmata2 dispatches it) to
the motor write (PWM duty and direction outputs) that answers it: pyfirmata2's parse and
callback, the hand-over to the event loop, publishing, the behaviour, arbitration, motor
control and the writes. The run goes through :class:`subsume.Session` like any other.

The emulator runs in a child process (``subsume emulate ROBOT --firmata --baud B``), so its
thread does not compete with the host for the interpreter lock, and paces what it sends to the
baud rate (a pty alone moves bytes at once). The write's own time on the wire, host to board,
is computed from the bytes written and printed beside the measured figure.

    .venv/bin/python bench/bench_firmata_latency.py [--samples 500] [--baud 115200] [--json]

Goal (issue 27): p95 at most 10 ms at 115200 baud, 100 Hz analog sampling held. It prints a
report and ends with a one-line JSON summary.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

from subsume.backends.firmata.backend import FirmataBackend
from subsume.backends.firmata.config import FirmataBackendConfig
from subsume.core.behaviour import Behaviour
from subsume.core.files import load_robot
from subsume.core.registry import register
from subsume.core.session import Session
from subsume.schema.robot import RobotConfig

REPO = Path(__file__).resolve().parent.parent
ROBOT = REPO / "robots" / "robot4.yaml"
GOAL_P95_MS = 10.0
GOAL_RATE_HZ = 100.0
#: What robot4 gets by itself (its fastest rate is 20 Hz; the longest interval allowed).
SAMPLING_MS = 10
WARMUP = 50


@register("bench_firmata_react")
class React(Behaviour):
    """On every reading of its sensor, proposes the other of two moves."""

    INPUTS = ("sensor",)

    async def run(self) -> None:
        sensor = self.inputs.sensor
        moves = ("forward", "spin_left")
        n = 0
        while True:
            await sensor.next()
            n += 1
            self.propose(moves[n & 1])


def bench_config(rate_hz: float) -> RobotConfig:
    data = load_robot(ROBOT).model_dump(mode="json")
    for sensor in data["sensors"].values():
        sensor["rate_hz"] = rate_hz  # every sample publishes every sensor
    data["behaviours"] = [
        {
            "name": "react",
            "type": "bench_firmata_react",
            "priority": 1,
            "inputs": {"sensor": "light"},
        }
    ]
    data["motor"]["duty"] = []
    data["motor"]["trigger"] = "on_change"
    return RobotConfig.model_validate(data)


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, round(q / 100.0 * (len(ordered) - 1))))
    return ordered[index]


async def measure(port: str, baud: int, samples: int) -> FirmataBackend:
    config = bench_config(1000.0)  # above the sampling rate: every sample is due
    settings = FirmataBackendConfig(port=port, baud=baud, sampling_interval_ms=SAMPLING_MS)
    backend = FirmataBackend(config, port, baud=baud, settings=settings, instrument=True)
    session = Session(config, backend=backend, duration_s=None)
    run = asyncio.ensure_future(session.run())
    try:
        while len(backend.latencies_ns) < WARMUP + samples and not run.done():
            await asyncio.sleep(0.1)
    finally:
        session.request_stop()
        await run
    return backend


async def reference(count: int, period_s: float) -> list[float]:
    """The machine's own hand-over latency, ms: a thread wakes every ``period_s`` and hands a
    timestamp to the event loop, as the Firmata reader does, with nothing else to do; on a
    loaded machine its tail is the scheduler's, and the Firmata figures sit on top of it."""
    import threading
    import time

    loop = asyncio.get_running_loop()
    out: list[float] = []
    done = asyncio.Event()

    def arrived(t0: int) -> None:
        out.append((time.perf_counter_ns() - t0) / 1e6)
        if len(out) >= count:
            done.set()

    def tick() -> None:
        for _ in range(count):
            time.sleep(period_s)
            loop.call_soon_threadsafe(arrived, time.perf_counter_ns())

    threading.Thread(target=tick, daemon=True).start()
    await done.wait()
    return out


def motor_write_bytes() -> int:
    """Bytes of the largest answer to a change of move: per motor, a PWM message (3 bytes) and
    a digital message (3) for each port its direction pins are on (robot4: D7 on port 0, D8
    on port 1; D9 and D10 on port 1)."""
    return (3 + 3 * 2) + (3 + 3 * 1)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--samples", type=int, default=500, help="samples to measure")
    parser.add_argument("--baud", type=int, default=115200)
    parser.add_argument("--json", action="store_true", help="print only the JSON summary")
    args = parser.parse_args()

    command = [sys.executable, "-m", "subsume.cli", "emulate", str(ROBOT), "--firmata"]
    emulator = subprocess.Popen(
        [*command, "--baud", str(args.baud)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert emulator.stdout is not None
        line = emulator.stdout.readline()
        if not line.startswith("port: "):
            raise SystemExit(f"the emulator did not start: {line!r}")
        port = line.split(":", 1)[1].strip()
        backend = asyncio.run(measure(port, args.baud, args.samples))
        ref = asyncio.run(reference(args.samples, 0.010))
    finally:
        emulator.terminate()
        emulator.wait(10)
    ms = [n / 1e6 for n in backend.latencies_ns[WARMUP : WARMUP + args.samples]]
    if not ms:
        raise SystemExit("no latency measured: the board sent nothing the host acted on")
    wire_ms = motor_write_bytes() * 10 / args.baud * 1e3
    configured_hz = 1000.0 / backend.sampling_ms
    held_hz = backend.analog_rate_hz()
    p50, p95, p99 = (percentile(ms, q) for q in (50, 95, 99))
    ref50, ref95, ref99 = (percentile(ref, q) for q in (50, 95, 99))
    result: dict[str, Any] = {
        "robot": ROBOT.stem,
        "baud": args.baud,
        "sampling_interval_ms": backend.sampling_ms,
        "samples": len(ms),
        "p50_ms": round(p50, 3),
        "p95_ms": round(p95, 3),
        "p99_ms": round(p99, 3),
        "max_ms": round(max(ms), 3),
        "mean_ms": round(statistics.fmean(ms), 3),
        "motor_write_wire_ms": round(wire_ms, 3),
        "reference_p50_ms": round(ref50, 3),
        "reference_p95_ms": round(ref95, 3),
        "reference_p99_ms": round(ref99, 3),
        "p95_over_reference_p95": round(p95 / ref95, 3) if ref95 > 0 else None,
        "p95_with_wire_over_goal": round((p95 + wire_ms) / GOAL_P95_MS, 3),
        "analog_rate_configured_hz": round(configured_hz, 1),
        "analog_rate_held_hz": round(held_hz, 1),
        "analog_rate_held_over_configured": round(held_hz / configured_hz, 3),
        "link": backend.summary()["link"],
    }
    if not args.json:
        print(
            f"{result['robot']} over the StandardFirmata emulator at {args.baud} baud,"
            f" {len(ms)} samples every {backend.sampling_ms} ms: analog report -> motor write"
            f" p50 {p50:.3f} ms, p95 {p95:.3f} ms, p99 {p99:.3f} ms, max {max(ms):.3f} ms;"
            f" the write's own wire time {wire_ms:.3f} ms; (p95 + wire) / {GOAL_P95_MS:g} ms"
            f" goal: {result['p95_with_wire_over_goal']:.3f}"
        )
        print(
            f"reference (a thread handing a timestamp to the loop every 10 ms, same run):"
            f" p50 {ref50:.3f} ms, p95 {ref95:.3f} ms, p99 {ref99:.3f} ms;"
            f" firmata p95 / reference p95: {result['p95_over_reference_p95']}"
        )
        print(
            f"analog sampling held {held_hz:.1f} Hz of {configured_hz:.1f} Hz configured"
            f" ({result['analog_rate_held_over_configured']:.3f}); goal {GOAL_RATE_HZ:g} Hz"
        )
    print(json.dumps(result, sort_keys=True))  # the machine-readable line, as every bench ends
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
