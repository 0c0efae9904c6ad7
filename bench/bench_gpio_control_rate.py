"""The control rate a robot holds on a Raspberry Pi's pins through gpiozero, against the
configured rate, measured on gpiozero's mock pins with the simulator behind them.

Each run is paced to the wall clock (``--realtime``, as on a Pi): the loop must do every
control iteration, every gpiozero read (bit-banged SPI to the mock MCP3008, encoder edges,
HC-SR04 echoes) and every physics step in time. It counts the iterations done per wall
second against the configured rate, the late iterations the runtime reported, and the
spread of the wall time between iterations. The same robot on the plain simulator, paced
the same way in the same run, is the reference; an unpaced run of each gives the headroom
(simulated seconds per wall second).

    .venv/bin/python bench/bench_gpio_control_rate.py [--seconds 8] [--rates 20 50 100]

It prints a report and ends with a one-line JSON summary.
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from subsume.core.files import load_robot
from subsume.core.session import Session, build_backend

REPO = Path(__file__).resolve().parent.parent
ROBOT4 = REPO / "robots" / "robot4.yaml"


class Intervals:
    """The wall time between control iterations."""

    def __init__(self) -> None:
        self.stamps: list[float] = []

    def iteration(self, now: float, state: Any) -> None:
        self.stamps.append(time.perf_counter())

    def gaps_ms(self) -> list[float]:
        s = self.stamps
        return [(b - a) * 1e3 for a, b in itertools.pairwise(s)]


def robot_at(rate_hz: float, folder: Path) -> Path:
    text = ROBOT4.read_text().replace("../sims/", f"{REPO}/sims/")
    text = text.replace("motor:\n  rate_hz: 20\n", f"motor:\n  rate_hz: {rate_hz:g}\n", 1)
    path = folder / f"robot4_{rate_hz:g}hz.yaml"
    path.write_text(text)
    return path


def run(path: Path, pins: bool, seconds: float, realtime: bool) -> dict[str, Any]:
    robot = load_robot(path)
    backend = (
        build_backend(robot, backend="gpio", seed=3, robot_file=path, options={"mock_pins": True})
        if pins
        else build_backend(robot, seed=3, robot_file=path)
    )
    watch = Intervals()
    session = Session(
        robot,
        backend=backend,
        robot_file=path,
        seed=3,
        duration_s=seconds,
        observers=[watch],
        realtime=realtime,
    )
    t0 = time.perf_counter()
    result = session.run_sync()
    wall = time.perf_counter() - t0
    gaps = sorted(watch.gaps_ms())

    def q(p: float) -> float:
        return round(gaps[min(len(gaps) - 1, int(p * len(gaps)))], 2) if gaps else 0.0

    return {
        "iterations": result.iterations,
        "wall_s": round(wall, 3),
        "held_hz": round(result.iterations / wall, 2),
        "late": result.event_counts.get("late_iteration", 0),
        "gap_p50_ms": q(0.50),
        "gap_p95_ms": q(0.95),
        "gap_p99_ms": q(0.99),
        "gap_mean_ms": round(statistics.fmean(gaps), 3) if gaps else 0.0,
        "sim_per_wall": round(result.sim_time_s / wall, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="wall seconds per paced run")
    parser.add_argument("--rates", type=float, nargs="+", default=[20.0, 50.0, 100.0])
    args = parser.parse_args()
    out: dict[str, Any] = {"bench": "gpio_control_rate", "seconds": args.seconds, "rates": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for rate in args.rates:
            path = robot_at(rate, Path(tmp))
            pins = run(path, True, args.seconds, realtime=True)
            sim = run(path, False, args.seconds, realtime=True)
            entry = {
                "configured_hz": rate,
                "gpio_mock_pins": pins,
                "sim": sim,
                "held_ratio": round(pins["held_hz"] / rate, 4),
                "held_ratio_sim": round(sim["held_hz"] / rate, 4),
            }
            out["rates"][f"{rate:g}"] = entry
            print(
                f"{rate:g} Hz configured: gpio mock pins held {pins['held_hz']} Hz"
                f" ({entry['held_ratio']:.4f} of it; {pins['late']} late; gaps p50/p95/p99"
                f" {pins['gap_p50_ms']}/{pins['gap_p95_ms']}/{pins['gap_p99_ms']} ms);"
                f" sim {sim['held_hz']} Hz ({entry['held_ratio_sim']:.4f}; {sim['late']} late)"
            )
        path = robot_at(20.0, Path(tmp))
        fast_pins = run(path, True, 60.0, realtime=False)
        fast_sim = run(path, False, 60.0, realtime=False)
    out["headroom"] = {
        "gpio_mock_pins_sim_per_wall": fast_pins["sim_per_wall"],
        "sim_sim_per_wall": fast_sim["sim_per_wall"],
        "ratio": round(fast_pins["sim_per_wall"] / fast_sim["sim_per_wall"], 4),
    }
    print(
        f"unpaced, 60 s of robot4 at 20 Hz: gpio mock pins {fast_pins['sim_per_wall']}x real"
        f" time, sim {fast_sim['sim_per_wall']}x (ratio {out['headroom']['ratio']})"
    )
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
