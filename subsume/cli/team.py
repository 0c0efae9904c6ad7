"""``subsume run --arena ARENA``: every robot the arena places, as one team run."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from subsume.errors import UsageError
from subsume.text import printable

__all__ = ["cmd_run_team"]

#: Options of ``run`` that belong to one robot's run and mean nothing for a team.
_ONE_ROBOT_ONLY = ("backend", "port", "elf", "live", "watch", "plot", "rerun")


def cmd_run_team(args: argparse.Namespace) -> int:
    if args.arena is None:
        raise UsageError(
            "run needs a robot file, or --arena ARENA to run the robots an arena places"
        )
    for name in _ONE_ROBOT_ONLY:
        if getattr(args, name, None):
            raise UsageError(f"--{name} is for one robot's run; a team run takes none")
    if getattr(args, "sets", None):
        raise UsageError("--set changes one robot file: a team run takes none")
    if args.json:
        from subsume.outputs import require_stdout

        require_stdout("--json")
    duration = args.duration if args.duration is not None else 300.0
    if math.isinf(duration):
        raise UsageError("--duration inf: a team simulation would run for ever; give seconds")
    if not args.arena.is_file():
        raise UsageError(f"{args.arena}: no such arena file")
    from subsume.team import TeamRun

    run = TeamRun(
        args.arena, seed=args.seed, duration_s=duration, trace=args.trace, force=args.force
    )
    result = run.run_sync(handle_signals=True, realtime=args.realtime)
    out = result.to_json()
    if args.json:
        from subsume.outputs import print_result

        print_result(json.dumps(out, sort_keys=True))
    else:
        print(printable(_summary(out)))
    return 1 if result.crashed else 0


def _summary(out: dict[str, Any]) -> str:
    team = out["team"]
    lines = [
        f"seed {out['seed']}: {team['size']} robots, {team['sim_time_s']:.1f} s simulated in"
        f" {team['wall_time_s']:.2f} s wall ({team['realtime_factor']}x real time)",
        f"team: bulbs reached {team['bulbs_reached']}, lamps reached {team['lamps_reached']},"
        f" robots that reached a bulb {team['robots_reached_bulb']}/{team['size']},"
        f" robot contacts {team['robot_contacts']}, bucket contacts {team['bucket_contacts']}",
    ]
    for name, r in out["robots"].items():
        metrics = ", ".join(f"{k} {v}" for k, v in r.get("metrics", {}).items())
        lines.append(f"  {name}: {metrics} (stopped by {r['stopped_by']})")
    for name, why in team["stopped"].items():
        lines.append(f"stopped robot {name}: behaviour {why}")
    for name, why in team["crashed"].items():
        lines.append(f"crashed robot {name}: {why}")
    if out.get("trace"):
        lines.append(f"trace: {out['trace']} (sha256 {out['trace_sha256'][:16]}…)")
    return "\n".join(lines)
