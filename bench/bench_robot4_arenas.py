"""robot4 in rooms it was not tuned for: generated arenas, with Wilson 95% intervals.

One robot file (``robots/robot4.yaml`` unless ``--robot``), 300 s episodes, on three sets:

* ``tune``: generated arenas (``subsume.schema.generate``) of seeds 0..N-1 (from
  ``--tune-first``), the only ones a robot file may be tuned on;
* ``holdout``: generated arenas of seeds 10000..10000+N-1 (from ``--holdout-first``), never
  tuned on;
* ``default``: ``sims/arena.yaml``, 20 seeds (the arena robot4 was first tuned in);
* ``room:CLASS``: N rooms of a room class (``subsume.schema.rooms``: ``corridor_l``, ``ring``,
  ...) from the holdout seeds, ``room-tune:CLASS`` from the tune seeds; ``rooms`` is
  ``room:CLASS`` for every class.

Episode k runs with robot seed k in the set's k-th arena. For each set it prints, with the
95% Wilson interval of each rate:

* **reach**: episodes that reach at least one bulb;
* **contact**: episodes that touch a bucket at least once;
* **trapped**: episodes in which the robot stays within 0.35 m of one point for 60 s or more
  (the point is where it was when it last came out of the previous 0.35 m disc; positions
  sampled every control iteration): the ``trapped`` metric of the arena's ``lamps`` mission
  (``subsume.missions.lamps``);
* the **stuck-event rate** (slip recovery's ``stuck`` events per simulated minute) and the
  share of them that are repeats (stuck again within ``recent_s`` of the last recovery);
* two diagnostics: first-time spins that turn less than 10 degrees in ``spin_s``, and
  recoveries (spin or back arc) that touch an obstacle while they run;
* which layer was in control at each bucket contact (and which one was before it).

With more than one set, an ``all`` line sums them (the room classes' overall figure).

    python bench/bench_robot4_arenas.py [--arenas N] [--duration S] [--sets tune,holdout]
        [--tune-first SEED] [--holdout-first SEED]
        [--robot FILE] [--set FIELD.PATH=VALUE ...] [--workers K] [--json]

Ends with a one-line JSON summary. Not a timed benchmark: the figures are the robot's.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import multiprocessing
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from subsume.backends.sim.backend import SimBackend
from subsume.batch.summary import wilson_interval
from subsume.core.files import load_arena, validate_robot
from subsume.core.motor import MotorState
from subsume.core.runtime import Runtime
from subsume.core.vtime import run_virtual
from subsume.schema.arena import ArenaConfig
from subsume.schema.generate import HOLDOUT_FIRST_SEED, generate_arena
from subsume.schema.loader import read_document
from subsume.schema.overrides import apply_overrides, parse_set
from subsume.schema.robot import RobotConfig
from subsume.schema.rooms import ROOM_CLASSES, generate_room

REPO = Path(__file__).resolve().parent.parent
ROBOT_FILE = REPO / "robots" / "robot4.yaml"
DEFAULT_ARENA = REPO / "sims" / "arena.yaml"
TRAP_RADIUS_M = 0.35
TRAP_S = 60.0
SMALL_SPIN_DEG = 10.0
CONTACTS = ("bucket_contact", "wall_contact", "rock_contact", "lamp_contact")
# Goals of the issue, over generated arenas.
GOAL_REACH = 0.90
GOAL_CONTACT = 0.02
GOAL_TRAPPED = 0.05


@dataclass
class Episode:
    set: str
    arena: str
    seed: int
    bulbs: int
    bucket_contacts: int
    trapped: bool
    longest_trap_s: float
    stuck: int
    stuck_repeats: int
    first_spins: int
    small_first_spins: int
    recoveries: int
    recoveries_touching: int
    sim_s: float
    #: The layer in control at each bucket contact (and, after a slash, the one before it).
    contact_layers: list[str]


class Watcher:
    """Follows the pose and the events of one run from the runtime's per-iteration hook."""

    def __init__(self, spin_s: float, back_arc_s: float) -> None:
        self.anchor: tuple[float, float] | None = None
        self.anchor_t = 0.0
        self.longest_trap_s = 0.0
        self.spin_s = spin_s
        self.back_arc_s = back_arc_s
        self.seen = 0
        # (ends_at, kind, heading_at_start, touched)
        self.open: list[list[Any]] = []
        self.first_spins = 0
        self.small_first_spins = 0
        self.recoveries = 0
        self.recoveries_touching = 0
        self.contact_layers: list[str] = []
        self.winner: str | None = None
        self.previous_winner: str | None = None

    def __call__(self, runtime: Runtime, state: MotorState) -> None:
        pose = runtime.backend.pose()
        if pose is None:
            return
        now = asyncio.get_running_loop().time()
        x, y, heading = pose
        if self.anchor is None or math.dist(self.anchor, (x, y)) > TRAP_RADIUS_M:
            self.anchor, self.anchor_t = (x, y), now
        self.longest_trap_s = max(self.longest_trap_s, now - self.anchor_t)
        if state.winner != self.winner:
            self.previous_winner, self.winner = self.winner, state.winner
        events = runtime.events
        for ev in events[self.seen :]:
            if ev.kind == "bucket_contact":
                self.contact_layers.append(f"{self.winner}/{self.previous_winner}")
            if ev.kind == "stuck":
                repeat = bool(ev.data.get("repeat"))
                length = self.back_arc_s if repeat else self.spin_s
                self.open.append([ev.time_s + length, repeat, heading, False])
                self.recoveries += 1
            elif ev.kind in CONTACTS:
                for rec in self.open:
                    rec[3] = True
        self.seen = len(events)
        still = []
        for rec in self.open:
            ends_at, repeat, h0, touched = rec
            if now + 1e-9 < ends_at:
                still.append(rec)
                continue
            self.recoveries_touching += touched
            if not repeat:
                self.first_spins += 1
                turned = abs(math.degrees(math.remainder(heading - h0, math.tau)))
                self.small_first_spins += turned < SMALL_SPIN_DEG
        self.open = still


