"""Firmware-in-the-loop speed: robot4 through its own firmware on simavr, against the simulator.

robot4 (``robots/robot4.yaml``) in ``sims/arena.yaml`` for ``--duration`` simulated seconds,
once on the firmware backend (the compiled ``.elf`` on simavr's emulated ATmega328P, the host
over protocol v2 on its emulated UART, the pymunk world behind the pins) and once on the sim
backend, same seed, interleaved, ``--repeats`` times each. Prints each one's real-time factor
(simulated seconds per wall second, best of R), the emulated CPU cycles per wall second, and
the ratio firmware RTF / sim RTF (what running the real firmware costs). No goal: the issue
asks for the figure (docs/performance.md).

    python bench/bench_firmware_speed.py [--duration S] [--repeats R] [--seed N] [--elf FILE]
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import sys
import time
from pathlib import Path

from subsume.api import build_backend
from subsume.backends.firmware.backend import FirmwareBackend, default_elf
from subsume.core.files import load_robot
from subsume.core.runtime import Runtime
from subsume.core.vtime import run_virtual

REPO = Path(__file__).resolve().parent.parent
ROBOT_FILE = REPO / "robots" / "robot4.yaml"


def run(backend_name: str, duration_s: float, seed: int, elf: Path) -> tuple[float, float, int]:
    """(simulated s, wall s, emulated cycles) of one run, building it included."""
    config = load_robot(ROBOT_FILE)
    gc.collect()
    t0 = time.perf_counter()
    backend = build_backend(
        config, backend=backend_name, seed=seed, robot_file=ROBOT_FILE, options={"elf": elf}
    )
    cycles = 0
    if isinstance(backend, FirmwareBackend):
        fw = backend

        def count(_rt: Runtime, _state: object) -> None:
            nonlocal cycles
            if fw.avr is not None:
                cycles = fw.avr.cycle

        runtime = Runtime(config, backend, seed=seed, on_iteration=count)
    else:
        runtime = Runtime(config, backend, seed=seed)
    result = run_virtual(runtime.run(duration_s))
    wall = time.perf_counter() - t0
    return result.sim_time_s, wall, cycles


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each, interleaved")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--elf", type=Path, default=None, help="firmware (default: make's build)")
    args = ap.parse_args(argv)
    elf = args.elf or default_elf(load_robot(ROBOT_FILE))
    if not elf.is_file():
        print(f"{elf} does not exist: build it with `make -C firmware`", file=sys.stderr)
        return 2

    best: dict[str, tuple[float, float, int]] = {}
    for _ in range(args.repeats):
        for name in ("firmware", "sim"):
            sim_s, wall_s, cycles = run(name, args.duration, args.seed, elf)
            if name not in best or wall_s < best[name][1]:
                best[name] = (sim_s, wall_s, cycles)

    fw_sim, fw_wall, fw_cycles = best["firmware"]
    sim_sim, sim_wall, _ = best["sim"]
    fw_rtf, sim_rtf = fw_sim / fw_wall, sim_sim / sim_wall
    print(f"robot4, {args.duration:g} simulated s, seed {args.seed}, best of {args.repeats}")
    print(f"  python {platform.python_version()}, {platform.machine()}")
    print(f"  firmware backend: {fw_wall:8.2f} wall s  RTF {fw_rtf:7.1f}x")
    print(f"                    {fw_cycles / fw_wall / 1e6:8.1f} M emulated cycles per wall s")
    print(f"  sim backend:      {sim_wall:8.2f} wall s  RTF {sim_rtf:7.1f}x")
    print(f"  firmware RTF / sim RTF: {fw_rtf / sim_rtf:.3f}")
    summary = {
        "bench": "firmware_speed",
        "duration_s": args.duration,
        "firmware_rtf": round(fw_rtf, 2),
        "sim_rtf": round(sim_rtf, 2),
        "ratio": round(fw_rtf / sim_rtf, 4),
        "mcycles_per_wall_s": round(fw_cycles / fw_wall / 1e6, 2),
    }
    print(json.dumps(summary, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
