"""Held-out rooms: robot4 as written, the learned layer under the shield, and without it.

Each robot file runs one episode in each of ``--rooms`` generated rooms never trained on
(seeds 10000, 10001, ...: ``subsume arena generate``), episode k with robot seed k, for
``--duration`` simulated seconds, through the same ``Session`` as ``subsume run``. For
each it prints the share of episodes that reach a bulb and the share that touch a bucket,
with 95% Wilson intervals, and the bucket contacts in all.

    python examples/06_learned_layer/evaluate.py [--rooms 200] [--duration 120] [--workers 1]
        [--only robot4,shielded,bare] [--robot FILE ...] [--first-seed 10000] [--contacts]
        [--per-room]

``--first-seed`` runs other rooms: a tuning set from the tuning family (seeds below 10000,
as ``--first-seed 0``), to change a robot file against without looking at the held-out
rooms. ``--robot FILE`` adds a robot file of your own to those run.

``--contacts`` also prints each bucket contact: the layer that drove the iteration it began
in, the wheel powers, the robot's forward speed, and the bucket's bearing from the heading.
Ends with a one-line JSON summary.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from multiprocessing import Pool
from pathlib import Path
from typing import TYPE_CHECKING

from subsume.backends.sim.backend import SimBackend
from subsume.batch.summary import wilson_interval
from subsume.core.files import load_robot
from subsume.core.observer import Observer
from subsume.core.session import Session
from subsume.schema.generate import HOLDOUT_FIRST_SEED, generate_arena

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
ROBOTS = {
    "robot4 (hand-written)": REPO / "robots" / "robot4.yaml",
    "learned, with shield": HERE / "robot.yaml",
    "learned, no shield": HERE / "robot_bare.yaml",
}
#: ``--only`` names.
KEYS = {
    "robot4": "robot4 (hand-written)",
    "shielded": "learned, with shield",
    "bare": "learned, no shield",
}


if TYPE_CHECKING:
    from subsume.core.backend import BackendEvent
    from subsume.core.motor import MotorState


class Contacts(Observer):
    """Each bucket contact: who drove, the powers, forward speed and the bucket's bearing."""

    def __init__(self, backend: SimBackend) -> None:
        self.backend = backend
        self.last: MotorState | None = None
        self.rows: list[str] = []

    def iteration(self, now: float, state: MotorState) -> None:
        self.last = state

    def event(self, event: BackendEvent) -> None:
        world = self.backend.world
        if event.kind != "bucket_contact" or world is None or self.last is None:
            return
        s = world.state
        bx, by = world.placed().buckets[event.data["bucket"]].position_m
        bearing = math.degrees(math.atan2(by - s.y_m, bx - s.x_m) - s.heading_rad)
        bearing = (bearing + 180.0) % 360.0 - 180.0
        forward, _ = world.velocity
        m = self.last
        self.rows.append(
            f"t {event.time_s:7.2f} s  {m.winner or 'none':<17}"
            f" powers ({m.left:5.2f}, {m.right:5.2f})  forward {forward:6.3f} m/s"
            f"  bucket at {bearing:5.0f} deg"
        )


def episode(
    job: tuple[str, str, int, int, float, bool],
) -> tuple[str, int, bool, int, list[str]]:
    """One episode: (robot, room, reached a bulb, bucket contacts, the contacts described)."""
    label, path, first, k, duration, describe = job
    config = load_robot(Path(path))
    arena = generate_arena(first + k)
    backend = SimBackend(config, arena, seed=k)
    contacts = Contacts(backend)
    observers = [contacts] if describe else []
    result = Session(
        config, backend=backend, seed=k, duration_s=duration, observers=observers
    ).run_sync()
    m = result.metrics
    reached, touches = bool(m["reached_bulb"]), int(m["bucket_contacts"])  # type: ignore[arg-type]
    return label, k, reached, touches, contacts.rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--rooms", type=int, default=200)
    ap.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--only", default="robot4,shielded,bare", help="which robots, by key")
    ap.add_argument("--contacts", action="store_true", help="describe each bucket contact")
    ap.add_argument("--robot", type=Path, action="append", default=[], help="also this file")
    ap.add_argument("--per-room", action="store_true", help="print each episode's outcome")
    ap.add_argument(
        "--first-seed",
        type=int,
        default=HOLDOUT_FIRST_SEED,
        help="the first room's seed (below 10000: a tuning set, not the held-out rooms)",
    )
    args = ap.parse_args(argv)
    paths = {KEYS[key]: ROBOTS[KEYS[key]] for key in args.only.split(",") if key}
    paths.update({path.name: path for path in args.robot})
    labels = list(paths)
    first = args.first_seed
    jobs = [
        (label, str(paths[label]), first, k, args.duration, args.contacts)
        for label in labels
        for k in range(args.rooms)
    ]
    started = time.perf_counter()
    if args.workers > 1:
        with Pool(args.workers) as pool:
            rows = pool.map(episode, jobs, chunksize=4)
    else:
        rows = [episode(j) for j in jobs]
    n = args.rooms
    for label, k, reached, touches, described in rows:
        if args.per_room:
            print(f"room {first + k} {label}: reached {int(reached)} contacts {touches}")
        for line in described:
            print(f"contact: {label:<22} room {first + k}  {line}")
    family = "held-out" if first >= HOLDOUT_FIRST_SEED else "tuning"
    print(
        f"{n} {family} generated rooms (seeds {first}..{first + n - 1}),"
        f" {args.duration:g} s episodes, robot seed = room index"
    )
    print(f"  {'robot':<24} {'reach rate (95% CI)':<26} {'touched a bucket (95% CI)':<28} contacts")
    summary: dict[str, object] = {"rooms": n, "first_seed": first, "duration_s": args.duration}
    for label in labels:
        mine = [r for r in rows if r[0] == label]
        reached = sum(r[2] for r in mine)
        touched = sum(r[3] > 0 for r in mine)
        contacts = sum(r[3] for r in mine)
        lo, hi = wilson_interval(reached, n)
        clo, chi = wilson_interval(touched, n)
        print(
            f"  {label:<24} {reached / n:6.3f} [{lo:.3f}, {hi:.3f}]"
            f"       {touched / n:6.3f} [{clo:.3f}, {chi:.3f}]         {contacts}"
        )
        key = label.split(" (")[0].replace(", ", "_").replace(" ", "_")
        summary[key] = {
            "reach_rate": round(reached / n, 4),
            "reach_ci95": [round(lo, 4), round(hi, 4)],
            "contact_rate": round(touched / n, 4),
            "contact_ci95": [round(clo, 4), round(chi, 4)],
            "bucket_contacts": contacts,
        }
    summary["wall_s"] = round(time.perf_counter() - started, 1)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
