"""Tracing overhead: the same robot4 run traced and untraced, in one process.

robot4 (``robots/robot4.yaml``) in ``sims/arena.yaml`` for ``--duration`` simulated seconds
on ``SimBackend`` (``Session(...).run_sync()``), once with a ``TraceWriter``
(what ``subsume run --trace`` does) and once without, interleaved, after a warm-up. Each is
timed ``--repeats`` times, in wall time and in this process's CPU time (``process_time``:
user and system, the file writes included); the goal is judged on the CPU time, which other
jobs on a shared machine disturb far less than the wall clock (on an idle machine the two
agree). The ratio is traced / untraced of the medians. The traces of every repeat must be
byte-identical. The goal: tracing costs at most 1.3x an untraced run.

    python bench/bench_trace_overhead.py [--duration S] [--repeats R] [--seed N] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import hashlib
import io
import json
import platform
import pstats
import statistics
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

from subsume.backends.sim.backend import SimBackend
from subsume.core.files import load_arena, load_robot
from subsume.core.session import Session
from subsume.core.trace import TRACE_FORMAT, TraceWriter
from subsume.schema.arena import ArenaConfig
from subsume.schema.robot import RobotConfig

REPO = Path(__file__).resolve().parent.parent
ROBOT_FILE = REPO / "robots" / "robot4.yaml"
ARENA_FILE = REPO / "sims" / "arena.yaml"
MIB = 1024.0 * 1024.0

GOAL = 1.3  # traced / untraced must be at most this


def run(
    config: RobotConfig, arena: ArenaConfig, duration_s: float, seed: int, trace: Path | None
) -> tuple[float, float]:
    """Wall and CPU seconds of one run (building it included), traced to ``trace`` if given."""
    gc.collect()
    t0, c0 = time.perf_counter(), time.process_time()
    writer = TraceWriter(trace) if trace is not None else None
    backend = SimBackend(config, arena, seed=seed)
    result = Session(
        config, backend=backend, seed=seed, trace=writer, duration_s=duration_s
    ).run_sync()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if abs(result.sim_time_s - duration_s) > 1e-6:
        raise RuntimeError(f"the run simulated {result.sim_time_s} s, not {duration_s} s")
    return wall, cpu


def profile_traced(
    config: RobotConfig, arena: ArenaConfig, duration_s: float, seed: int, path: Path, top: int
) -> str:
    prof = cProfile.Profile()
    prof.enable()
    run(config, arena, duration_s, seed, path)
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(top)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=300.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=5, help="runs of each, interleaved")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--strict", action="store_true", help="exit 1 when the goal is not met")
    ap.add_argument("--profile", action="store_true", help="also print a cProfile of a traced run")
    args = ap.parse_args(argv)
    duration, repeats, seed = args.duration, max(1, args.repeats), args.seed
    if not duration > 0:
        ap.error("--duration must be positive")

    config, arena = load_robot(ROBOT_FILE), load_arena(ARENA_FILE)
    print(
        f"trace overhead: {config.robot} in arena '{arena.name}', {duration:g} s simulated,"
        f" seed {seed}, {repeats} interleaved runs of each; trace format {TRACE_FORMAT}"
    )
    print(
        f"python {platform.python_version()} ({platform.python_implementation()}),"
        f" pymunk {version('pymunk')}, {platform.machine()}"
    )
    with tempfile.TemporaryDirectory(prefix="subsume-bench-trace-") as tmp:
        path = Path(tmp) / "run.jsonl"
        warm = min(duration, max(10.0, duration / 20.0))
        run(config, arena, warm, seed, None)
        run(config, arena, warm, seed, path)
        times: dict[str, list[float]] = {"untraced": [], "traced": []}
        cpus: dict[str, list[float]] = {"untraced": [], "traced": []}
        digests = set()
        size = 0
        for _ in range(repeats):
            for key, where in (("untraced", None), ("traced", path)):
                wall, cpu = run(config, arena, duration, seed, where)
                times[key].append(wall)
                cpus[key].append(cpu)
            data = path.read_bytes()
            size = len(data)
            digests.add(hashlib.sha256(data).hexdigest())
        if len(digests) != 1:
            print(f"ERROR: the traces of the {repeats} runs differ")
            return 1
        med = {k: statistics.median(v) for k, v in times.items()}
        cpu_med = {k: statistics.median(v) for k, v in cpus.items()}
        for key in ("untraced", "traced"):
            walls = " ".join(f"{t:.3f}" for t in times[key])
            print(
                f"  {key:<9} CPU median {cpu_med[key]:.3f} s   wall median {med[key]:.3f} s"
                f" (wall runs: {walls})"
            )
        ratio = cpu_med["traced"] / cpu_med["untraced"]
        ratio_wall = med["traced"] / med["untraced"]
        lines = data.count(b"\n")
        print(
            f"  trace: {size / MIB:.2f} MiB, {lines} lines, {size / max(lines, 1):.0f} bytes per"
            f" line, {size / MIB / med['traced']:.2f} MiB per wall second; sha256 {digests.pop()}"
        )
        met = ratio <= GOAL
        print()
        print(
            f"traced / untraced = {ratio:.3f} in CPU time ({ratio_wall:.3f} in wall time),"
            f" medians  (goal <= {GOAL}): {'met' if met else 'NOT MET'}"
        )
        if args.profile:
            print()
            print(profile_traced(config, arena, duration, seed, path, 30))
    summary = {
        "duration_s": duration,
        "seed": seed,
        "untraced_cpu_s": round(cpu_med["untraced"], 4),
        "traced_cpu_s": round(cpu_med["traced"], 4),
        "ratio": round(ratio, 4),
        "ratio_wall": round(ratio_wall, 4),
        "trace_mib": round(size / MIB, 3),
        "goal_met": met,
    }
    print(json.dumps(summary))
    sys.stdout.flush()
    return 1 if args.strict and not met else 0


if __name__ == "__main__":
    sys.exit(main())
