"""Brooks' level-0/level-1 network (1986), from ``brooks.yaml``, run in the simulator.

Four behaviours and three wires: level 0 (``runaway``, ``collide``) keeps the robot from
harm, level 1 (``wander``, ``avoid``) makes it explore, and ``avoid`` suppresses
``runaway``'s output while ``collide`` inhibits level 1. The script runs one episode in
virtual time, prints who was in control and what the robot touched, and with ``--graph``
draws the network from the robot file (as ``subsume graph`` does).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import subsume

ROBOT_FILE = Path(__file__).resolve().parent / "brooks.yaml"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    parser.add_argument("--graph", type=Path, help="also draw the network here (.svg or .png)")
    args = parser.parse_args(argv)

    robot = subsume.load_robot(ROBOT_FILE)
    result = subsume.run(ROBOT_FILE, seed=args.seed, duration_s=args.duration)
    print(f"brooks, seed {result.seed}: {result.sim_time_s:.0f} s simulated")
    for wire in robot.wires:
        spec = wire.spec
        verb = "suppresses" if wire.kind == "suppress" else "inhibits"
        print(f"  wire: {spec.by} {verb} {spec.of} (hold {spec.hold_s:g} s)")
    for name, share in sorted(result.control_share.items(), key=lambda kv: -kv[1]):
        print(f"  {name:<8} {share * 100:5.1f} % of control iterations")
    touched = {k: result.count(k) for k in ("bucket_contact", "wall_contact", "rock_contact")}
    print("contacts: " + ", ".join(f"{k} {v}" for k, v in touched.items()))
    if args.graph is not None:
        from subsume.observe.graph import draw_network

        draw_network(robot, args.graph)
        print(f"network drawn: {args.graph}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
