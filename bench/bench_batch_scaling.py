"""Batch scaling: episodes per second on 1 and 2 local workers and on a 2-worker Dask cluster.

The batch is robot4 (``robots/robot4.yaml``) in its default arena, ``--episodes`` seeds of
``--duration`` simulated seconds each (default 16 x 60 s), planned and run by the same code
as ``subsume batch`` (:mod:`subsume.batch.commands`, :mod:`subsume.batch.executors`) on:

* **pool-1**: a local process pool of 1 worker (``--workers 1``);
* **pool-2**: a local process pool of 2 workers (``--workers 2``);
* **dask-2**: a Dask ``LocalCluster`` of 2 single-threaded worker processes (``--cluster local:2``),
  short episodes a few to a task as ``subsume batch`` sends them.

Each executor runs alone: it is started and warmed up (one episode per worker) before the
batch is timed, and stopped after, so the figures are the steady state (start-up times are
printed apart) and an idle Dask cluster does not slow the pools. Everything is timed best of
``--repeats`` rounds, each round running every executor in turn. The single-episode cost is
the smaller of two measures: the mean wall time of the same episodes run one after another
in this process, and their mean wall time inside the one-worker pool's process.

Goals: pool-2 >= 1.7x pool-1 in episodes per second; Dask's overhead per episode,
``(dask-2 wall per episode - pool-2 wall per episode) / mean single-episode cost``, < 10%.
All three must give identical per-episode results (wall times aside).

    python bench/bench_batch_scaling.py [--episodes N] [--duration S] [--repeats R]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import threading
import time
from importlib.metadata import version
from pathlib import Path
from typing import Any

from subsume.batch.commands import BatchPlan, build_plan
from subsume.batch.episodes import EpisodeResult, run_episode
from subsume.batch.executors import DaskExecutor, LocalPool

REPO = Path(__file__).resolve().parent.parent
ROBOT_FILE = REPO / "robots" / "robot4.yaml"

GOAL_SPEEDUP = 1.7  # pool-2 / pool-1 episodes per second must be at least this
GOAL_DASK_OVERHEAD = 0.10  # Dask's extra wall per episode / episode cost must be below this


def run_all(executor: Any, plan: BatchPlan) -> tuple[float, list[EpisodeResult]]:
    """Wall time of the whole batch on a started executor, and its results by seed."""
    stop = threading.Event()
    t0 = time.perf_counter()
    results = list(executor.run(plan.specs, stop))
    wall = time.perf_counter() - t0
    results.sort(key=lambda r: r.key)
    return wall, results


def comparable(results: list[EpisodeResult]) -> list[EpisodeResult]:
    return [dataclasses.replace(r, wall_time_s=0.0) for r in results]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--episodes", type=int, default=16, help="episodes in the batch")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds each")
    ap.add_argument("--repeats", type=int, default=7, help="timed batches per executor")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a goal is not met")
    args = ap.parse_args(argv)

    load0 = os.getloadavg()
    plan = build_plan(ROBOT_FILE, episodes=args.episodes, duration_s=args.duration)
    warm = build_plan(ROBOT_FILE, episodes=2, seed=10_000, duration_s=args.duration)

    # Each round runs the batch in this process, one episode after another (the cost of an
    # episode), then on each executor in turn. An executor runs alone: it is started and
    # warmed up (one episode per worker) before the batch is timed, and stopped after, so
    # that an idle Dask cluster's own activity does not slow the pools down.
    factories: dict[str, Any] = {
        "pool-1": lambda: LocalPool(1),
        "pool-2": lambda: LocalPool(2),
        "dask-2": lambda: DaskExecutor("local:2"),
    }
    startup: dict[str, float] = {}
    best: dict[str, float] = {}
    inline_cost = worker_cost = float("inf")
    same = True
    inline: list[EpisodeResult] = []
    dask_chunk = 1
    run_episode(warm.specs[0])
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        inline = sorted((run_episode(s) for s in plan.specs), key=lambda r: r.key)
        inline_cost = min(inline_cost, (time.perf_counter() - t0) / len(plan.specs))
        for name, factory in factories.items():
            t0 = time.perf_counter()
            with factory() as ex:
                run_all(ex, warm)  # start every worker and run its first episode
                startup[name] = min(startup.get(name, float("inf")), time.perf_counter() - t0)
                if isinstance(ex, DaskExecutor):
                    dask_chunk = ex.chunk_size(plan.specs)
                wall, results = run_all(ex, plan)
            best[name] = min(best.get(name, float("inf")), wall)
            if name == "pool-1":
                in_worker = statistics.fmean(r.wall_time_s for r in results)
                worker_cost = min(worker_cost, in_worker)
            same = same and comparable(results) == comparable(inline)
            if any(r.error for r in results):
                print(f"{name}: failed episodes: {[r.error for r in results if r.error]}")
                same = False
    load1 = os.getloadavg()

    n = len(plan.specs)
    # The smaller (so the stricter) of the two measures of one episode's cost: here, one
    # after another, and inside the one-worker pool's process (its own wall time).
    cost = min(inline_cost, worker_cost)
    eps = {k: n / v for k, v in best.items()}
    per_ep = {k: v / n for k, v in best.items()}
    speedup = eps["pool-2"] / eps["pool-1"]
    dask_overhead = (per_ep["dask-2"] - per_ep["pool-2"]) / cost
    met_speedup = speedup >= GOAL_SPEEDUP
    met_dask = dask_overhead < GOAL_DASK_OVERHEAD

    print(
        f"batch scaling: robot4, {n} episodes x {args.duration:g} s, best of {args.repeats};"
        f" Python {platform.python_version()}, {os.cpu_count()} CPUs,"
        f" load average {load0[0]:.2f} before, {load1[0]:.2f} after"
    )
    print(
        f"  single-episode cost: {cost * 1e3:.1f} ms (in this process, sequential:"
        f" {inline_cost * 1e3:.1f} ms; inside the pool-1 worker: {worker_cost * 1e3:.1f} ms)"
    )
    for name in factories:
        chunk = f", {dask_chunk} episodes a task" if name.startswith("dask") else ""
        print(
            f"  {name:<7} {eps[name]:7.2f} episodes/s   {per_ep[name] * 1e3:7.1f} ms wall/episode"
            f"   (start-up and warm-up {startup[name]:.2f} s{chunk})"
        )
    print(
        f"  speedup pool-2 / pool-1: {speedup:.2f}x (goal >= {GOAL_SPEEDUP}x):"
        f" {'met' if met_speedup else 'NOT MET'}"
    )
    print(
        f"  Dask overhead per episode: {dask_overhead * 100:+.1f}% of an episode's cost"
        f" ({(per_ep['dask-2'] - per_ep['pool-2']) * 1e3:+.1f} ms;"
        f" goal < {GOAL_DASK_OVERHEAD * 100:.0f}%): {'met' if met_dask else 'NOT MET'}"
    )
    print(f"  identical per-episode results on every executor: {'yes' if same else 'NO'}")
    summary = {
        "bench": "batch_scaling",
        "episodes": n,
        "duration_s": args.duration,
        "repeats": args.repeats,
        "episode_cost_ms": round(cost * 1e3, 3),
        "episode_cost_inline_ms": round(inline_cost * 1e3, 3),
        "episode_cost_in_worker_ms": round(worker_cost * 1e3, 3),
        "episodes_per_s": {k: round(v, 3) for k, v in eps.items()},
        "startup_s": {k: round(v, 3) for k, v in startup.items()},
        "dask_episodes_per_task": dask_chunk,
        "speedup_2_vs_1": round(speedup, 3),
        "speedup_goal": GOAL_SPEEDUP,
        "speedup_met": met_speedup,
        "dask_overhead_fraction": round(dask_overhead, 4),
        "dask_overhead_goal": GOAL_DASK_OVERHEAD,
        "dask_overhead_met": met_dask,
        "identical_results": same,
        "cpus": os.cpu_count(),
        "loadavg_before": round(load0[0], 2),
        "loadavg_after": round(load1[0], 2),
        "python": platform.python_version(),
        "dask": version("dask"),
    }
    print(json.dumps(summary))
    ok = met_speedup and met_dask and same
    return 1 if args.strict and not ok else 0


if __name__ == "__main__":
    sys.exit(main())
