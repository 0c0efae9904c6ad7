"""Simulation speed: robot4's full stack in the default arena, against a flat loop, one run.

robot4 as first tuned (``bench/robot4_fixed.yaml``) in ``sims/arena.yaml`` for ``--duration``
simulated seconds,
on the 100 Hz pymunk world (``World.step()`` every 0.01 s), two ways:

* **framework**: a ``Session`` on ``SimBackend`` and the virtual clock
  (``Session(...).run_sync()``): four behaviour tasks, signals, arbitration,
  motor control with the duty rule, the backend stepping the world inline as virtual time
  advances and publishing each sensor at its own rate.
* **flat**: one plain ``for`` loop over the physics steps of the same ``World`` (same arena,
  body, sensor models and seed), no asyncio: it reads each sensor at its configured rate with
  ``World.read_raw`` + ``make_calibrator`` exactly as ``SimBackend`` does, and runs robot4's
  control law written out by hand: bucket avoidance (hysteresis, ``turn_past_s``), slip
  recovery (an encoder poll every ``poll_interval_s``, spin / back-arc timers, the recent
  window), light seeking (ambient, contrast, brightest sensor), random walk (its own seeded
  ``random.Random`` durations), top-down priority and the duty rule, at ``motor.rate_hz``.
  Every parameter is read from the robot file, so the two stay in sync.

Each prints its real-time factor (simulated seconds per wall second, best of ``--repeats``
runs, interleaved, after a warm-up) and its peak memory: the ``tracemalloc`` peak of a
separate, untimed run of each (tracemalloc slows Python down, so it never runs while timing);
it counts Python-level allocations (numpy's included), not chipmunk's own ``malloc``. The
process's ``ru_maxrss`` is printed too, for information: it is one figure for the whole
process (both runs and the harness), not per run. Goals: framework RTF / flat RTF >= 0.5,
and the framework at least 1000x real time.

    python bench/bench_sim_speed.py [--duration S] [--repeats R] [--seed N] [--strict]
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import json
import math
import platform
import pstats
import resource
import sys
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

from subsume.backends.sim.backend import SimBackend
from subsume.backends.sim.world import World
from subsume.calibration import make_calibrator
from subsume.core.behaviour import derive_rng
from subsume.core.files import load_arena, load_robot
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.schema.arena import ArenaConfig
from subsume.schema.robot import (
    LightSensorConfig,
    RangefinderConfig,
    RobotConfig,
    WheelEncoderConfig,
)

REPO = Path(__file__).resolve().parent.parent
#: robot4 as first tuned: the control law the flat loop writes out by hand (see the file).
ROBOT_FILE = REPO / "bench" / "robot4_fixed.yaml"
ARENA_FILE = REPO / "sims" / "arena.yaml"

PHYSICS_DT_S = 0.01  # the 100 Hz physics step, SimBackend's default
GOAL_RATIO = 0.7  # framework RTF / flat RTF must be at least this
GOAL_RTF = 1000.0  # framework RTF must be at least this
#: Two times closer than this are the same instant (the VirtualTimeLoop's clock resolution).
INSTANT_S = 1e-9
MIB = 1024.0 * 1024.0


@dataclass(frozen=True)
class Outcome:
    """What a run did, the same fields for both, for the sanity line."""

    sim_s: float
    bulbs_reached: int
    bucket_contacts: int
    stuck: int
    wins: dict[str, int]
    pose: tuple[float, float, float]


# --------------------------------------------------------------------------------------
# configuration, shared by both
# --------------------------------------------------------------------------------------


def load_config() -> tuple[RobotConfig, ArenaConfig]:
    return load_robot(ROBOT_FILE), load_arena(ARENA_FILE)


def params_of(config: RobotConfig) -> dict[str, dict[str, Any]]:
    """Each behaviour's validated params (defaults filled in), by behaviour type."""
    from subsume.core.registry import resolve

    return {
        b.type: resolve(b.type).Params.model_validate(b.params).model_dump()
        for b in config.behaviours
        if b.enabled
    }


