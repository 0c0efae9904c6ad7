"""Run the swarm (swarm.yaml: 30 swarmers) over several seeds and print the team figures.

python examples/07_swarm/swarm.py [--seeds 1-5] [--duration 120]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from subsume.team import TeamRun

ARENA = Path(__file__).resolve().parent / "swarm.yaml"


def _seeds(spec: str) -> list[int]:
    if "-" in spec:
        first, last = spec.split("-")
        return list(range(int(first), int(last) + 1))
    return [int(s) for s in spec.split(",")]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="the swarm's team figures over seeds")
    parser.add_argument("--seeds", default="1-5", help="1-5, or 1,4,9")
    parser.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    parser.add_argument("--json", action="store_true", help="one JSON line per seed")
    args = parser.parse_args(argv)
    print("seed  robots  reached  bulbs  all_lamps  every_robot_s  robot_contacts  buckets  rtf")
    for seed in _seeds(args.seeds):
        result = TeamRun(ARENA, seed=seed, duration_s=args.duration).run_sync()
        team = result.team
        share: Counter[str] = Counter()
        for r in result.robots.values():
            share.update(r.wins)
        total = sum(share.values()) or 1
        if args.json:
            shares = {k: round(v / total, 3) for k, v in share.items()}
            print(json.dumps({"seed": seed, "team": team, "control_share": shares}))
            continue
        every = team["every_robot_reached_bulb_s"]
        print(
            f"{seed:4d}  {team['size']:6d}  {team['robots_reached_bulb']:7d}"
            f"  {team['bulbs_reached']:5d}  {team['all_bulbs_reached']!s:>9}"
            f"  {'-' if every is None else f'{every:.1f}':>13}  {team['robot_contacts']:14d}"
            f"  {team['bucket_contacts']:7d}  {team['realtime_factor']:.1f}"
        )
        layers = ", ".join(f"{k} {v / total * 100:.1f}%" for k, v in share.most_common())
        print(f"      control share: {layers}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
