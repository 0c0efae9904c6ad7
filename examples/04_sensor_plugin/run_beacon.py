"""Run robot.yaml, whose beacon finder is the third-party sensor kind ``beacon``, in
simulation; then replay its recorded readings through the third-party ``replay`` backend.

Install the package first: ``pip install -e examples/04_sensor_plugin``.
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Sequence
from pathlib import Path

import subsume

ROBOT_FILE = Path(__file__).resolve().parent / "robot.yaml"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="run robot.yaml in simulation, then replay it")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    args = parser.parse_args(argv)

    print(f"sensor kind 'beacon' comes from {subsume.SENSOR_KINDS.available().get('beacon')}")
    print(f"backend 'replay' comes from {subsume.BACKENDS.available().get('replay')}")
    with tempfile.TemporaryDirectory() as tmp:
        trace = Path(tmp) / "beacon.jsonl"
        result = subsume.run(ROBOT_FILE, seed=args.seed, duration_s=args.duration, trace=trace)
        print(
            f"simulated: {result.sim_time_s:.0f} s, bulbs reached {result.metrics['bulbs_reached']}"
        )
        share = result.control_share
        print(f"  home {share['home'] * 100:.1f} % of control iterations")
        replayed = subsume.run(
            ROBOT_FILE, seed=args.seed, duration_s=args.duration, backend="replay", recording=trace
        )
        print(f"replayed: {replayed.iterations} iterations, stopped by {replayed.stopped_by}")
        print(f"  home {replayed.control_share['home'] * 100:.1f} % of control iterations")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