def run_one(job: tuple[str, str, dict[str, Any], dict[str, Any], int, float]) -> Episode:
    set_name, label, config_data, arena_data, seed, duration = job
    config = RobotConfig.model_validate(config_data)
    arena = ArenaConfig.model_validate(arena_data)
    slip = next((b for b in config.behaviours if b.name == "slip_recovery"), None)
    params = slip.params if slip is not None else {}
    watcher = Watcher(float(params.get("spin_s", 1.0)), float(params.get("back_arc_s", 1.5)))
    runtime = Runtime(config, SimBackend(config, arena, seed=seed), seed=seed, on_iteration=watcher)
    result = run_virtual(runtime.run(duration))
    stuck = [e for e in result.events if e.kind == "stuck"]
    return Episode(
        set=set_name,
        arena=label,
        seed=seed,
        bulbs=int(result.metrics["bulbs_reached"]),
        bucket_contacts=int(result.metrics["bucket_contacts"]),
        # The lamps mission's own figure (the same rule as longest_trap_s, from the same poses).
        trapped=bool(result.metrics["trapped"]),
        longest_trap_s=round(watcher.longest_trap_s, 2),
        stuck=result.count("stuck"),
        stuck_repeats=sum(1 for e in stuck if e.data.get("repeat")),
        first_spins=watcher.first_spins,
        small_first_spins=watcher.small_first_spins,
        recoveries=watcher.recoveries,
        recoveries_touching=watcher.recoveries_touching,
        sim_s=result.sim_time_s,
        contact_layers=watcher.contact_layers,
    )


def jobs_for(
    set_name: str, count: int, config_data: dict[str, Any], duration: float, first: int
) -> list[tuple[str, str, dict[str, Any], dict[str, Any], int, float]]:
    if set_name == "default":
        data = load_arena(DEFAULT_ARENA).model_dump(mode="json")
        return [(set_name, "sims/arena.yaml", config_data, data, k, duration) for k in range(20)]
    room_class = set_name.partition(":")[2] or "open"
    prefix = "generated:" if room_class == "open" else f"generated:{room_class}:"
    return [
        (
            set_name,
            f"{prefix}1@{first + k}",
            config_data,
            (
                generate_arena(first + k)
                if room_class == "open"
                else generate_room(room_class, first + k)
            ).model_dump(mode="json"),
            k,
            duration,
        )
        for k in range(count)
    ]


def rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(k, n)
    return {"k": k, "n": n, "rate": k / n if n else None, "ci95": [round(lo, 4), round(hi, 4)]}


def summarise(episodes: list[Episode]) -> dict[str, Any]:
    n = len(episodes)
    minutes = sum(e.sim_s for e in episodes) / 60.0
    stuck = sum(e.stuck for e in episodes)
    first = sum(e.first_spins for e in episodes)
    recov = sum(e.recoveries for e in episodes)
    layers: dict[str, int] = {}
    for e in episodes:
        for layer in e.contact_layers:
            layers[layer] = layers.get(layer, 0) + 1
    return {
        "episodes": n,
        "reach": rate(sum(e.bulbs >= 1 for e in episodes), n),
        "contact": rate(sum(e.bucket_contacts >= 1 for e in episodes), n),
        "trapped": rate(sum(e.trapped for e in episodes), n),
        "mean_bulbs": round(sum(e.bulbs for e in episodes) / n, 3),
        "stuck_per_min": round(stuck / minutes, 3) if minutes else None,
        "stuck_repeat_share": round(sum(e.stuck_repeats for e in episodes) / stuck, 3)
        if stuck
        else None,
        "small_first_spin_share": round(sum(e.small_first_spins for e in episodes) / first, 3)
        if first
        else None,
        "recoveries_touching_share": round(sum(e.recoveries_touching for e in episodes) / recov, 3)
        if recov
        else None,
        "contact_layers": dict(sorted(layers.items(), key=lambda kv: -kv[1])),
    }


