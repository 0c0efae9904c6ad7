"""Train a small policy to find bulbs with CMA-ES, under the shield and robot4's goal seeking.

The policy is a numpy MLP (9 sensor values, the IMU's scaled by 0 -> 4 tanh units -> 2 wheel
powers, 50 weights), trained in ``subsume/LightSeek-v0`` on ``robot.yaml`` with the agent
in the learned layer's place: under keep clear, bucket avoidance and slip recovery (the
shield) and robot4's goal seeking, which steers to a bulb once one is in view; the agent
drives the rest of the time (robot4's random walk's place). Each generation scores every
candidate on the same few generated training rooms (seeds below 10000; the held-out rooms
are never seen) by its summed reward: +10 a bulb, -10 a bucket contact, +1 a metre nearer
the lit bulb; an episode ends at the first bulb.

    python examples/06_learned_layer/train.py [--generations 25] [--rooms 4] [--workers 1]
        [--out examples/06_learned_layer/policy.npz]

No deep-learning framework: numpy and ``cma`` (in the dev extra).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import cma
import numpy as np

from subsume.behaviours.policy import MlpPolicy, load_policy, save_mlp
from subsume.gym.env import LightSeekEnv

HERE = Path(__file__).resolve().parent
HIDDEN = 4
#: The robot the agent trains in: the robot file that runs the result. Every layer but the
#: learned one stays (the shield, then goal seeking), and the agent goes under them all.
ROBOT = HERE / "robot.yaml"
ABOVE = ["keep_clear", "bucket_avoidance", "slip_recovery", "goal_seeking"]
#: Where each sensor's values are centred and how they are scaled (light in calibrated
#: units, range in metres, encoder ticks per period): each input then spans about [-1, 1].
#: The IMU's yaw is scaled by 0: the policy does not see it (it is there for the shield).
OBS_CENTRE_SCALE = {
    "light": (0.3, 3.0),
    "range": (0.4, 2.5),
    "encoder": (0.0, 0.2),
    "imu": (0.0, 0.0),
}
EPISODE_S = 40.0


def _obs_norm(env: LightSeekEnv) -> tuple[np.ndarray, np.ndarray]:
    pairs = [OBS_CENTRE_SCALE[p.signal] for p in env.parts for _ in range(p.size)]
    return np.array([c for c, _ in pairs]), np.array([s for _, s in pairs])


def shapes(inputs: int, hidden: int = HIDDEN) -> list[tuple[int, int]]:
    return [(hidden, inputs), (2, hidden)] if hidden else [(2, inputs)]


def unpack(x: np.ndarray, env: LightSeekEnv) -> MlpPolicy:
    """The MLP whose weights and biases are the flat vector ``x``."""
    weights, biases, at = [], [], 0
    for rows, cols in shapes(env.observation_space.shape[0]):
        weights.append(x[at : at + rows * cols].reshape(rows, cols))
        at += rows * cols
        biases.append(x[at : at + rows])
        at += rows
    offset, scale = _obs_norm(env)
    return MlpPolicy(weights, biases, obs_offset=offset, obs_scale=scale, **env.layout())


_ENV: LightSeekEnv | None = None


def _env() -> LightSeekEnv:
    global _ENV
    if _ENV is None:  # a worker process: the parent's episode length is not passed on
        _ENV = LightSeekEnv(ROBOT, arena="generated", shield=ABOVE, duration_s=EPISODE_S)
    return _ENV


def fitness(args: tuple[np.ndarray, list[int], int]) -> float:
    """Minus the summed reward over the rooms (CMA-ES minimises)."""
    x, rooms, seed = args
    env = _env()
    policy = unpack(x, env)
    total = 0.0
    for k, room in enumerate(rooms):
        obs, _ = env.reset(seed=seed + k, options={"arena_seed": room})
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
            total += float(reward)
            done = terminated or truncated
    return -total / len(rooms)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--generations", type=int, default=25)
    ap.add_argument("--rooms", type=int, default=4, help="training rooms per generation")
    ap.add_argument("--popsize", type=int, default=10)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=HERE / "policy.npz")
    ap.add_argument("--init", type=Path, help="start from this policy's weights, not zeros")
    ap.add_argument("--sigma", type=float, default=0.5, help="CMA-ES's initial step size")
    ap.add_argument("--episode", type=float, default=EPISODE_S, help="seconds per episode")
    args = ap.parse_args(argv)
    global _ENV
    env = _ENV = LightSeekEnv(ROBOT, arena="generated", shield=ABOVE, duration_s=args.episode)
    size = sum(r * c + r for r, c in shapes(env.observation_space.shape[0]))
    x0 = np.zeros(size)
    if args.init is not None:
        start = load_policy(args.init)
        assert isinstance(start, MlpPolicy)
        x0 = np.concatenate(
            [a.ravel() for w, b in zip(start.weights, start.biases, strict=True) for a in (w, b)]
        )
    es = cma.CMAEvolutionStrategy(
        x0, args.sigma, {"popsize": args.popsize, "seed": args.seed, "verbose": -9}
    )
    rng = np.random.default_rng(args.seed)
    pool = Pool(args.workers) if args.workers > 1 else None
    started = time.perf_counter()
    try:
        for gen in range(args.generations):
            rooms = [int(r) for r in rng.integers(0, 10_000, args.rooms)]
            seed = int(rng.integers(2**31))
            xs = es.ask()
            jobs = [(np.asarray(x), rooms, seed) for x in xs]
            scores = pool.map(fitness, jobs) if pool is not None else [fitness(j) for j in jobs]
            es.tell(xs, scores)
            # Saved every generation: an interrupted run keeps what it found so far.
            save_mlp(unpack(np.asarray(es.result.xfavorite), env), args.out)
            print(
                f"generation {gen + 1:3d}: best {-min(scores):7.2f}, mean {-np.mean(scores):7.2f}"
                f" reward per room ({time.perf_counter() - started:.0f} s)",
                flush=True,
            )
    finally:
        if pool is not None:
            pool.close()
    wall = time.perf_counter() - started
    print(
        json.dumps(
            {"saved": str(args.out), "generations": args.generations, "wall_s": round(wall, 1)}
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
