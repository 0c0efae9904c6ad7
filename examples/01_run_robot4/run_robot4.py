"""Run robot4 in its arena from Python, with the Runtime API, and print the summary.

This is what ``subsume run robots/robot4.yaml`` does, without the command line: load and
check the robot file and its arena, build the simulated backend, run one episode in virtual
time (as fast as the CPU goes, the same result for the same seed) and read the result.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from subsume.backends.sim.backend import SimBackend
from subsume.config.files import load_arena, load_robot, resolve_relative
from subsume.config.robot import SimBackendConfig
from subsume.runtime import Runtime
from subsume.vtime import run_virtual

ROBOT_FILE = Path(__file__).resolve().parents[2] / "robots" / "robot4.yaml"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=300.0, help="simulated seconds")
    args = parser.parse_args(argv)

    robot = load_robot(ROBOT_FILE)
    assert isinstance(robot.backend, SimBackendConfig) and robot.backend.arena is not None
    arena = load_arena(resolve_relative(ROBOT_FILE, robot.backend.arena))

    runtime = Runtime(robot, SimBackend(robot, arena, seed=args.seed), seed=args.seed)
    result = run_virtual(runtime.run(args.duration))

    print(f"robot4, seed {result.seed}: {result.sim_time_s:.0f} s simulated")
    print(f"bulbs reached: {result.backend['bulbs_reached']}")
    print(f"bucket contacts: {result.backend['bucket_contacts']}")
    print(f"stuck events: {result.count('stuck')}")
    for name, share in sorted(result.control_share.items(), key=lambda kv: -kv[1]):
        print(f"  {name:<18} {share * 100:5.1f} % of control iterations")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