def layers_of(config: RobotConfig) -> dict[str, tuple[str, dict[str, str]]]:
    """``type -> (name, inputs)`` of robot4's four layers; checks the flat loop's order."""
    order = ("proximity_avoid", "slip_recovery", "light_seek", "random_walk")
    found = {b.type: b for b in config.behaviours if b.enabled}
    missing = [t for t in order if t not in found]
    if missing or len(found) != len(order):
        raise SystemExit(f"the flat loop is robot4's stack: {', '.join(order)}; got {list(found)}")
    prios = [found[t].priority for t in order]
    if prios != sorted(prios, reverse=True):
        raise SystemExit(f"the flat loop assumes the priority order {' > '.join(order)}")
    return {t: (found[t].name, dict(found[t].inputs)) for t in order}


def steps_per(period_s: float, dt: float, what: str) -> int:
    """How many physics steps ``period_s`` is; the flat loop needs a whole number."""
    n = round(period_s / dt)
    if n < 1 or abs(n * dt - period_s) > 1e-9:
        raise SystemExit(f"{what}: a period of {period_s:g} s is not a whole number of steps")
    return n


# --------------------------------------------------------------------------------------
# framework: a Session on SimBackend and the virtual clock
# --------------------------------------------------------------------------------------


def build_framework(
    config: RobotConfig, arena: ArenaConfig, seed: int, duration_s: float
) -> Session:
    backend = SimBackend(config, arena, seed=seed, physics_dt_s=PHYSICS_DT_S)
    return Session(config, backend=backend, seed=seed, duration_s=duration_s)


def run_framework(
    config: RobotConfig, arena: ArenaConfig, duration_s: float, seed: int
) -> tuple[float, Outcome]:
    gc.collect()
    t0 = time.perf_counter()
    session = build_framework(config, arena, seed, duration_s)
    result: RunResult = session.run_sync()
    wall = time.perf_counter() - t0
    backend = session.backend
    assert isinstance(backend, SimBackend) and backend.world is not None
    world = backend.world
    return wall, Outcome(
        sim_s=result.sim_time_s,
        # What robot4's mission (the arena's) scored: the same figures the flat loop counts.
        bulbs_reached=int(result.metrics["bulbs_reached"]),
        bucket_contacts=int(result.metrics["bucket_contacts"]),
        stuck=result.count("stuck"),
        wins={k: v for k, v in result.wins.items() if k != "none"},
        pose=world.pose,
    )


# --------------------------------------------------------------------------------------
# flat: the same World, sensors and control law in one plain loop
# --------------------------------------------------------------------------------------


