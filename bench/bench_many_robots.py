"""Many robots: 10, 100 and 300 robot4s in one generated 10 x 10 m arena, against a bare loop.

Two ways, for each team size, in this one run:

* **framework**: :class:`subsume.team.TeamRun`, every robot its own session (four behaviour
  tasks, its bus, arbitration, motor control with the duty rule, its mission) on one
  virtual-time loop, the shared world stepped once per physics step for all bodies.
* **bare**: the same :class:`~subsume.backends.sim.team.TeamWorld` (the same bodies, placed
  the same way, the same sensor models through the same pymunk spatial queries) in a plain
  ``for`` loop: every physics step, then each robot's readings at their own rates, and a
  control law of two lines (spin when a rangefinder reads near, else forward), no asyncio.

Printed per size: the real-time factor (simulated seconds per wall second, best of
``--repeats``), the cost per robot-iteration (wall time / robots / control iterations each),
and ``ratio_bare`` (framework wall time / bare wall time). Goals: 100 robots at least 2x real
time on one core; the framework at most 1.5x the bare loop; the cost per robot flat from 10
to 300 (the sensing goes through chipmunk's spatial index, never all pairs).

    python bench/bench_many_robots.py [--sizes 10,100,300] [--duration S] [--repeats R]
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose, Rock
from subsume.team import TeamRun

REPO = Path(__file__).resolve().parent.parent
ROBOT4 = REPO / "robots" / "robot4.yaml"


def generated_arena(count: int, seed: int = 0) -> ArenaConfig:
    """A 10 x 10 m room: 6 lamps, 16 buckets and 16 rocks scattered by ``seed``."""
    rng = np.random.default_rng(seed)

    def spot() -> tuple[float, float]:
        x, y = rng.uniform(0.6, 9.4, 2).tolist()
        return (round(x, 3), round(y, 3))

    return ArenaConfig.model_validate(
        {
            "name": f"generated-10m-{count}",
            "size_m": (10.0, 10.0),
            "lamps": [Lamp(position_m=spot()).model_dump() for _ in range(6)],
            "next_lamp": "nearest",
            "buckets": [Bucket(position_m=spot()).model_dump() for _ in range(16)],
            "rocks": [Rock(position_m=spot()).model_dump() for _ in range(16)],
            "robots": [{"file": str(ROBOT4), "count": count}],
        }
    )


def framework(count: int, duration_s: float, seed: int) -> tuple[float, int]:
    run = TeamRun(
        REPO / "bench" / "generated.yaml",
        arena=generated_arena(count),
        seed=seed,
        duration_s=duration_s,
    )
    gc.collect()
    t = time.perf_counter()
    result = run.run_sync()
    wall = time.perf_counter() - t
    return wall, result.team["iterations"]


def solo(duration_s: float, seed: int) -> tuple[float, int]:
    """One robot4 alone (its own one-robot SimBackend) in the same arena: the reference for
    what one robot's stack costs without a team around it."""
    from subsume.backends.sim.backend import SimBackend
    from subsume.core.files import load_robot
    from subsume.core.session import Session

    config = load_robot(ROBOT4)
    # Where the team's first robot starts: a place the placement found clear.
    x, y, heading = (
        TeamRun(
            REPO / "bench" / "generated.yaml", arena=generated_arena(1), seed=seed, duration_s=1.0
        )
        .world.robots[0]
        .pose
    )
    start = Pose(x_m=x, y_m=y, heading_deg=math.degrees(heading))
    arena = generated_arena(1).model_copy(update={"start": start})
    backend = SimBackend(config, arena, seed=seed)
    session = Session(config, backend=backend, seed=seed, duration_s=duration_s)
    gc.collect()
    t = time.perf_counter()
    result = session.run_sync()
    return time.perf_counter() - t, result.iterations


def bare(count: int, duration_s: float, seed: int) -> tuple[float, int]:
    run = TeamRun(
        REPO / "bench" / "generated.yaml",
        arena=generated_arena(count),
        seed=seed,
        duration_s=duration_s,
    )
    world = run.world
    robots = world.robots
    config = robots[0].config
    dt = world.physics_dt_s
    steps = round(duration_s / dt)
    # Each sensor every so many physics steps; control at the motor's rate.
    every = {name: round(1.0 / (cfg.rate_hz * dt)) for name, cfg in config.sensors.items()}
    control_every = round(1.0 / (config.motor.rate_hz * dt))
    readers = [[(every[n], r.readers[n]) for n in config.sensors] for r in robots]
    ranges = [r.readers["range"] for r in robots]
    latest = [(0, 0)] * len(robots)
    iterations = 0
    gc.collect()
    t = time.perf_counter()
    for k in range(steps):
        world.step()
        for i, robot_readers in enumerate(readers):
            for period, read in robot_readers:
                if k % period == 0:
                    value = read()
                    if read is ranges[i]:
                        latest[i] = value  # type: ignore[assignment]
        if k % control_every == 0:
            for i, r in enumerate(robots):
                near = max(latest[i]) > 250  # ADC counts: about 0.4 m on the GP2D12 curve
                r.set_wheels(*((0.6, -0.6) if near else (0.8, 0.8)))
            iterations += len(robots)
    wall = time.perf_counter() - t
    return wall, iterations


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10,100,300")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    rtf: dict[str, float] = {}
    rtf_bare: dict[str, float] = {}
    cost_us: dict[str, float] = {}
    cost_bare_us: dict[str, float] = {}
    ratio: dict[str, float] = {}
    solo_wall, solo_it = min(solo(args.duration, args.seed) for _ in range(args.repeats))
    solo_us = round(solo_wall / solo_it * 1e6, 2)
    print(f"   1 robot alone (one-robot session): {solo_us:7.2f} us per iteration", flush=True)
    for n in sizes:
        best_f = best_b = math.inf
        it_f = it_b = 0
        for _ in range(args.repeats):
            wall, it_f = framework(n, args.duration, args.seed)
            best_f = min(best_f, wall)
            wall, it_b = bare(n, args.duration, args.seed)
            best_b = min(best_b, wall)
        rtf[str(n)] = round(args.duration / best_f, 3)
        rtf_bare[str(n)] = round(args.duration / best_b, 3)
        cost_us[str(n)] = round(best_f / it_f * 1e6, 2)
        cost_bare_us[str(n)] = round(best_b / it_b * 1e6, 2)
        ratio[str(n)] = round(best_f / best_b, 3)
        print(
            f"{n:4d} robots: framework {rtf[str(n)]:8.2f}x real time,"
            f" {cost_us[str(n)]:7.2f} us per robot-iteration; bare {rtf_bare[str(n)]:8.2f}x,"
            f" {cost_bare_us[str(n)]:7.2f} us; framework / bare {ratio[str(n)]:.2f}",
            flush=True,
        )
    out: dict[str, Any] = {
        "bench": "many_robots",
        "duration_s": args.duration,
        "repeats": args.repeats,
        "python": platform.python_version(),
        "realtime_factor": rtf,
        "realtime_factor_bare": rtf_bare,
        "us_per_robot_iteration": cost_us,
        "us_per_robot_iteration_bare": cost_bare_us,
        "ratio_bare": ratio,
        "us_per_iteration_alone": solo_us,
    }
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
