"""The firmware gap: robot4 through its own firmware on simavr against pure simulation.

robot4 (``robots/robot4.yaml``) in its default arena (``sims/arena.yaml``), the same seeds
and duration on both backends, one run at a time (sim, then firmware, seed by seed). For
each backend it prints:

* **bulbs per run** (the lamps mission's ``bulbs_reached``), the mean with its 95% Student
  t interval;
* the **repeated light readings**: the share of control steps whose ``light`` signal holds
  exactly the value of the step before;
* how long before the control step its light reading was **published** (sim: 0, the
  simulator publishes on the control grid; firmware: since the host took the SENSORS frame;
  the reading itself is older, docs/firmware-in-the-loop.md);

and the difference firmware - sim in bulbs per run, paired by seed, with its 95% t interval
(and Welch's, unpaired, beside it: a seed's two runs part after the first turn anyway).

``--backends sim,sim_delayed`` asks what the firmware's delays alone cost, in pure
simulation: ``sim_delayed`` is the sim backend with every reading published
``--sensor-delay-ms`` after it was taken (41: the age of the firmware's readings at the
control step; taken at the step before, so 50 ms old at the step that takes it) and every
command reaching the wheels ``--motor-delay-ms`` late (9, as through the firmware).

    python bench/bench_firmware_gap.py [--seeds N] [--first SEED] [--duration S] [--elf FILE]
        [--backends sim,firmware,sim_delayed] [--sensor-delay-ms MS] [--motor-delay-ms MS]
        [--set FIELD.PATH=VALUE ...]

``--set`` changes the robot file's fields for both backends (as ``subsume run --set``).
Each run's wall time is printed as it ends (on a shared machine: a figure of that load).
Ends with a one-line JSON summary. Not a timed benchmark: the figures are the robot's.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from subsume.backends.firmware.backend import default_elf
from subsume.backends.sim.backend import SimBackend
from subsume.core.files import load_robot, validate_robot
from subsume.core.motor import MotorState
from subsume.core.observer import Observer, RunView
from subsume.core.session import Session, build_backend
from subsume.core.signals import SignalBus
from subsume.schema.loader import read_document
from subsume.schema.overrides import apply_overrides, parse_set

REPO = Path(__file__).resolve().parent.parent
ROBOT_FILE = REPO / "robots" / "robot4.yaml"
BACKENDS = ("sim", "firmware", "sim_delayed")


def t975(df: int) -> float:
    """The two-sided 95% quantile of Student's t with ``df`` degrees of freedom.

    Hill's expansion in 1/df (error under 1e-4 for df >= 3; 12.706 and 4.303 exact below).
    """
    if df <= 0:
        return math.inf
    if df == 1:
        return 12.706204736
    if df == 2:
        return 4.302652730
    z = 1.959963984540054
    z2 = z * z
    g1 = (z2 + 1) * z / 4
    g2 = ((5 * z2 + 16) * z2 + 3) * z / 96
    g3 = (((3 * z2 + 19) * z2 + 17) * z2 - 15) * z / 384
    g4 = ((((79 * z2 + 776) * z2 + 1482) * z2 - 1920) * z2 - 945) * z / 92160
    return z + g1 / df + g2 / df**2 + g3 / df**3 + g4 / df**4


def mean_ci(values: Sequence[float]) -> dict[str, Any]:
    """Mean, sample SD and the 95% t interval of the mean."""
    n = len(values)
    mean = statistics.fmean(values) if n else math.nan
    sd = statistics.stdev(values) if n > 1 else math.nan
    half = t975(n - 1) * sd / math.sqrt(n) if n > 1 else math.nan
    return {
        "n": n,
        "mean": round(mean, 4),
        "sd": round(sd, 4),
        "ci95": [round(mean - half, 4), round(mean + half, 4)],
    }


def welch_ci(a: Sequence[float], b: Sequence[float]) -> list[float]:
    """The 95% Welch interval of mean(b) - mean(a)."""
    va, vb = statistics.variance(a) / len(a), statistics.variance(b) / len(b)
    se = math.sqrt(va + vb)
    if se == 0:
        d = statistics.fmean(b) - statistics.fmean(a)
        return [round(d, 4), round(d, 4)]
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    d = statistics.fmean(b) - statistics.fmean(a)
    half = t975(math.floor(df)) * se
    return [round(d - half, 4), round(d + half, 4)]


class LightSteps(Observer):
    """Per control step: is the light reading the step before's, and how old is it."""

    def __init__(self) -> None:
        self.steps = 0
        self.repeated = 0
        self.ages: list[float] = []
        self._last: Any = None
        self._run: RunView | None = None

    def start(self, run: RunView) -> None:
        self._run = run

    def iteration(self, now: float, state: MotorState) -> None:
        assert self._run is not None
        light = self._run.bus["light"]
        value = tuple(light.value)
        if self._last is not None:
            self.steps += 1
            self.repeated += value == self._last
        self._last = value
        if light.stamp > -math.inf:
            self.ages.append(now - light.stamp)


