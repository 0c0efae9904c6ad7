"""Run robot.yaml, whose cruise layer is the third-party behaviour type ``wiggle``.

Install the package first: ``pip install -e examples/03_thirdparty_package``. The robot file
names the type by the short name the package's entry point registers.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import subsume

ROBOT_FILE = Path(__file__).resolve().parent / "robot.yaml"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="run robot.yaml in simulation")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    args = parser.parse_args(argv)

    where = subsume.BEHAVIOURS.available().get("wiggle", "nowhere")
    print(f"behaviour type 'wiggle' comes from {where}")
    result = subsume.run(ROBOT_FILE, seed=args.seed, duration_s=args.duration)

    print(f"{result.sim_time_s:.0f} s simulated, {result.backend['distance_m']:.1f} m driven")
    print(f"bucket contacts: {result.metrics['bucket_contacts']}")
    for name, share in sorted(result.control_share.items(), key=lambda kv: -kv[1]):
        print(f"  {name:<8} {share * 100:5.1f} % of control iterations")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