def fmt_rate(r: dict[str, Any]) -> str:
    lo, hi = r["ci95"]
    return f"{r['k']:>3}/{r['n']:<3} {100 * r['rate']:5.1f}% [{100 * lo:4.1f}-{100 * hi:5.1f}%]"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--robot", type=Path, default=ROBOT_FILE)
    ap.add_argument("--arenas", type=int, default=50, help="generated arenas per set")
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--sets", default="tune,holdout,default")
    ap.add_argument("--tune-first", type=int, default=0, help="first seed of the tune set")
    ap.add_argument("--holdout-first", type=int, default=HOLDOUT_FIRST_SEED, help="its first seed")
    ap.add_argument("--set", dest="sets_", action="append", default=[], metavar="PATH=VALUE")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--episodes-out", type=Path, help="write every episode as JSON Lines")
    ap.add_argument("--json", action="store_true", help="only the JSON summary")
    args = ap.parse_args(argv)

    doc = apply_overrides(read_document(args.robot), [parse_set(s) for s in args.sets_])
    config_data = validate_robot(doc).model_dump(mode="json")
    sets = [s.strip() for s in args.sets.split(",") if s.strip()]
    sets = [x for s in sets for x in ([f"room:{c}" for c in ROOM_CLASSES] if s == "rooms" else [s])]
    firsts = {"tune": args.tune_first, "holdout": args.holdout_first}
    for s in sets:
        kind, _, room_class = s.partition(":")
        if kind in ("room", "room-tune"):
            if room_class not in ROOM_CLASSES:
                ap.error(f"no room class '{room_class}' (classes: {', '.join(ROOM_CLASSES)})")
            firsts[s] = args.tune_first if kind == "room-tune" else args.holdout_first
    jobs = [
        j
        for s in sets
        for j in jobs_for(s, args.arenas, config_data, args.duration, firsts.get(s, 0))
    ]
    wall0 = time.perf_counter()
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.workers) as pool:
        episodes = pool.map(run_one, jobs, chunksize=1)
    wall = time.perf_counter() - wall0
    summary = {s: summarise([e for e in episodes if e.set == s]) for s in sets}
    if len(sets) > 1:
        summary["all"] = summarise(episodes)
    if args.episodes_out is not None:
        with args.episodes_out.open("w") as f:
            for e in episodes:
                f.write(json.dumps(asdict(e)) + "\n")
    if not args.json:
        print(
            f"{args.robot} {' '.join(args.sets_)}: {len(episodes)} episodes of"
            f" {args.duration:g} s in {wall:.0f} s"
        )
        for s, m in summary.items():
            print(f"[{s}] {m['episodes']} episodes, mean bulbs {m['mean_bulbs']}")
            print(f"  reach   {fmt_rate(m['reach'])}")
            print(f"  contact {fmt_rate(m['contact'])}")
            print(f"  trapped {fmt_rate(m['trapped'])}")
            print(
                f"  stuck {m['stuck_per_min']}/min, repeats {m['stuck_repeat_share']},"
                f" first spins < {SMALL_SPIN_DEG:g} deg {m['small_first_spin_share']},"
                f" recoveries touching {m['recoveries_touching_share']}"
            )
            if m["contact_layers"]:
                layers = ", ".join(f"{k} {v}" for k, v in m["contact_layers"].items())
                print(f"  bucket contacts by layer in control/the one before: {layers}")
        for s in summary:
            if s == "default":
                continue
            m = summary[s]
            met = (
                m["reach"]["rate"] >= GOAL_REACH
                and m["contact"]["rate"] <= GOAL_CONTACT
                and m["trapped"]["rate"] <= GOAL_TRAPPED
            )
            print(
                f"  goal on {s} (reach >= 90%, contact <= 2%, trapped <= 5%): "
                f"{'met' if met else 'not met'}"
            )
    print(
        json.dumps(
            {
                "robot": str(args.robot),
                "overrides": args.sets_,
                "duration_s": args.duration,
                "wall_s": round(wall, 1),
                **summary,
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
