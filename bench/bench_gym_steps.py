"""Gymnasium environment speed: ``subsume/LightSeek-v0`` steps per second, in one run, against
a flat loop of the same physics, and a vector env over 2 workers against 1.

* **env**: ``LightSeekEnv`` (robot4, the default arena, the shield on: bucket avoidance and
  slip recovery over the agent), unwrapped, one process (one core), ``--steps`` steps of
  seeded random wheel powers, with the resets its 60 s episodes need (an episode also ends
  at a bulb or a bucket touched).
* **flat**: one plain ``for`` loop over the same ``World`` (arena, body, sensors, seed) with
  no asyncio and no framework: each control period it applies the agent's powers unless
  bucket avoidance (robot4's thresholds, hysteresis and ``turn_past_s``, written out) or a
  plain slip recovery (encoder poll, a first spin, a back arc when stuck again recently)
  takes over, steps the physics and reads each sensor at its own rate, ``World.read_raw``
  through its calibration, as ``SimBackend`` does. It computes no observation vector, no
  reward and no info, and resets its world at the same episode length.
* **vector**: ``gymnasium.vector.AsyncVectorEnv`` of 2 environments (2 worker processes)
  against one of 1, ``--vector-steps`` steps each; the figure is environment steps per
  second over all workers.

Each timing is the best of ``--repeats``, interleaved. Goals: env >= 10,000 steps/s per
core, env / flat >= 0.5, 2 workers >= 1.7x one. The machine's other load counts against
all of them (2 workers need 2 idle cores): the load average is printed.

    python bench/bench_gym_steps.py [--steps N] [--vector-steps N] [--repeats R] [--strict]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from subsume.backends.sim.world import World
from subsume.calibration import make_calibrator
from subsume.core.files import load_robot
from subsume.core.registry import resolve
from subsume.gym.env import LightSeekEnv

REPO = Path(__file__).resolve().parent.parent
GOAL_STEPS = 10_000.0
GOAL_RATIO = 0.5
GOAL_VECTOR = 1.7
EPISODE_S = 60.0


def actions(seed: int, n: int) -> np.ndarray:
    """The agent: seeded random wheel powers, mostly forward (as a policy mostly drives)."""
    rng = np.random.default_rng(seed)
    return np.clip(rng.normal(0.5, 0.4, (n, 2)), -1.0, 1.0).astype(np.float32)


def run_env(steps: int, seed: int) -> tuple[float, dict[str, int]]:
    env = LightSeekEnv(duration_s=EPISODE_S)
    acts = actions(seed, steps)
    wins: dict[str, int] = {}
    t0 = time.perf_counter()
    env.reset(seed=seed)
    episodes = 1
    for k in range(steps):
        _, _, terminated, truncated, info = env.step(acts[k])
        wins[info["winner"]] = wins.get(info["winner"], 0) + 1
        if terminated or truncated:
            env.reset()
            episodes += 1
    wall = time.perf_counter() - t0
    env.close()
    wins["episodes"] = episodes
    return wall, wins


def run_flat(steps: int, seed: int) -> tuple[float, dict[str, int]]:
    config = load_robot(REPO / "robots" / "robot4.yaml")
    env = LightSeekEnv(duration_s=EPISODE_S)  # only for the arena it would run in
    arena = env._arena
    assert arena is not None
    params = {
        b.name: resolve(b.type).Params.model_validate(b.params).model_dump()
        for b in config.behaviours
    }
    avoid, slip = params["bucket_avoidance"], params["slip_recovery"]
    dt = 0.01
    per_control = round((1.0 / config.motor.rate_hz) / dt)
    every = {name: round((1.0 / cfg.rate_hz) / dt) for name, cfg in config.sensors.items()}
    cals = {
        name: make_calibrator(cfg.calibration)
        for name, cfg in config.sensors.items()
        if hasattr(cfg, "calibration")
    }
    moves = config.motor.moves
    threshold, clear, turn_past = avoid["threshold_m"], avoid["clear_m"], avoid["turn_past_s"]
    poll_s, min_ticks, recent_s = slip["poll_interval_s"], slip["min_ticks"], slip["recent_s"]
    spin_s, back_s = slip["spin_s"], slip["back_arc_s"]
    acts = actions(seed, steps)
    episode_steps = round(EPISODE_S * config.motor.rate_hz)
    wins = {"agent": 0, "bucket_avoidance": 0, "slip_recovery": 0, "episodes": 0}

    t0 = time.perf_counter()
    k = 0
    while k < steps:
        wins["episodes"] += 1
        world = World(arena, config.body, config.sensors, seed=seed + k, physics_dt_s=dt)
        read, step, set_wheels = world.read_raw, world.step, world.set_wheels
        rng_m = cals["range"](read("range"))
        cals["light"](read("light"))
        ticks = last_ticks = read("encoder")[0]
        turning: str | None = None
        clear_since = math.inf
        slip_move: str | None = None
        slip_until = 0.0
        slip_due = poll_s
        last_stuck = -math.inf
        n = 0
        for _ in range(min(episode_steps, steps - k)):
            now = n * dt
            # bucket avoidance on the latest range readings
            left, right = rng_m[0], rng_m[1]
            limit = clear if turning is not None else threshold
            if left >= limit and right >= limit:
                if turning is not None:
                    clear_since = min(clear_since, now)
                    if now - clear_since >= turn_past - 1e-9:
                        turning, clear_since = None, math.inf
            else:
                clear_since = math.inf
                if turning is None:
                    turning = "spin_right" if left <= right else "spin_left"
            # slip recovery: poll the encoder, spin first, back arc when stuck again soon
            if slip_move is not None and now >= slip_until - 1e-9:
                slip_move, last_stuck, last_ticks = None, now, ticks
                slip_due = now + poll_s
            elif slip_move is None and now >= slip_due - 1e-9:
                moved = abs(ticks - last_ticks)
                last_ticks, slip_due = ticks, now + poll_s
                if moved < min_ticks and acts[k][0] > 0 and acts[k][1] > 0:
                    again = now - last_stuck <= recent_s
                    slip_move = "back_arc_left" if again else "spin_right"
                    slip_until = now + (back_s if again else spin_s)
            if turning is not None:
                powers, winner = moves[turning], "bucket_avoidance"
            elif slip_move is not None:
                powers, winner = moves[slip_move], "slip_recovery"
            else:
                powers, winner = (float(acts[k][0]), float(acts[k][1])), "agent"
            wins[winner] += 1
            set_wheels(*powers)
            for _ in range(per_control):
                step()
                n += 1
                if n % every["light"] == 0:
                    cals["light"](read("light"))
                if n % every["range"] == 0:
                    rng_m = cals["range"](read("range"))
                if n % every["encoder"] == 0:
                    ticks = read("encoder")[0]
            k += 1
    return time.perf_counter() - t0, wins


def vector_rate(workers: int, steps: int, seed: int) -> float:
    import gymnasium

    envs = gymnasium.vector.AsyncVectorEnv(
        [lambda: LightSeekEnv(duration_s=EPISODE_S) for _ in range(workers)]
    )
    acts = actions(seed, steps * workers).reshape(steps, workers, 2)
    envs.reset(seed=[seed + i for i in range(workers)])
    envs.step(acts[0])  # the workers are up and warm
    t0 = time.perf_counter()
    for k in range(1, steps):
        envs.step(acts[k])  # episodes reset themselves (autoreset)
    wall = time.perf_counter() - t0
    envs.close()
    return (steps - 1) * workers / wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--vector-steps", type=int, default=5_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--strict", action="store_true", help="exit 1 when a goal is not met")
    args = ap.parse_args(argv)
    steps, repeats, seed = args.steps, max(1, args.repeats), args.seed
    load = os.getloadavg()
    print(
        f"gym steps: robot4 + shield in the default arena, {steps} steps x {repeats};"
        f" {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )
    run_env(min(2000, steps), seed)  # warm-up: imports, caches
    run_flat(min(2000, steps), seed)
    times: dict[str, list[float]] = {"env": [], "flat": []}
    wins: dict[str, dict[str, int]] = {}
    for _ in range(repeats):
        for key, run in (("env", run_env), ("flat", run_flat)):
            wall, wins[key] = run(steps, seed)
            times[key].append(wall)
    rate = {k: steps / min(v) for k, v in times.items()}
    ratio = rate["env"] / rate["flat"]
    for key in ("env", "flat"):
        runs = " ".join(f"{t:.3f}" for t in times[key])
        print(f"  {key:<5} {rate[key]:9.0f} steps/s   (runs: {runs} s)   winners {wins[key]}")
    vec = {w: max(vector_rate(w, args.vector_steps, seed) for _ in range(repeats)) for w in (1, 2)}
    scale = vec[2] / vec[1]
    print(f"  AsyncVectorEnv, 1 worker  {vec[1]:9.0f} steps/s")
    print(f"  AsyncVectorEnv, 2 workers {vec[2]:9.0f} steps/s  ({scale:.2f}x)")
    met = {
        "steps": rate["env"] >= GOAL_STEPS,
        "ratio": ratio >= GOAL_RATIO,
        "vector": scale >= GOAL_VECTOR,
    }
    print(
        f"env {rate['env']:.0f} steps/s per core (goal >= {GOAL_STEPS:g}):"
        f" {'met' if met['steps'] else 'NOT MET'}; env / flat = {ratio:.3f}"
        f" (goal >= {GOAL_RATIO}): {'met' if met['ratio'] else 'NOT MET'};"
        f" 2 workers / 1 = {scale:.2f} (goal >= {GOAL_VECTOR}):"
        f" {'met' if met['vector'] else 'NOT MET'}"
    )
    summary: dict[str, Any] = {
        "steps": steps,
        "steps_per_s": round(rate["env"], 1),
        "flat_steps_per_s": round(rate["flat"], 1),
        "ratio_flat": round(ratio, 4),
        "vector_1_steps_per_s": round(vec[1], 1),
        "vector_2_steps_per_s": round(vec[2], 1),
        "vector_ratio": round(scale, 3),
        "load_average_1min": round(load[0], 2),
        "goal_steps_met": met["steps"],
        "goal_ratio_met": met["ratio"],
        "goal_vector_met": met["vector"],
    }
    print(json.dumps(summary))
    sys.stdout.flush()
    return 1 if args.strict and not all(met.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