def run_flat(
    config: RobotConfig, arena: ArenaConfig, duration_s: float, seed: int
) -> tuple[float, Outcome]:
    dt = PHYSICS_DT_S
    p = params_of(config)
    layers = layers_of(config)
    avoid_p, slip_p, seek_p, walk_p = (
        p["proximity_avoid"],
        p["slip_recovery"],
        p["light_seek"],
        p["random_walk"],
    )
    avoid_name, avoid_in = layers["proximity_avoid"]
    slip_name, slip_in = layers["slip_recovery"]
    seek_name, seek_in = layers["light_seek"]
    walk_name, _ = layers["random_walk"]
    range_name, encoder_name, light_name = avoid_in["range"], slip_in["encoder"], seek_in["light"]
    light_cfg = config.sensors[light_name]
    range_cfg = config.sensors[range_name]
    encoder_cfg = config.sensors[encoder_name]
    assert isinstance(light_cfg, LightSensorConfig)
    assert isinstance(range_cfg, RangefinderConfig)
    assert isinstance(encoder_cfg, WheelEncoderConfig)
    light_cal = make_calibrator(light_cfg.calibration)
    range_cal = make_calibrator(range_cfg.calibration)
    light_every = steps_per(1.0 / light_cfg.rate_hz, dt, f"sensor '{light_name}'")
    range_every = steps_per(1.0 / range_cfg.rate_hz, dt, f"sensor '{range_name}'")
    encoder_every = steps_per(1.0 / encoder_cfg.rate_hz, dt, f"sensor '{encoder_name}'")
    control_period = 1.0 / config.motor.rate_hz
    control_every = steps_per(control_period, dt, "motor.rate_hz")
    moves: dict[str, tuple[float, float]] = {"stop": (0.0, 0.0), **config.motor.moves}
    off_every = {rule.behaviour: rule.off_every for rule in config.motor.duty}

    threshold, clear = avoid_p["threshold_m"], avoid_p["clear_m"]
    left_i, right_i = tuple(avoid_p["left_sensors"]), tuple(avoid_p["right_sensors"])
    turn_past_s = avoid_p["turn_past_s"]
    away_from_left, away_from_right = avoid_p["spin_right_move"], avoid_p["spin_left_move"]
    slip_spin, slip_spin_s = slip_p["spin_move"], slip_p["spin_s"]
    slip_back, slip_back_s = slip_p["back_arc_move"], slip_p["back_arc_s"]
    poll_s, min_ticks, recent_s = (
        slip_p["poll_interval_s"],
        slip_p["min_ticks"],
        slip_p["recent_s"],
    )
    ambient, contrast, seek_moves = seek_p["ambient"], seek_p["contrast"], seek_p["moves"]
    forward_move, spin_moves = walk_p["forward_move"], walk_p["spin_moves"]
    forward_s, spin_s = walk_p["forward_s"], walk_p["spin_s"]
    total_steps = round(duration_s / dt)
    inf = math.inf

    gc.collect()
    t0 = time.perf_counter()
    world = World(arena, config.body, config.sensors, seed=seed, physics_dt_s=dt)
    read, step, set_wheels = world.read_raw, world.step, world.set_wheels
    walk_rng = derive_rng(seed, walk_name)  # the same stream the behaviour gets

    # t = 0: every sensor is read once, as SimBackend.open() publishes them all.
    light_cal(read(light_name))
    range_cal(read(range_name))
    ticks: int = read(encoder_name)[0]

    # bucket avoidance
    avoid: str | None = None
    clear_since = inf
    # slip recovery: its timer starts at 0 with the behaviour's task
    slip: str | None = None
    slip_due = poll_s
    last_ticks = ticks
    last_stuck = -inf
    stuck = 0
    # goal seeking
    seek: str | None = None
    # random walk: forward first
    walk = forward_move
    walk_forward = True
    walk_due = walk_rng.uniform(*forward_s)
    # motor control; ``driving``/``driving_since`` are what slip recovery reads of it
    owner = ""
    streak = 0
    driving = False
    driving_since = inf
    wins = {name: 0 for name, _ in layers.values()}
    k = 0  # control iterations

    for n in range(1, total_steps + 1):
        step()
        now = n * dt
        if n % range_every == 0:
            rng_m = range_cal(read(range_name))
            limit = clear if avoid is not None else threshold
            near_l = rng_m[left_i[0]] if len(left_i) == 1 else min([rng_m[i] for i in left_i])
            near_r = rng_m[right_i[0]] if len(right_i) == 1 else min([rng_m[i] for i in right_i])
            if near_l >= limit and near_r >= limit:
                if avoid is not None:  # clear: keep turning for turn_past_s, then give back
                    clear_since = min(clear_since, now)
                    if now - clear_since >= turn_past_s - 1e-9:
                        avoid, clear_since = None, inf
            else:
                clear_since = inf
                if avoid is None:  # turn away from the nearer side
                    avoid = away_from_left if near_l <= near_r else away_from_right
        if n % light_every == 0:
            light = light_cal(read(light_name))
            brightest = max(light)
            if brightest <= ambient or brightest - min(light) < contrast:
                seek = None
            else:
                i = light.index(brightest)
                seek = seek_moves[i] if i < len(seek_moves) else None
        if n % encoder_every == 0:
            ticks = read(encoder_name)[0]
        # Slip recovery's timer, on its own instants (a timer between two physics steps is
        # handled at the next one, after its readings: the one approximation here).
        while slip_due < now + INSTANT_S:
            at = slip_due
            if slip is None:  # poll the encoder: stuck while driving -> spin / arc back
                moved = abs(ticks - last_ticks)
                last_ticks = ticks
                if moved >= min_ticks or not (driving and at - driving_since >= poll_s):
                    slip_due = at + poll_s
                else:
                    stuck += 1
                    if at - last_stuck <= recent_s:
                        slip, slip_due = slip_back, at + slip_back_s
                    else:
                        slip, slip_due = slip_spin, at + slip_spin_s
            else:  # the recovery is over
                slip = None
                last_stuck = at
                last_ticks = ticks
                slip_due = at + poll_s
        if n % control_every:
            continue
        # one control iteration, after everything else due at this instant
        k += 1
        now = k * control_period
        # random walk: forward for a random time, then spin for a random time
        while walk_due < now + INSTANT_S:
            if walk_forward:
                walk = spin_moves[walk_rng.randrange(len(spin_moves))]
                walk_due += walk_rng.uniform(*spin_s)
            else:
                walk = forward_move
                walk_due += walk_rng.uniform(*forward_s)
            walk_forward = not walk_forward
        # arbitration, top-down
        if avoid is not None:
            winner, move = avoid_name, avoid
        elif slip is not None:
            winner, move = slip_name, slip
        elif seek is not None:
            winner, move = seek_name, seek
        else:
            winner, move = walk_name, walk
        wins[winner] += 1
        # motor control: the move's powers, the driving flag, the duty rule
        if winner == owner:
            streak += 1
        else:
            owner, streak = winner, 1
        left, right = moves[move]
        driving = left > 0.0 and right > 0.0
        if not driving:
            driving_since = inf
        elif driving_since == inf:
            driving_since = now
        off = off_every.get(winner)
        if off is not None and streak % off == 0:
            set_wheels(0.0, 0.0)
        else:
            set_wheels(left, right)

    wall = time.perf_counter() - t0
    return wall, Outcome(
        sim_s=world.time_s,
        bulbs_reached=world.lamps_reached,
        bucket_contacts=world.bucket_touches,
        stuck=stuck,
        wins=wins,
        pose=world.pose,
    )


