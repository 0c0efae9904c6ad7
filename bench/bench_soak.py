"""Soak: robot4 for 24 simulated hours in virtual time, with the trace written to disk.

robot4 (``robots/robot4.yaml``) in its arena (``sims/arena.yaml``), a ``Session`` on
``SimBackend`` in virtual time, for ``--hours`` simulated hours (about 1.7 million
control iterations for 24 h), every iteration traced to a temporary file. Two goals:

* **memory**: the resident set size, read from ``/proc/self/statm`` (``resource`` 's peak
  where there is no ``/proc``), sampled at every simulated hour, grows by less than 10% from
  the end of the first hour to the end of the last.
* **the trace keeps up**: the CPU time (user + system, ``time.process_time``) of each
  simulated hour of the traced run stays within 1.5x of its first hour, so writing does not
  slow down as the file grows; and the trace is complete: as many lines as records written,
  the last one the ``end`` record. CPU time rather than wall time, because on a shared
  machine the wall time of an hour swings with whatever else runs; both are printed.

Also printed: the series of samples, the wall time of the first simulated hour traced and
untraced (a separate run after the soak, same seed: the cost of tracing), the bytes written
per wall second and per simulated hour, and the trace's size. The trace is deleted at the end
unless ``--keep``.

    python bench/bench_soak.py [--hours H] [--seed N] [--keep] [--strict]
"""

from __future__ import annotations

import argparse
import gc
import itertools
import json
import os
import platform
import resource
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from subsume.backends.sim.backend import SimBackend
from subsume.core.files import load_arena, load_robot
from subsume.core.motor import MotorState
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.trace import TraceWriter
from subsume.schema.arena import ArenaConfig
from subsume.schema.robot import RobotConfig, SimBackendConfig

REPO = Path(__file__).resolve().parent.parent
ROBOT_FILE = REPO / "robots" / "robot4.yaml"
ARENA_FILE = REPO / "sims" / "arena.yaml"
HOUR_S = 3600.0
GOAL_MEMORY_GROWTH = 0.10  # RSS at the last hour / RSS at the first hour - 1 must be below
GOAL_HOUR_SLOWDOWN = 1.5  # wall time of any simulated hour / that of the first, at most
MIB = 1024.0 * 1024.0


def rss_bytes() -> int:
    """The resident set size now (``/proc``), or the peak so far where there is no ``/proc``."""
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            resident_pages = int(f.read().split()[1])
        return resident_pages * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak if sys.platform == "darwin" else peak * 1024


@dataclass
class Sample:
    hour: int
    wall_s: float
    cpu_s: float
    rss: int
    trace_bytes: int


@dataclass
class Sampler:
    """Called after every control iteration; samples once per simulated hour."""

    per_hour: int
    trace: TraceWriter | None
    wall0: float = field(default_factory=time.perf_counter)
    cpu0: float = field(default_factory=time.process_time)
    samples: list[Sample] = field(default_factory=list)

    def __call__(self, run: object, state: MotorState) -> None:
        k = state.iteration
        if k % self.per_hour:
            return
        size = 0
        if self.trace is not None:
            size = self.trace.path.stat().st_size
        sample = Sample(
            k // self.per_hour,
            time.perf_counter() - self.wall0,
            time.process_time() - self.cpu0,
            rss_bytes(),
            size,
        )
        self.samples.append(sample)
        if self.trace is not None:
            print(
                f"  hour {sample.hour:>3}: wall {sample.wall_s:7.1f} s, cpu {sample.cpu_s:7.1f} s,"
                f" rss {sample.rss / MIB:6.1f} MiB, trace {size / MIB:7.1f} MiB",
                flush=True,
            )


def make_session(
    config: RobotConfig,
    arena: ArenaConfig,
    seed: int,
    trace: TraceWriter | None,
    hours: float,
    sampler: Sampler,
) -> Session:
    settings = config.backend
    dt = settings.physics_dt_s if isinstance(settings, SimBackendConfig) else 0.01
    backend = SimBackend(config, arena, seed=seed, physics_dt_s=dt)
    header = {"arena_file": str(ARENA_FILE)}
    return Session(
        config,
        backend=backend,
        seed=seed,
        trace=trace,
        header=header,
        duration_s=hours * HOUR_S,
        on_iteration=sampler,
    )


def run(
    config: RobotConfig, arena: ArenaConfig, seed: int, hours: float, trace: TraceWriter | None
) -> tuple[RunResult, Sampler]:
    per_hour = round(HOUR_S * config.motor.rate_hz)
    sampler = Sampler(per_hour, trace)
    result = make_session(config, arena, seed, trace, hours, sampler).run_sync()
    return result, sampler


def count_lines(path: Path) -> int:
    n = 0
    with path.open("rb") as f:
        while chunk := f.read(1 << 24):
            n += chunk.count(b"\n")
    return n


