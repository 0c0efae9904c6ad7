"""Takeover latency on the emulated serial link: ``motor.trigger`` periodic against on_change.

Runs a real :class:`~subsume.core.session.Session` on the serial backend against the emulated
firmware (50 Hz SENSORS, 20 Hz control). Two layers: ``cruise`` always drives forward;
``flip``, above it, reads the light signal and takes over on every sixth SENSORS frame,
releasing three frames later. For each takeover it measures the host time from the arrival
of the SENSORS frame that made ``flip`` propose (the bytes handed to ``data_received``) to
the write of the first MOTOR frame carrying ``flip``'s command.

With ``periodic`` the command waits for the next 50 ms control tick; with ``on_change`` the
change of proposal runs an iteration at once. The goal is p99 <= 5 ms with ``on_change``.

    .venv/bin/python bench/bench_takeover_latency.py [--seconds 12] [--json]

It prints a report and ends with a one-line JSON summary.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, ClassVar

from subsume.backends.serial.backend import SerialBackend
from subsume.core.behaviour import Behaviour
from subsume.core.files import load_robot
from subsume.core.registry import register
from subsume.core.session import Session
from subsume.schema.robot import RobotConfig, SerialBackendConfig

REPO = Path(__file__).resolve().parent.parent
REPORT_PERIOD_MS = 20
GOAL_MS = 5.0
#: A takeover on every FLIP_EVERY-th SENSORS frame; the release half-way to the next one.
FLIP_EVERY = 6
TAKEOVER_MOVE = "spin_left"


class Probe:
    """What the benchmark watches: the pending takeover's frame arrival, and the results."""

    backend: SerialBackend | None = None
    pending_ns = 0
    latencies_ns: ClassVar[list[int]] = []


@register("bench_cruise")
class Cruise(Behaviour):
    """Always drives forward: the layer that ``flip`` takes over from."""

    async def run(self) -> None:
        self.propose("forward")
        await asyncio.Event().wait()


@register("bench_flip")
class Flip(Behaviour):
    """Takes over on every sixth light reading, releases three readings later."""

    INPUTS = ("light",)

    async def run(self) -> None:
        light = self.inputs.light
        n = 0
        while True:
            await light.next()
            n += 1
            if n % FLIP_EVERY == 0:
                assert Probe.backend is not None
                Probe.pending_ns = Probe.backend.last_arrival_ns
                self.propose(TAKEOVER_MOVE)
            elif n % FLIP_EVERY == FLIP_EVERY // 2:
                self.release()


def bench_config(trigger: str) -> RobotConfig:
    data = load_robot(REPO / "robots" / "robot4.yaml").model_dump(mode="json")
    for sensor in data["sensors"].values():
        sensor["rate_hz"] = 1000.0 / REPORT_PERIOD_MS  # every SENSORS frame feeds every sensor
    data["behaviours"] = [
        {"name": "cruise", "type": "bench_cruise", "priority": 1},
        {"name": "flip", "type": "bench_flip", "priority": 2, "inputs": {"light": "light"}},
    ]
    data["motor"]["duty"] = []
    data["motor"]["trigger"] = trigger
    data["backend"] = {"type": "serial", "report_period_ms": REPORT_PERIOD_MS}
    return RobotConfig.model_validate(data)


def measure(port: str, trigger: str, seconds: float) -> tuple[list[int], dict[str, Any]]:
    config = bench_config(trigger)
    assert isinstance(config.backend, SerialBackendConfig)
    backend = SerialBackend(config, port, settings=config.backend, instrument=True)
    powers = config.motor.moves[TAKEOVER_MOVE]
    write = backend.set_motors

    def set_motors(left: float, right: float) -> None:
        write(left, right)
        if Probe.pending_ns and (left, right) == powers:
            Probe.latencies_ns.append(time.perf_counter_ns() - Probe.pending_ns)
            Probe.pending_ns = 0

    backend.set_motors = set_motors  # type: ignore[method-assign]
    Probe.backend, Probe.pending_ns = backend, 0
    Probe.latencies_ns.clear()
    result = asyncio.run(Session(config, backend=backend, duration_s=seconds).run())
    return list(Probe.latencies_ns), result.to_json().get("link", {})


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, round(q / 100.0 * (len(ordered) - 1))))
    return ordered[index]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--seconds", type=float, default=12.0, help="run length per trigger")
    parser.add_argument("--json", action="store_true", help="print only the JSON summary")
    args = parser.parse_args()

    # The device must report every sensor at the rate the host reads it (50 Hz), or the host
    # refuses it: the emulator runs the same sensors, written out (JSON is YAML).
    device = bench_config("periodic").model_dump(mode="json")
    device["behaviours"] = [{"name": "walk", "type": "random_walk", "priority": 1}]
    device_dir = tempfile.TemporaryDirectory()
    device_file = Path(device_dir.name) / "robot4.yaml"
    device_file.write_text(json.dumps(device))
    emulator = subprocess.Popen(
        [
            *(sys.executable, "-m", "subsume.cli", "emulate", "--config", str(device_file)),
            *("--arena", str(REPO / "sims" / "arena.yaml")),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    ms: dict[str, list[float]] = {}
    links: dict[str, dict[str, Any]] = {}
    try:
        assert emulator.stdout is not None
        line = emulator.stdout.readline()
        if not line.startswith("port: "):
            print(f"the emulator did not start: {line!r}", file=sys.stderr)
            return 1
        port = line.split(":", 1)[1].strip()
        for trigger in ("periodic", "on_change"):
            latencies, link = measure(port, trigger, args.seconds)
            ms[trigger] = [n / 1e6 for n in latencies]
            links[trigger] = link
    finally:
        emulator.terminate()
        emulator.wait(10)
        device_dir.cleanup()

    result: dict[str, Any] = {"report_period_ms": REPORT_PERIOD_MS, "goal_p99_ms": GOAL_MS}
    for trigger, values in ms.items():
        if not values:
            print(f"no takeovers measured with trigger {trigger}", file=sys.stderr)
            return 1
        result[trigger] = {
            "takeovers": len(values),
            "p50_ms": round(percentile(values, 50), 3),
            "p99_ms": round(percentile(values, 99), 3),
            "max_ms": round(max(values), 3),
            "link_frames_ok": links[trigger].get("frames_ok"),
        }
    on_change, periodic = result["on_change"], result["periodic"]
    result["on_change_p99_over_goal"] = round(on_change["p99_ms"] / GOAL_MS, 3)
    result["periodic_p50_over_on_change_p50"] = round(
        periodic["p50_ms"] / max(on_change["p50_ms"], 1e-6), 1
    )
    if not args.json:
        print("takeover latency over the emulator, SENSORS arrival -> MOTOR write carrying it:")
        for trigger in ("periodic", "on_change"):
            r = result[trigger]
            print(
                f"  {trigger:<9}  {r['takeovers']} takeovers: p50 {r['p50_ms']} ms,"
                f" p99 {r['p99_ms']} ms, max {r['max_ms']} ms"
            )
        print(f"  on_change p99 / {GOAL_MS:g} ms goal: {result['on_change_p99_over_goal']:.3f}")
        print(f"  periodic p50 / on_change p50: {result['periodic_p50_over_on_change_p50']:g}")
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
