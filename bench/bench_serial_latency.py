"""Serial backend latency over the emulated firmware at 50 Hz, and the wire budget.

Measures the host's processing time from a SENSORS frame's arrival (the bytes handed to
``data_received``) to the MOTOR frame written in response, over a few hundred frames:
decode, calibrate, publish, wake the behaviour, propose, arbitrate, motor control, encode,
``write``. For every SENSORS frame to have a *resulting* MOTOR frame, the control iteration here
runs right after the behaviour reacts to the light signal (the runtime's own control loop runs
on a fixed 20 Hz clock instead, unrelated to frame arrival).

The emulator runs in a child process (``subsume emulate``), so its thread does not compete
with the host for the interpreter lock, as firmware on a board would not.

    .venv/bin/python bench/bench_serial_latency.py [--frames 300] [--json]

It prints a report and ends with a one-line JSON summary.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from subsume.arbiter import PriorityArbiter
from subsume.backends.serial.backend import SerialBackend
from subsume.backends.serial.protocol import DEFAULT_BAUD, Motor, Sensors, encode_frame
from subsume.behaviour import Behaviour
from subsume.config.files import load_robot
from subsume.config.robot import RobotConfig, SerialBackendConfig
from subsume.motor import MotorControl
from subsume.registry import register
from subsume.runtime import make_bus
from subsume.stack import build_stack

REPO = Path(__file__).resolve().parent.parent
REPORT_PERIOD_MS = 20
GOAL_US = 1000.0
WARMUP = 25


@register("bench_react")
class React(Behaviour):
    """Steers towards the brighter side on every light reading, then runs one control step."""

    INPUTS = ("light",)
    #: Set by the benchmark: one control iteration, run right after each proposal.
    after_propose: Callable[[], None] | None = None

    async def run(self) -> None:
        light = self.inputs.light
        while True:
            value = await light.next()
            left = value[0] + value[1]
            right = value[2] + value[3]
            self.propose("arc_left" if left > right else "arc_right")
            if self.after_propose is not None:
                self.after_propose()


def bench_config() -> RobotConfig:
    data = load_robot(REPO / "robots" / "robot4.yaml").model_dump(mode="json")
    for sensor in data["sensors"].values():
        sensor["rate_hz"] = 1000.0 / REPORT_PERIOD_MS  # every SENSORS frame feeds every sensor
    data["behaviours"] = [
        {"name": "react", "type": "bench_react", "priority": 1, "inputs": {"light": "light"}}
    ]
    data["motor"]["duty"] = []  # robot4's duty rule names a behaviour this stack lacks
    data["backend"] = {"type": "serial", "report_period_ms": REPORT_PERIOD_MS}
    return RobotConfig.model_validate(data)


async def measure(port: str, frames: int) -> tuple[list[int], SerialBackend]:
    config = bench_config()
    assert isinstance(config.backend, SerialBackendConfig)
    backend = SerialBackend(config, port, settings=config.backend, instrument=True)
    bus = make_bus(config)
    backend.attach(bus)
    loop = asyncio.get_running_loop()
    bus.bind(loop)
    [react] = build_stack(config, bus, seed=0)
    assert isinstance(react, React)
    arbiter = PriorityArbiter([react])
    motor = MotorControl(config.motor)

    def control_step() -> None:
        state = motor.command(arbiter.winner(), loop.time())
        backend.set_motors(state.left, state.right)

    react.after_propose = control_step
    await backend.open()
    task = loop.create_task(react.run())
    try:
        while len(backend.latencies_ns) < frames + WARMUP:
            await asyncio.sleep(0.1)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await backend.close()
    return backend.latencies_ns[WARMUP : WARMUP + frames], backend


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, round(q / 100.0 * (len(ordered) - 1))))
    return ordered[index]


def wire_budget(baud: int, period_ms: int) -> dict[str, float]:
    sensors = len(encode_frame(Sensors(0, (1, 2, 3, 4), (5, 6), 7, 2), seq=1))
    motor = len(encode_frame(Motor(500, -250), seq=1))
    period_s = period_ms / 1000.0

    def wire_s(n: int) -> float:
        return n * 10 / baud  # 8N1: a start bit, 8 data bits, a stop bit per byte

    return {
        "sensors_bytes": sensors,
        "motor_bytes": motor,
        "sensors_wire_ms": wire_s(sensors) * 1e3,
        "motor_wire_ms": wire_s(motor) * 1e3,
        "device_to_host_utilisation": wire_s(sensors) / period_s,
        "host_to_device_utilisation": wire_s(motor) / period_s,
        "round_trip_wire_ms": wire_s(sensors + motor) * 1e3,
        "round_trip_fraction_of_period": wire_s(sensors + motor) / period_s,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--frames", type=int, default=300, help="SENSORS frames to measure")
    parser.add_argument("--json", action="store_true", help="print only the JSON summary")
    args = parser.parse_args()

    emulator = subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "emulate", "--config", "robots/robot4.yaml"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert emulator.stdout is not None
        line = emulator.stdout.readline()
        if not line.startswith("port: "):
            print(f"the emulator did not start: {line!r}", file=sys.stderr)
            return 1
        port = line.split(":", 1)[1].strip()
        latencies, backend = asyncio.run(measure(port, args.frames))
    finally:
        emulator.terminate()
        emulator.wait(10)

    us = [n / 1000.0 for n in latencies]
    wire = wire_budget(DEFAULT_BAUD, REPORT_PERIOD_MS)
    result: dict[str, Any] = {
        "frames": len(us),
        "report_period_ms": REPORT_PERIOD_MS,
        "baud": DEFAULT_BAUD,
        "p50_us": round(percentile(us, 50), 1),
        "p99_us": round(percentile(us, 99), 1),
        "max_us": round(max(us), 1),
        "mean_us": round(statistics.fmean(us), 1),
        "p99_over_goal": round(percentile(us, 99) / GOAL_US, 3),
        "link": backend.summary()["link"],
        **{k: round(v, 4) for k, v in wire.items()},
    }
    if args.json:
        print(json.dumps(result, sort_keys=True))
        return 0
    print(f"serial latency over the emulator, {result['frames']} SENSORS frames at 50 Hz:")
    print(
        f"  SENSORS arrival -> MOTOR write: p50 {result['p50_us']} us, p99 {result['p99_us']} us,"
        f" max {result['max_us']} us (mean {result['mean_us']} us)"
    )
    print(f"  p99 / 1 ms goal: {result['p99_over_goal']:.3f}")
    print(
        f"  wire at {DEFAULT_BAUD} baud: SENSORS {wire['sensors_bytes']} B ="
        f" {wire['sensors_wire_ms']:.2f} ms ({wire['device_to_host_utilisation']:.1%} of the"
        f" period, device to host), MOTOR {wire['motor_bytes']} B = {wire['motor_wire_ms']:.2f}"
        f" ms ({wire['host_to_device_utilisation']:.1%}, host to device)"
    )
    print(
        f"  SENSORS + MOTOR on the wire: {wire['round_trip_wire_ms']:.2f} ms ="
        f" {wire['round_trip_fraction_of_period']:.1%} of the {REPORT_PERIOD_MS} ms period"
    )
    link = result["link"]
    print(f"  link: frames_ok {link['frames_ok']}, stale_events {link['stale_events']}")
    print(json.dumps(result, sort_keys=True))  # the machine-readable line, as every bench ends
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