def last_line(path: Path) -> bytes:
    with path.open("rb") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - 65536))
        tail = f.read()
    return tail.rstrip(b"\n").rsplit(b"\n", 1)[-1] if tail.endswith(b"\n") else b""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--hours", type=float, default=24.0, help="simulated hours (default 24)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep", action="store_true", help="keep the trace file")
    parser.add_argument("--dir", type=Path, default=None, help="where to write the trace")
    parser.add_argument("--strict", action="store_true", help="exit 1 when a goal is not met")
    args = parser.parse_args(argv)
    if not args.hours >= 1:
        parser.error("--hours must be at least 1 (samples are taken every simulated hour)")

    config = load_robot(ROBOT_FILE)
    arena = load_arena(ARENA_FILE)
    fd, name = tempfile.mkstemp(prefix="subsume-soak-", suffix=".jsonl", dir=args.dir)
    os.close(fd)
    path = Path(name)
    print(
        f"soak: robot4 in '{arena.name}', {args.hours:g} simulated h, seed {args.seed},"
        f" trace {path}; Python {platform.python_version()} on {platform.machine()}"
    )
    try:
        gc.collect()
        rss_start = rss_bytes()
        writer = TraceWriter(path)
        wall0 = time.perf_counter()
        result, sampler = run(config, arena, args.seed, args.hours, writer)
        wall_s = time.perf_counter() - wall0
        size = path.stat().st_size
        lines = count_lines(path)
        end = json.loads(last_line(path) or b"{}")
        complete = (
            lines == writer.lines
            and lines == 2 + result.iterations + sum(result.event_counts.values())
            and end.get("type") == "end"
            and end.get("iterations") == result.iterations
        )
        # The cost of tracing: the first simulated hour again, untraced, same seed.
        untraced, _ = run(config, arena, args.seed, 1.0, None)
        untraced_hour_s = untraced.wall_time_s
    finally:
        kept = args.keep and path.exists()
        if not kept:
            path.unlink(missing_ok=True)

    samples = sampler.samples
    first, last = samples[0], samples[-1]
    growth = last.rss / first.rss - 1.0
    hour_walls = [first.wall_s] + [b.wall_s - a.wall_s for a, b in itertools.pairwise(samples)]
    hour_cpus = [first.cpu_s] + [b.cpu_s - a.cpu_s for a, b in itertools.pairwise(samples)]
    slowdown = max(hour_cpus) / hour_cpus[0]
    memory_ok = growth < GOAL_MEMORY_GROWTH
    keeps_up = complete and slowdown <= GOAL_HOUR_SLOWDOWN
    print()
    print(f"iterations: {result.iterations} ({result.sim_time_s / HOUR_S:g} simulated h)")
    events = sum(result.event_counts.values())
    bulbs = result.metrics.get("bulbs_reached")  # robot4's lamps mission
    print(f"events: {events} (first {len(result.events)} kept in memory); bulbs reached: {bulbs}")
    print(f"wall time: {wall_s:.1f} s ({result.sim_time_s / wall_s:.0f}x real time, traced)")
    print(f"rss at start: {rss_start / MIB:.1f} MiB")
    print("rss by simulated hour (MiB): " + ", ".join(f"{s.rss / MIB:.1f}" for s in samples))
    print(
        f"memory: last/first hour = {last.rss / first.rss:.4f} (growth {growth * 100:+.2f}%,"
        f" goal < {GOAL_MEMORY_GROWTH * 100:.0f}%): {'met' if memory_ok else 'NOT MET'}"
    )
    print("wall s per simulated hour: " + ", ".join(f"{w:.1f}" for w in hour_walls))
    print("cpu s per simulated hour: " + ", ".join(f"{c:.1f}" for c in hour_cpus))
    print(
        f"first simulated hour: traced {hour_walls[0]:.2f} s, untraced {untraced_hour_s:.2f} s"
        f" (tracing costs x{hour_walls[0] / untraced_hour_s:.2f})"
    )
    print(
        f"trace: {size / MIB:.1f} MiB ({size} bytes), {lines} lines, {size / wall_s / MIB:.2f} MiB"
        f" per wall s, {size / (result.sim_time_s / HOUR_S) / MIB:.1f} MiB per simulated h;"
        f" complete: {complete}; {'kept at ' + str(path) if kept else 'deleted'}"
    )
    print(
        f"trace keeps up: slowest hour / first, cpu = {slowdown:.2f}"
        f" (goal <= {GOAL_HOUR_SLOWDOWN:g})"
        f" and complete: {'met' if keeps_up else 'NOT MET'}"
    )
    summary: dict[str, Any] = {
        "bench": "soak",
        "hours": args.hours,
        "seed": args.seed,
        "iterations": result.iterations,
        "events": sum(result.event_counts.values()),
        "wall_s": round(wall_s, 2),
        "rtf": round(result.sim_time_s / wall_s, 1),
        "rss_start_mib": round(rss_start / MIB, 2),
        "rss_by_hour_mib": [round(s.rss / MIB, 2) for s in samples],
        "rss_last_over_first": round(last.rss / first.rss, 4),
        "memory_goal_met": memory_ok,
        "wall_s_by_hour": [round(w, 2) for w in hour_walls],
        "cpu_s_by_hour": [round(c, 2) for c in hour_cpus],
        "slowest_hour_over_first_cpu": round(slowdown, 3),
        "first_hour_traced_s": round(hour_walls[0], 3),
        "first_hour_untraced_s": round(untraced_hour_s, 3),
        "trace_bytes": size,
        "trace_lines": lines,
        "trace_mib_per_wall_s": round(size / wall_s / MIB, 3),
        "trace_complete": complete,
        "trace_goal_met": keeps_up,
    }
    print(json.dumps(summary, sort_keys=True))
    return 1 if args.strict and not (memory_ok and keeps_up) else 0


if __name__ == "__main__":
    raise SystemExit(main())
