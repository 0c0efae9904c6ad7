"""Serial backend latency over the emulated firmware at 50 Hz (protocol v2), and wire use.

Measures the host's processing time from a SENSORS frame's arrival (the bytes handed to
``data_received``) to the MOTOR frame written in response, over a few hundred frames:
decode, unpack by the manifest, convert and publish every sensor, wake the behaviour, propose,
arbitrate, motor control, encode, ``write``. For every SENSORS frame to have a *resulting*
MOTOR frame, the control iteration here runs right after the behaviour reacts to the robot's
first sensor (the runtime's own control loop runs on a fixed clock instead, unrelated to frame
arrival).

It measures robot4 and the robot file with the most sensor channels under ``robots/`` (the
line follower), and prints every robot file's wire use per report period.

The emulator runs in a child process (``subsume emulate``), so its thread does not compete
with the host for the interpreter lock, as firmware on a board would not.

    .venv/bin/python bench/bench_serial_latency.py [--frames 300] [--robot FILE ...] [--json]

It prints a report and ends with a one-line JSON summary.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from subsume.backends.serial.backend import SerialBackend
from subsume.backends.serial.emulator import emulator_arena
from subsume.backends.serial.manifest import manifest_for
from subsume.backends.serial.protocol import DEFAULT_BAUD, Motor, Sensors, encode_frame
from subsume.core.arbiter import PriorityArbiter
from subsume.core.behaviour import Behaviour
from subsume.core.files import load_robot
from subsume.core.motor import MotorControl
from subsume.core.registry import register
from subsume.core.runtime import make_bus
from subsume.core.stack import build_stack
from subsume.schema.robot import RobotConfig, SerialBackendConfig

REPO = Path(__file__).resolve().parent.parent
REPORT_PERIOD_MS = 20
GOAL_US = 1000.0
WARMUP = 25


@register("bench_react")
class React(Behaviour):
    """On every reading of its sensor, proposes one of two moves in turn, then runs one
    control step."""

    INPUTS = ("sensor",)
    #: Set by the benchmark: the two moves to alternate, and one control iteration.
    moves: tuple[str, str] = ("forward", "forward")
    after_propose: Callable[[], None] | None = None

    async def run(self) -> None:
        sensor = self.inputs.sensor
        n = 0
        while True:
            await sensor.next()
            n += 1
            self.propose(self.moves[n & 1])
            if self.after_propose is not None:
                self.after_propose()


def bench_config(robot_file: Path) -> RobotConfig:
    data = load_robot(robot_file).model_dump(mode="json")
    for sensor in data["sensors"].values():
        sensor["rate_hz"] = 1000.0 / REPORT_PERIOD_MS  # every SENSORS frame feeds every sensor
    first = next(iter(data["sensors"]))
    data["behaviours"] = [
        {"name": "react", "type": "bench_react", "priority": 1, "inputs": {"sensor": first}}
    ]
    data["motor"]["duty"] = []  # a duty rule would name a behaviour this stack lacks
    data["backend"] = {"type": "serial", "report_period_ms": REPORT_PERIOD_MS}
    return RobotConfig.model_validate(data)


def channels(robot_file: Path) -> int:
    """Sensor values one SENSORS frame carries for this robot."""
    return sum(ch.count for ch in manifest_for(load_robot(robot_file)).sensors)


async def measure(robot_file: Path, port: str, frames: int) -> tuple[list[int], SerialBackend]:
    config = bench_config(robot_file)
    assert isinstance(config.backend, SerialBackendConfig)
    backend = SerialBackend(config, port, settings=config.backend, instrument=True)
    bus = make_bus(config)
    backend.attach(bus)
    loop = asyncio.get_running_loop()
    bus.bind(loop)
    [react] = build_stack(config, bus, seed=0)
    assert isinstance(react, React)
    moves = list(config.motor.moves)
    react.moves = (moves[0], moves[-1])
    arbiter = PriorityArbiter([react])
    motor = MotorControl(config.motor)

    def control_step() -> None:
        now = loop.time()
        state = motor.command(arbiter.pick(now), now)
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


def wire_budget(robot_file: Path, baud: int, period_ms: int) -> dict[str, float]:
    """Bytes per period for a robot file.

    Worst case: every byte of the readings non-zero costs nothing extra under COBS below 254
    bytes, so any values give the same length; these use 0xFF throughout.
    """
    size = manifest_for(load_robot(robot_file)).readings_size
    sensors = len(encode_frame(Sensors(0xFFFFFFFF, 2, b"\xff" * size), seq=1))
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


def run_one(robot_file: Path, frames: int) -> dict[str, Any]:
    # The device must be the robot the host runs (every sensor at 50 Hz), or the host refuses
    # it: the emulator gets the same config, written out (JSON is YAML), in the file's arena.
    robot = load_robot(robot_file)
    arena = emulator_arena(robot, robot_file, None)
    with tempfile.TemporaryDirectory() as tmp:
        device_file = Path(tmp) / robot_file.name
        device = bench_config(robot_file).model_dump(mode="json")
        # The device has no behaviours; the file still needs one the emulator can load.
        device["behaviours"] = [{"name": "walk", "type": "random_walk", "priority": 1}]
        device_file.write_text(json.dumps(device))
        return _run_against(robot_file, device_file, arena, frames)


def _run_against(robot_file: Path, device_file: Path, arena: Path, frames: int) -> dict[str, Any]:
    command = [sys.executable, "-m", "subsume.cli", "emulate", "--config", str(device_file)]
    emulator = subprocess.Popen(
        [*command, "--arena", str(arena)],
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
        latencies, backend = asyncio.run(measure(robot_file, port, frames))
    finally:
        emulator.terminate()
        emulator.wait(10)
    us = [n / 1000.0 for n in latencies]
    return {
        "robot": robot_file.stem,
        "channels": channels(robot_file),
        "frames": len(us),
        "p50_us": round(percentile(us, 50), 1),
        "p99_us": round(percentile(us, 99), 1),
        "max_us": round(max(us), 1),
        "mean_us": round(statistics.fmean(us), 1),
        "p99_over_goal": round(percentile(us, 99) / GOAL_US, 3),
        "link": backend.summary()["link"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--frames", type=int, default=300, help="SENSORS frames to measure")
    parser.add_argument(
        "--robot",
        type=Path,
        action="append",
        help="robot file to measure (repeatable; default: robot4 and the one with most channels)",
    )
    parser.add_argument("--json", action="store_true", help="print only the JSON summary")
    args = parser.parse_args()

    every = sorted((REPO / "robots").glob("*.yaml"))
    robots: list[Path] = args.robot or []
    if not robots:
        widest = max(every, key=channels)
        robots = [REPO / "robots" / "robot4.yaml", widest]
        robots = list(dict.fromkeys(robots))
    runs = [run_one(robot.resolve(), args.frames) for robot in robots]
    wire = {robot.stem: wire_budget(robot, DEFAULT_BAUD, REPORT_PERIOD_MS) for robot in every}
    result: dict[str, Any] = {
        "report_period_ms": REPORT_PERIOD_MS,
        "baud": DEFAULT_BAUD,
        "latency": runs,
        "wire": {name: {k: round(v, 4) for k, v in w.items()} for name, w in wire.items()},
    }
    if args.json:
        print(json.dumps(result, sort_keys=True))
        return 0
    for run in runs:
        print(
            f"{run['robot']} ({run['channels']} channels), {run['frames']} SENSORS frames at"
            f" 50 Hz over the emulator: SENSORS arrival -> MOTOR write p50 {run['p50_us']} us,"
            f" p99 {run['p99_us']} us, max {run['max_us']} us (mean {run['mean_us']} us);"
            f" p99 / 1 ms goal: {run['p99_over_goal']:.3f}; frames_ok"
            f" {run['link']['frames_ok']}, layout_errors {run['link']['layout_errors']}"
        )
    print(f"wire per {REPORT_PERIOD_MS} ms period at {DEFAULT_BAUD} baud:")
    for name, w in wire.items():
        print(
            f"  {name}: SENSORS {w['sensors_bytes']:.0f} B = {w['sensors_wire_ms']:.2f} ms"
            f" ({w['device_to_host_utilisation']:.1%} device to host), MOTOR"
            f" {w['motor_bytes']:.0f} B ({w['host_to_device_utilisation']:.1%} host to device);"
            f" together {w['round_trip_fraction_of_period']:.1%} of the period"
        )
    print(json.dumps(result, sort_keys=True))  # the machine-readable line, as every bench ends
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
