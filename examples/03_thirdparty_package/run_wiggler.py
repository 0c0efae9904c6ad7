"""Run robot.yaml, whose cruise layer is the third-party behaviour type ``wiggle``.

Install the package first: ``pip install -e examples/03_thirdparty_package``. The robot file
names the type by the short name the package's entry point registers.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from subsume.backends.sim.backend import SimBackend
from subsume.config.files import load_arena, load_robot, resolve_relative
from subsume.config.robot import SimBackendConfig
from subsume.registry import available
from subsume.runtime import Runtime
from subsume.vtime import run_virtual

ROBOT_FILE = Path(__file__).resolve().parent / "robot.yaml"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="run robot.yaml in simulation")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    args = parser.parse_args(argv)

    print(f"behaviour type 'wiggle' comes from {available().get('wiggle', 'nowhere')}")
    robot = load_robot(ROBOT_FILE)
    assert isinstance(robot.backend, SimBackendConfig) and robot.backend.arena is not None
    arena = load_arena(resolve_relative(ROBOT_FILE, robot.backend.arena))
    runtime = Runtime(robot, SimBackend(robot, arena, seed=args.seed), seed=args.seed)
    result = run_virtual(runtime.run(args.duration))

    print(f"{result.sim_time_s:.0f} s simulated, {result.backend['distance_m']:.1f} m driven")
    print(f"bucket contacts: {result.backend['bucket_contacts']}")
    for name, share in sorted(result.control_share.items(), key=lambda kv: -kv[1]):
        print(f"  {name:<8} {share * 100:5.1f} % of control iterations")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