class DelayedSim(SimBackend):
    """The sim backend with the firmware path's delays: readings published ``sensor_s`` after
    they were taken, commands reaching the wheels ``motor_s`` late (virtual-time timers)."""

    def __init__(self, base: SimBackend, sensor_s: float, motor_s: float) -> None:
        super().__init__(base.config, base.arena, seed=base.seed, physics_dt_s=base.physics_dt_s)
        self.arena_file = base.arena_file
        self.sensor_s = sensor_s
        self.motor_s = motor_s

    def attach(self, bus: SignalBus) -> None:
        super().attach(bus)
        for ch in self._channels:
            ch.publish = self._later(ch.publish)

    def _later(self, publish: Any) -> Any:
        def later(value: Any, stamp: float) -> None:
            at = stamp + self.sensor_s
            asyncio.get_running_loop().call_at(at, publish, value, at)

        return later

    def set_motors(self, left: float, right: float) -> None:
        loop = asyncio.get_running_loop()
        loop.call_at(loop.time() + self.motor_s, SimBackend.set_motors, self, left, right)
        self.last_motors = (left, right)


@dataclass
class Run:
    backend: str
    seed: int
    bulbs: int
    steps: int
    repeated: int
    mean_age_ms: float
    wall_s: float


def run_one(
    backend: str,
    seed: int,
    duration_s: float,
    elf: Path,
    sets: list[str],
    delays: tuple[float, float],
) -> Run:
    config = validate_robot(
        apply_overrides(read_document(ROBOT_FILE), [parse_set(s) for s in sets])
    )
    watch = LightSteps()
    t0 = time.perf_counter()
    chosen: Any = backend
    if backend == "sim_delayed":
        base = build_backend(config, backend="sim", seed=seed, robot_file=ROBOT_FILE)
        assert isinstance(base, SimBackend)
        chosen = DelayedSim(base, *delays)
    session = Session(
        config,
        backend=chosen,
        seed=seed,
        duration_s=duration_s,
        robot_file=ROBOT_FILE,
        options={"elf": elf} if backend == "firmware" else None,
        observers=[watch],
    )
    result = session.run_sync()
    wall = time.perf_counter() - t0
    bulbs = int(result.metrics.get("bulbs_reached") or 0)
    age = statistics.fmean(watch.ages) * 1000 if watch.ages else math.nan
    return Run(backend, seed, bulbs, watch.steps, watch.repeated, round(age, 2), round(wall, 2))