# --------------------------------------------------------------------------------------
# memory, profile, report
# --------------------------------------------------------------------------------------

Runner = Callable[[RobotConfig, ArenaConfig, float, int], tuple[float, Outcome]]


def peak_traced(run: Runner, config: RobotConfig, arena: ArenaConfig, d: float, seed: int) -> int:
    """tracemalloc's peak (bytes) over one run: building it and running it."""
    gc.collect()
    tracemalloc.start()
    try:
        run(config, arena, d, seed)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak


def maxrss_mib() -> float:
    """This process's peak resident set size (Linux reports KiB, macOS bytes)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / MIB if sys.platform == "darwin" else rss / 1024.0


def profile_framework(
    config: RobotConfig, arena: ArenaConfig, duration_s: float, seed: int, top: int
) -> str:
    session = build_framework(config, arena, seed, duration_s)
    prof = cProfile.Profile()
    prof.enable()
    session.run_sync()
    prof.disable()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf)
    stats.sort_stats("tottime").print_stats(top)
    return buf.getvalue()


def sanity_of(o: Outcome) -> str:
    x, y, h = o.pose
    return (
        f"bulbs reached {o.bulbs_reached}, bucket contacts {o.bucket_contacts}, stuck {o.stuck},"
        f" final pose ({x:.3f}, {y:.3f}, {h:.3f})"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=600.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each; the best counts")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--strict", action="store_true", help="exit 1 when a goal is not met")
    ap.add_argument(
        "--profile", action="store_true", help="also print a cProfile of one framework run"
    )
    args = ap.parse_args(argv)
    duration, repeats, seed = args.duration, max(1, args.repeats), args.seed
    if not duration > 0:
        ap.error("--duration must be positive")

    config, arena = load_config()
    rates = ", ".join(f"{name} {cfg.rate_hz:g} Hz" for name, cfg in config.sensors.items())
    print(
        f"sim speed: {config.robot} in arena '{arena.name}' ({ARENA_FILE.relative_to(REPO)}),"
        f" {duration:g} s simulated, physics {1.0 / PHYSICS_DT_S:g} Hz,"
        f" control {config.motor.rate_hz:g} Hz, sensors {rates}"
    )
    print(
        f"python {platform.python_version()} ({platform.python_implementation()}), "
        f"pymunk {version('pymunk')}, {platform.machine()}; seed {seed}, best of {repeats}"
    )

    # warm-up (imports, caches, first-call costs), not timed
    warm = min(duration, max(10.0, duration / 20.0))
    run_framework(config, arena, warm, seed)
    run_flat(config, arena, warm, seed)

    runners: dict[str, Runner] = {"framework": run_framework, "flat": run_flat}
    times: dict[str, list[float]] = {k: [] for k in runners}
    outcomes: dict[str, Outcome] = {}
    for _ in range(repeats):
        for key, run in runners.items():
            wall, outcomes[key] = run(config, arena, duration, seed)
            times[key].append(wall)
    # memory: one separate, untimed run of each under tracemalloc
    peaks = {key: peak_traced(run, config, arena, duration, seed) for key, run in runners.items()}
    rss = maxrss_mib()

    fw, flat = outcomes["framework"], outcomes["flat"]
    for key, o in outcomes.items():
        if abs(o.sim_s - duration) > 1e-6:
            print(f"WARNING: the {key} run simulated {o.sim_s:g} s, not {duration:g} s")
    print(f"sanity, framework: {sanity_of(fw)}")
    print(f"sanity, flat:      {sanity_of(flat)}")
    same = fw.pose == flat.pose and fw.wins == flat.wins
    print(
        "same trajectory and control share: "
        + ("yes" if same else f"no (wins framework {fw.wins}, flat {flat.wins})")
    )
    print()
    rtf = {k: duration / min(v) for k, v in times.items()}
    for key, label in (
        ("framework", "framework (Session, SimBackend, virtual time)"),
        ("flat", "flat loop (same World, sensors, control law)"),
    ):
        runs = " ".join(f"{t:.3f}" for t in times[key])
        print(
            f"  {label:<46} {rtf[key]:8.0f} sim s/wall s   best {min(times[key]):.3f} s"
            f" (runs: {runs})   tracemalloc peak {peaks[key] / MIB:6.2f} MiB"
        )
    print(
        f"  process ru_maxrss (whole process: both runs, warm-ups, harness): {rss:.1f} MiB;"
        " tracemalloc peaks are separate untimed runs (Python allocations, not chipmunk's)"
    )
    ratio = rtf["framework"] / rtf["flat"]
    met_ratio = ratio >= GOAL_RATIO
    met_rtf = rtf["framework"] >= GOAL_RTF
    print()
    print(
        f"framework RTF / flat RTF = {ratio:.3f}  (goal >= {GOAL_RATIO}): "
        f"{'met' if met_ratio else 'NOT MET'}"
    )
    print(
        f"framework RTF            = {rtf['framework']:.0f}x  (goal >= {GOAL_RTF:g}x real time"
        f" at the {1.0 / PHYSICS_DT_S:g} Hz step): {'met' if met_rtf else 'NOT MET'}"
    )
    if args.profile:
        print()
        print(profile_framework(config, arena, duration, seed, 30))
    summary = {
        "duration_s": duration,
        "seed": seed,
        "framework_rtf": round(rtf["framework"], 1),
        "flat_rtf": round(rtf["flat"], 1),
        "ratio": round(ratio, 4),
        "framework_peak_mib": round(peaks["framework"] / MIB, 3),
        "flat_peak_mib": round(peaks["flat"] / MIB, 3),
        "maxrss_mib": round(rss, 1),
        "framework_bulbs": fw.bulbs_reached,
        "flat_bulbs": flat.bulbs_reached,
        "framework_bucket_contacts": fw.bucket_contacts,
        "flat_bucket_contacts": flat.bucket_contacts,
        "same_trajectory": same,
        "goal_ratio_met": met_ratio,
        "goal_rtf_met": met_rtf,
    }
    print(json.dumps(summary))
    sys.stdout.flush()
    return 1 if args.strict and not (met_ratio and met_rtf) else 0


if __name__ == "__main__":
    sys.exit(main())
