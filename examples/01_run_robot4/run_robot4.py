"""Run robot4 in its arena from Python, with the public API, and print the summary.

This is what ``subsume run robots/robot4.yaml`` does, without the command line:
``subsume.run`` loads and checks the robot file and its arena, builds the simulated backend,
runs one episode in virtual time (as fast as the CPU goes, the same result for the same seed)
and returns the result, whose ``metrics`` are what the arena's mission scored.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import subsume

ROBOT_FILE = Path(__file__).resolve().parents[2] / "robots" / "robot4.yaml"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=300.0, help="simulated seconds")
    args = parser.parse_args(argv)

    result = subsume.run(ROBOT_FILE, seed=args.seed, duration_s=args.duration)

    print(f"robot4, seed {result.seed}: {result.sim_time_s:.0f} s simulated")
    print(f"bulbs reached: {result.metrics['bulbs_reached']}")
    print(f"bucket contacts: {result.metrics['bucket_contacts']}")
    print(f"stuck events: {result.metrics['stuck_events']}")
    for name, share in sorted(result.control_share.items(), key=lambda kv: -kv[1]):
        print(f"  {name:<18} {share * 100:5.1f} % of control iterations")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