def summarise(runs: list[Run], backends: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    by: dict[str, list[Run]] = {b: [r for r in runs if r.backend == b] for b in backends}
    for b, rs in by.items():
        steps = sum(r.steps for r in rs)
        rep = sum(r.repeated for r in rs)
        out[b] = {
            "bulbs": mean_ci([r.bulbs for r in rs]),
            "repeated_light": round(rep / steps, 4) if steps else None,
            "light_published_ago_ms": round(statistics.fmean(r.mean_age_ms for r in rs), 2),
            "wall_s_per_run": round(statistics.fmean(r.wall_s for r in rs), 2),
        }
    sim = {r.seed: r.bulbs for r in by.get("sim", [])}
    for b in backends:
        if b == "sim":
            continue
        other = {r.seed: r.bulbs for r in by[b]}
        seeds = sorted(set(sim) & set(other))
        if len(seeds) > 1:
            diff = mean_ci([other[s] - sim[s] for s in seeds])
            out[f"{b}_minus_sim"] = {
                "mean": diff["mean"],
                "paired_ci95": diff["ci95"],
                "welch_ci95": welch_ci([sim[s] for s in seeds], [other[s] for s in seeds]),
            }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--seeds", type=int, default=30, help="how many seeds (default 30)")
    ap.add_argument("--first", type=int, default=0, help="the first seed (default 0)")
    ap.add_argument("--duration", type=float, default=300.0, help="simulated s per run")
    ap.add_argument("--elf", type=Path, default=None, help="firmware (default: make's build)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--backends", default="sim,firmware", help="of sim, firmware, sim_delayed")
    ap.add_argument("--sensor-delay-ms", type=float, default=41.0, help="sim_delayed's readings")
    ap.add_argument("--motor-delay-ms", type=float, default=9.0, help="sim_delayed's commands")
    args = ap.parse_args(argv)
    backends = [b for b in args.backends.split(",") if b]
    if "sim" not in backends or any(b not in BACKENDS for b in backends):
        ap.error(f"--backends: sim and any of {', '.join(BACKENDS[1:])}")
    delays = (args.sensor_delay_ms / 1000, args.motor_delay_ms / 1000)
    elf = args.elf or default_elf(load_robot(ROBOT_FILE))
    if "firmware" in backends and not elf.is_file():
        print(f"{elf} does not exist: build it with `make -C firmware`", file=sys.stderr)
        return 2

    runs: list[Run] = []
    seeds = range(args.first, args.first + args.seeds)
    print(f"robot4, sims/arena.yaml, {args.duration:g} s, seeds {seeds.start}..{seeds.stop - 1}")
    for seed in seeds:
        for backend in backends:
            r = run_one(backend, seed, args.duration, elf, args.sets, delays)
            runs.append(r)
            print(
                f"  seed {seed:3d} {backend:11s} bulbs {r.bulbs}  repeated light"
                f" {r.repeated / max(r.steps, 1):6.1%}  published {r.mean_age_ms:5.1f} ms before"
                f"  ({r.wall_s:.1f} wall s)",
                flush=True,
            )
    summary = summarise(runs, backends)
    for b in backends:
        s = summary[b]
        lo, hi = s["bulbs"]["ci95"]
        print(
            f"{b:11s}: {s['bulbs']['mean']:.2f} bulbs per run [95% {lo:.2f}-{hi:.2f}],"
            f" repeated light {s['repeated_light']:.1%},"
            f" published {s['light_published_ago_ms']:.1f} ms before,"
            f" {s['wall_s_per_run']:.1f} wall s per run"
        )
    for b in backends[1:]:
        if f"{b}_minus_sim" not in summary:
            continue
        d = summary[f"{b}_minus_sim"]
        lo, hi = d["paired_ci95"]
        print(
            f"{b} - sim: {d['mean']:+.2f} bulbs per run [95% {lo:+.2f} to {hi:+.2f}],"
            " paired by seed"
        )
    print(
        json.dumps(
            {
                "bench": "firmware_gap",
                "duration_s": args.duration,
                "seeds": [seeds.start, seeds.stop - 1],
                "sets": args.sets,
                "backends": backends,
                **(
                    {"sensor_delay_ms": args.sensor_delay_ms, "motor_delay_ms": args.motor_delay_ms}
                    if "sim_delayed" in backends
                    else {}
                ),
                **summary,
            },
            sort_keys=True,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
