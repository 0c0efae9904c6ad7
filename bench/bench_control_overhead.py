"""Control overhead: one control iteration of a robot4-shaped stack, three ways, one run.

The stack is robot4's as first tuned (``bench/robot4_fixed.yaml``): bucket avoidance >
slip recovery > goal seeking > random walk, the goal-seeking duty rule, with the light, range
and encoder sensors all updating at the control rate (20 Hz). It is measured as:

* **subsume**: ``Runtime`` on the ``FakeBackend`` in virtual time. Per-iteration cost is
  the wall time of ``run_virtual(runtime.run(duration))`` divided by the iterations: the
  backend publishing, every behaviour task waking, arbitration, motor control, all of it.
* **py_trees**: a ``Selector`` (memory=False) of four condition+action children doing the
  same logic, the sensor values written to the blackboard, ``BehaviourTree.tick()`` once per
  iteration, then the same duty rule applied to the winning move.
* **flat**: a hand-written loop: read the three sensors, evaluate the four layers top-down,
  pick the move, apply the duty rule, produce the powers.

All three read the same scripted sensor functions, which drive every branch (bright light
sweeping across the sensors, light without contrast, buckets left, right and in the
hysteresis band, a stalled encoder that makes slip recovery spin and then arc back).
Each is timed best of ``--repeats`` runs, interleaved, after a warm-up.

With ``--breakdown`` it also times subsume with its control iteration cut down (motor
control's command, the motor write and the ``motor`` signal only; then the winner's powers
written to the motors only): what the control iteration's own work costs, for information.

    python bench/bench_control_overhead.py [--iterations N] [--repeats R] [--profile]
        [--breakdown]
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import gc
import io
import json
import math
import platform
import pstats
import sys
import time
from collections import Counter
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Access, Status

from subsume.backends.fake import FakeBackend
from subsume.core.behaviour import derive_rng
from subsume.core.files import load_robot
from subsume.core.result import RunResult
from subsume.core.runtime import Runtime
from subsume.core.vtime import VirtualTimeLoop, run_virtual
from subsume.schema.robot import RobotConfig

REPO = Path(__file__).resolve().parent.parent
#: robot4 as first tuned: the control law the flat loop writes out by hand (see the file).
ROBOT_FILE = REPO / "bench" / "robot4_fixed.yaml"

GOAL_PY_TREES = 0.5  # subsume / py_trees must be at most this
GOAL_FLAT = 4.0  # subsume / flat must be at most this

Powers = tuple[float, float]

# --------------------------------------------------------------------------------------
# The scripted sensors, shared by all three. A 10 s cycle (200 iterations at 20 Hz):
#   2.1-2.5 s  bucket near on the left        -> spin_right
#   2.5-2.8 s  left at 0.40 (between 0.35 and clear 0.45): keeps spinning (hysteresis)
#   3.5-5.5 s  a bulb, brightest sensor sweeping 0..3 every 0.5 s -> goal seeking, duty
#   5.5-6.0 s  every sensor bright but no contrast: ambient, goal seeking releases
#   6.2-6.6 s  bucket near on the right       -> spin_left
#   7.0-9.5 s  encoder stalled: slip recovery spins, then (stuck again) arcs back
#   8.1-8.4 s  both rangefinders near, over the recovery -> spin_right
# Bucket avoidance keeps turning 0.3 s (turn_past_s) after the beams clear. Buckets appear
# off the 0.5 s grid of slip recovery's polls: a py_trees Selector does not tick a layer
# below the winner, so a poll on the very tick a bucket appears would differ (subsume's
# suppressed layers keep running); off the grid, all three give the same motor output.
# --------------------------------------------------------------------------------------

CYCLE_S = 10.0
AMBIENT: tuple[float, ...] = (0.10, 0.12, 0.11, 0.10)
NO_CONTRAST: tuple[float, ...] = (0.50, 0.51, 0.50, 0.50)
BULB: tuple[tuple[float, ...], ...] = tuple(
    tuple(0.8 if j == i else 0.3 for j in range(4)) for i in range(4)
)
CLEAR: tuple[float, float] = (1.2, 1.2)
NEAR_LEFT: tuple[float, float] = (0.2, 1.2)
BAND_LEFT: tuple[float, float] = (0.4, 1.2)
NEAR_RIGHT: tuple[float, float] = (1.2, 0.25)
NEAR_BOTH: tuple[float, float] = (0.3, 0.3)
TICKS_PER_S = 40.0  # 0.1 m/s on a 400 ticks/m encoder
STALL = (7.0, 9.5)


def light_at(t: float) -> tuple[float, ...]:
    phase = t % CYCLE_S
    if 3.5 <= phase < 5.5:
        return BULB[int(phase * 2.0) % 4]
    if 5.5 <= phase < 6.0:
        return NO_CONTRAST
    return AMBIENT


def range_at(t: float) -> tuple[float, float]:
    phase = t % CYCLE_S
    if 2.1 <= phase < 2.5:
        return NEAR_LEFT
    if 2.5 <= phase < 2.8:
        return BAND_LEFT
    if 6.2 <= phase < 6.6:
        return NEAR_RIGHT
    if 8.1 <= phase < 8.4:
        return NEAR_BOTH
    return CLEAR


def encoder_at(t: float) -> int:
    cycles, phase = divmod(t, CYCLE_S)
    lo, hi = STALL
    moving = phase if phase < lo else (lo if phase < hi else phase - (hi - lo))
    return int(TICKS_PER_S * (cycles * (CYCLE_S - (hi - lo)) + moving))


SCRIPT: dict[str, Callable[[float], Any]] = {
    "light": light_at,
    "range": range_at,
    "encoder": encoder_at,
}


def bench_config() -> RobotConfig:
    """robot4 with every sensor at the control rate, on the fake backend."""
    data = load_robot(ROBOT_FILE).model_dump()
    rate = data["motor"]["rate_hz"]
    for sensor in data["sensors"].values():
        sensor["rate_hz"] = rate
    data["backend"] = {"type": "fake"}
    return RobotConfig.model_validate(data)


def params_of(config: RobotConfig) -> dict[str, dict[str, Any]]:
    """Each behaviour's validated params (defaults filled in), by behaviour name."""
    from subsume.core.registry import resolve

    return {
        b.name: resolve(b.type).Params.model_validate(b.params).model_dump()
        for b in config.behaviours
    }


# --------------------------------------------------------------------------------------
# subsume
# --------------------------------------------------------------------------------------


class _CutRuntime(Runtime):
    """subsume with its control iteration cut down, for ``--breakdown`` only: how much of a
    run the control iteration's own work is. It replaces a private method of ``Runtime``
    (``_iteration_step``, what builds the iteration), so it tracks that method's contract:
    a function of the instant that returns True to end the run.

    ``keep="output"``: what identical motor output needs (motor control's command, the motor
    write, the ``motor`` signal that slip recovery reads); no win counts, watchdog beat,
    event drain, trace or mission checks. ``keep="write"``: the winner's powers written to
    the motors, nothing else (no ``motor`` signal, so slip recovery acts differently).
    """

    def __init__(self, *args: Any, keep: str, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._keep = keep

    def _iteration_step(self) -> Callable[[float], bool]:
        pick = self.arbiter.pick
        set_motors = self.backend.set_motors
        motor = self.motor
        if self._keep == "output":
            command = motor.command
            publish = self.bus["motor"].publish

            def iterate(now: float) -> bool:
                state = command(pick(now), now)
                set_motors(state.left, state.right)
                publish(state, now)
                return False

            return iterate

        def write(now: float) -> bool:
            motor.iteration += 1  # what the run counts its iterations by
            winner = pick(now)
            if winner is None:
                set_motors(0.0, 0.0)
            else:
                left, right = winner.powers
                set_motors(left, right)
            return False

        return write


def run_subsume(
    config: RobotConfig, iterations: int, seed: int, *, cut: str | None = None
) -> tuple[float, Runtime]:
    """One timed run; with ``cut``, on :class:`_CutRuntime` keeping that much of the
    control iteration."""
    backend = FakeBackend(SCRIPT)
    runtime = (
        Runtime(config, backend, seed=seed)
        if cut is None
        else _CutRuntime(config, backend, seed=seed, keep=cut)
    )
    duration = iterations / config.motor.rate_hz
    gc.collect()
    t0 = time.perf_counter()
    result: RunResult = run_virtual(runtime.run(duration))
    wall = time.perf_counter() - t0
    if result.iterations != iterations:
        raise RuntimeError(f"subsume ran {result.iterations} iterations, not {iterations}")
    return wall, runtime


def subsume_powers(runtime: Runtime, iterations: int) -> list[Powers]:
    backend = runtime.backend
    assert isinstance(backend, FakeBackend)
    return [(left, right) for _, left, right in backend.motor_log[:iterations]]


# --------------------------------------------------------------------------------------
# flat: the whole stack as one hand-written loop
# --------------------------------------------------------------------------------------


def run_flat(config: RobotConfig, iterations: int, seed: int) -> tuple[float, list[Powers]]:
    p = params_of(config)
    avoid_p, slip_p, seek_p, walk_p = (
        p["bucket_avoidance"],
        p["slip_recovery"],
        p["goal_seeking"],
        p["random_walk"],
    )
    moves: dict[str, Powers] = {"stop": (0.0, 0.0), **config.motor.moves}
    off_every = {rule.behaviour: rule.off_every for rule in config.motor.duty}
    period = 1.0 / config.motor.rate_hz
    gc.collect()
    t0 = time.perf_counter()

    threshold, clear = avoid_p["threshold_m"], avoid_p["clear_m"]
    left_i, right_i = avoid_p["left_sensors"], avoid_p["right_sensors"]
    turn_past_s = avoid_p.get("turn_past_s", 0.0)
    spin_away_left, spin_away_right = avoid_p["spin_left_move"], avoid_p["spin_right_move"]
    slip_spin, slip_spin_s = slip_p["spin_move"], slip_p["spin_s"]
    slip_back, slip_back_s = slip_p["back_arc_move"], slip_p["back_arc_s"]
    poll_s, min_ticks, recent_s = (
        slip_p["poll_interval_s"],
        slip_p["min_ticks"],
        slip_p["recent_s"],
    )
    ambient, contrast, seek_moves = seek_p["ambient"], seek_p["contrast"], seek_p["moves"]
    walk_rng = derive_rng(seed, "random_walk")
    forward_s, spin_s, spin_moves = walk_p["forward_s"], walk_p["spin_s"], walk_p["spin_moves"]
    duty_n = off_every.get("goal_seeking", 0)

    avoid: str | None = None
    clear_since = math.inf
    slip: str | None = None
    slip_due = poll_s
    last_ticks = encoder_at(0.0)
    last_stuck = -math.inf
    walk_fwd = walk = walk_p["forward_move"]
    walk_forward = True
    walk_due = walk_rng.uniform(*forward_s)
    owner = ""
    streak = 0
    driving = False
    driving_since = math.inf
    out: list[Powers] = []
    append = out.append
    for k in range(1, iterations + 1):
        now = k * period
        light = light_at(now)
        rng = range_at(now)
        ticks = encoder_at(now)
        # bucket avoidance: threshold the two rangefinders, with hysteresis
        limit = clear if avoid is not None else threshold
        near_l = min(rng[i] for i in left_i)
        near_r = min(rng[i] for i in right_i)
        if near_l >= limit and near_r >= limit:
            if avoid is not None:  # clear: keep turning for turn_past_s, then give back
                clear_since = min(clear_since, now)
                if now - clear_since >= turn_past_s - 1e-9:
                    avoid, clear_since = None, math.inf
        else:
            clear_since = math.inf
            if avoid is None:
                avoid = spin_away_right if near_l <= near_r else spin_away_left
        # slip recovery: poll the encoder; stuck while driving -> spin, stuck again -> arc back
        if now >= slip_due:
            if slip is None:
                moved = abs(ticks - last_ticks)
                last_ticks = ticks
                if moved < min_ticks and driving and now - driving_since >= poll_s:
                    if now - last_stuck <= recent_s:
                        slip, slip_due = slip_back, now + slip_back_s
                    else:
                        slip, slip_due = slip_spin, now + slip_spin_s
                else:
                    slip_due = now + poll_s
            else:
                slip = None
                last_stuck = now
                last_ticks = ticks
                slip_due = now + poll_s
        # goal seeking: above ambient, enough contrast, the brightest sensor's move
        brightest = max(light)
        if brightest <= ambient or brightest - min(light) < contrast:
            seek = None
        else:
            i = light.index(brightest)
            seek = seek_moves[i] if i < len(seek_moves) else None
        # random walk: forward for a random time, spin for a random time
        while now >= walk_due:
            if walk_forward:
                walk = spin_moves[walk_rng.randrange(len(spin_moves))]
                walk_due += walk_rng.uniform(*spin_s)
            else:
                walk = walk_fwd
                walk_due += walk_rng.uniform(*forward_s)
            walk_forward = not walk_forward
        # arbitration, top-down
        if avoid is not None:
            winner, move = "bucket_avoidance", avoid
        elif slip is not None:
            winner, move = "slip_recovery", slip
        elif seek is not None:
            winner, move = "goal_seeking", seek
        else:
            winner, move = "random_walk", walk
        # motor control: powers, the driving flag, the duty rule
        if winner == owner:
            streak += 1
        else:
            owner, streak = winner, 1
        left, right = moves[move]
        driving = left > 0.0 and right > 0.0
        if not driving:
            driving_since = math.inf
        elif driving_since == math.inf:
            driving_since = now
        if winner == "goal_seeking" and duty_n and streak % duty_n == 0:
            append((0.0, 0.0))
        else:
            append((left, right))

    return time.perf_counter() - t0, out


# --------------------------------------------------------------------------------------
# py_trees: a Selector of four condition+action children
# --------------------------------------------------------------------------------------


class NearBucket(py_trees.behaviour.Behaviour):
    """Condition: a rangefinder sees a bucket (with hysteresis); picks the spin away."""

    def __init__(self, params: dict[str, Any]) -> None:
        super().__init__("near bucket?")
        self.p = params
        self.turning: str | None = None
        self.clear_since = math.inf
        self.bb = self.attach_blackboard_client()
        self.bb.register_key("now", access=Access.READ)
        self.bb.register_key("range", access=Access.READ)
        self.bb.register_key("avoid_move", access=Access.WRITE)

    def update(self) -> Status:
        p = self.p
        rng = self.bb.range
        limit = p["clear_m"] if self.turning is not None else p["threshold_m"]
        left = min(rng[i] for i in p["left_sensors"])
        right = min(rng[i] for i in p["right_sensors"])
        if left >= limit and right >= limit:
            if self.turning is None:
                return Status.FAILURE
            # clear: keep turning for turn_past_s, then give control back
            now = self.bb.now
            self.clear_since = min(self.clear_since, now)
            if now - self.clear_since >= p.get("turn_past_s", 0.0) - 1e-9:
                self.turning, self.clear_since = None, math.inf
                return Status.FAILURE
        else:
            self.clear_since = math.inf
            if self.turning is None:
                self.turning = p["spin_right_move"] if left <= right else p["spin_left_move"]
        self.bb.avoid_move = self.turning
        return Status.SUCCESS


class Stuck(py_trees.behaviour.Behaviour):
    """Condition: the encoder stopped while the wheels drove; true for the recovery time.

    A Selector does not tick it while bucket avoidance wins; its timer then catches up on
    the next tick, on the timer's own instants but with that tick's values.
    """

    def __init__(self, params: dict[str, Any], first_ticks: int) -> None:
        super().__init__("stuck?")
        self.p = params
        self.move: str | None = None
        self.due = params["poll_interval_s"]
        self.last_ticks = first_ticks
        self.last_stuck = -math.inf
        self.bb = self.attach_blackboard_client()
        for key in ("now", "encoder", "driving", "driving_since"):
            self.bb.register_key(key, access=Access.READ)
        self.bb.register_key("slip_move", access=Access.WRITE)

    def update(self) -> Status:
        p = self.p
        now = self.bb.now
        while now >= self.due:  # the timer's instants, caught up after being suppressed
            at = self.due
            ticks = self.bb.encoder
            if self.move is None:  # poll the encoder
                poll = p["poll_interval_s"]
                moved = abs(ticks - self.last_ticks)
                self.last_ticks = ticks
                driving = self.bb.driving and at - self.bb.driving_since >= poll
                if moved < p["min_ticks"] and driving:
                    if at - self.last_stuck <= p["recent_s"]:
                        self.move, self.due = p["back_arc_move"], at + p["back_arc_s"]
                    else:
                        self.move, self.due = p["spin_move"], at + p["spin_s"]
                else:
                    self.due = at + poll
            else:  # the recovery is over
                self.move = None
                self.last_stuck = at
                self.last_ticks = ticks
                self.due = at + p["poll_interval_s"]
        if self.move is None:
            return Status.FAILURE
        self.bb.slip_move = self.move
        return Status.SUCCESS


class SeeLight(py_trees.behaviour.Behaviour):
    """Condition: a light above ambient with enough contrast; picks the brightest's move."""

    def __init__(self, params: dict[str, Any]) -> None:
        super().__init__("light?")
        self.ambient = params["ambient"]
        self.contrast = params["contrast"]
        self.moves = params["moves"]
        self.bb = self.attach_blackboard_client()
        self.bb.register_key("light", access=Access.READ)
        self.bb.register_key("seek_move", access=Access.WRITE)

    def update(self) -> Status:
        readings = self.bb.light
        brightest = max(readings)
        if brightest <= self.ambient or brightest - min(readings) < self.contrast:
            return Status.FAILURE
        index = readings.index(brightest)
        if index >= len(self.moves):
            return Status.FAILURE
        self.bb.seek_move = self.moves[index]
        return Status.SUCCESS


class WalkTimer(py_trees.behaviour.Behaviour):
    """Condition (always true): forward for a random time, then spin for a random time."""

    def __init__(self, params: dict[str, Any], seed: int) -> None:
        super().__init__("walk timer")
        self.p = params
        self.rng = derive_rng(seed, "random_walk")
        self.move = params["forward_move"]
        self.forward = True
        self.due = self.rng.uniform(*params["forward_s"])
        self.bb = self.attach_blackboard_client()
        self.bb.register_key("now", access=Access.READ)
        self.bb.register_key("walk_move", access=Access.WRITE)

    def update(self) -> Status:
        now = self.bb.now
        p = self.p
        while now >= self.due:
            if self.forward:
                self.move = p["spin_moves"][self.rng.randrange(len(p["spin_moves"]))]
                self.due += self.rng.uniform(*p["spin_s"])
            else:
                self.move = p["forward_move"]
                self.due += self.rng.uniform(*p["forward_s"])
            self.forward = not self.forward
        self.bb.walk_move = self.move
        return Status.SUCCESS


class Drive(py_trees.behaviour.Behaviour):
    """Action: command the move its condition chose, on behalf of its layer."""

    def __init__(self, layer: str, key: str) -> None:
        super().__init__(f"drive ({layer})")
        self.layer = layer
        self.key = key
        self.bb = self.attach_blackboard_client()
        self.bb.register_key(key, access=Access.READ)
        self.bb.register_key("command", access=Access.WRITE)

    def update(self) -> Status:
        self.bb.command = (self.layer, self.bb.get(self.key))
        return Status.RUNNING


class DutyMotor:
    """Motor control after the tree: the move's powers, the driving flag, the duty rule."""

    def __init__(self, config: RobotConfig) -> None:
        self.moves: dict[str, Powers] = {"stop": (0.0, 0.0), **config.motor.moves}
        self.off_every = {rule.behaviour: rule.off_every for rule in config.motor.duty}
        self.owner = ""
        self.streak = 0
        self.driving = False
        self.driving_since = math.inf

    def command(self, winner: str, move: str, now: float) -> Powers:
        if winner == self.owner:
            self.streak += 1
        else:
            self.owner, self.streak = winner, 1
        left, right = self.moves[move]
        self.driving = left > 0.0 and right > 0.0
        if not self.driving:
            self.driving_since = math.inf
        elif self.driving_since == math.inf:
            self.driving_since = now
        n = self.off_every.get(winner)
        if n is not None and self.streak % n == 0:
            return (0.0, 0.0)
        return (left, right)


def build_tree(config: RobotConfig, seed: int) -> py_trees.trees.BehaviourTree:
    py_trees.blackboard.Blackboard.clear()
    p = params_of(config)
    Sequence = py_trees.composites.Sequence
    root = py_trees.composites.Selector(
        "robot4",
        memory=False,
        children=[
            Sequence(
                "bucket_avoidance",
                memory=False,
                children=[
                    NearBucket(p["bucket_avoidance"]),
                    Drive("bucket_avoidance", "avoid_move"),
                ],
            ),
            Sequence(
                "slip_recovery",
                memory=False,
                children=[
                    Stuck(p["slip_recovery"], encoder_at(0.0)),
                    Drive("slip_recovery", "slip_move"),
                ],
            ),
            Sequence(
                "goal_seeking",
                memory=False,
                children=[SeeLight(p["goal_seeking"]), Drive("goal_seeking", "seek_move")],
            ),
            Sequence(
                "random_walk",
                memory=False,
                children=[WalkTimer(p["random_walk"], seed), Drive("random_walk", "walk_move")],
            ),
        ],
    )
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup()
    return tree


def run_py_trees(
    config: RobotConfig, iterations: int, seed: int, *, tick_once: bool = False
) -> tuple[float, list[Powers]]:
    tree = build_tree(config, seed)
    motor = DutyMotor(config)
    io_ = py_trees.blackboard.Client(name="robot io")
    for key in ("now", "light", "range", "encoder", "driving", "driving_since"):
        io_.register_key(key, access=Access.WRITE)
    io_.register_key("command", access=Access.READ)
    io_.driving, io_.driving_since = False, math.inf
    tick = tree.root.tick_once if tick_once else tree.tick
    period = 1.0 / config.motor.rate_hz
    out: list[Powers] = []
    gc.collect()
    t0 = time.perf_counter()
    for k in range(1, iterations + 1):
        now = k * period
        io_.now = now
        io_.light = light_at(now)
        io_.range = range_at(now)
        io_.encoder = encoder_at(now)
        tick()
        winner, move = io_.command
        out.append(motor.command(winner, move, now))
        io_.driving, io_.driving_since = motor.driving, motor.driving_since
    return time.perf_counter() - t0, out


# --------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------


def agreement(a: list[Powers], b: list[Powers]) -> float:
    n = min(len(a), len(b))
    return sum(1 for x, y in zip(a, b, strict=False) if x == y) / max(n, 1)


class _FloorStepper:
    """Each control instant, resolves one future per waiting task: the readings' wake-ups."""

    def __init__(self, loop: VirtualTimeLoop, period_s: float, waiters: int) -> None:
        self.loop, self.period_s = loop, period_s
        self.k = 0
        self.futures: list[asyncio.Future[None] | None] = [None] * waiters

    def next_event_time(self) -> float:
        return self.k * self.period_s

    def advance_to(self, t: float) -> None:
        self.k += 1
        for i, fut in enumerate(self.futures):
            if fut is not None:
                self.futures[i] = None
                fut.set_result(None)


def run_floor(config: RobotConfig, iterations: int) -> float:
    """The bare cost of an iteration with two behaviour tasks and no work, on the same loop.

    robot4's stack wakes two tasks per iteration (goal seeking on the light, bucket
    avoidance on the range readings); here a stepper wakes two tasks that do nothing but
    await again, and the control iteration is an empty last callback. Any design that keeps
    one asyncio task per behaviour pays this, plus the work itself (the flat loop).
    """
    period = 1.0 / config.motor.rate_hz
    loop = VirtualTimeLoop()
    stepper = _FloorStepper(loop, period, 2)
    loop.set_stepper(stepper)

    futures = stepper.futures

    async def behaviour(i: int) -> None:
        while True:  # as a behaviour awaits a reading (Signal.next makes the future so)
            fut = futures[i] = asyncio.Future(loop=loop)
            await fut

    done = loop.create_future()
    count = 0

    def tick() -> None:
        nonlocal count
        count += 1
        if count >= iterations:
            done.set_result(None)
        else:
            loop.call_last_at((count + 1) * period, tick)

    tasks = [loop.create_task(behaviour(i)) for i in range(2)]
    loop.call_last_at(period, tick)
    gc.collect()
    t0 = time.perf_counter()
    loop.run_until_complete(done)
    wall = time.perf_counter() - t0
    for task in tasks:
        task.cancel()
    loop.run_until_complete(asyncio.gather(*tasks, return_exceptions=True))
    loop.close()
    return wall


def coverage(runtime: Runtime) -> tuple[str, list[str]]:
    """A line on which branches the subsume run went through, and the ones it missed."""
    events = runtime.events
    stuck = [e for e in events if e.kind == "stuck"]
    repeats = sum(1 for e in stuck if e.data.get("repeat"))
    backend = runtime.backend
    assert isinstance(backend, FakeBackend)
    log = backend.motor_log[: runtime.motor.iteration]
    name_of = {powers: name for name, powers in runtime.motor.moves.items() if name != "stop"}
    moves = Counter(name_of.get((left, right), "off") for _, left, right in log)
    gated = moves.pop("off", 0)  # robot4's stack always proposes: (0, 0) is the duty rule
    wins = {k: v for k, v in runtime.wins.items() if k != "none"}
    missing = [name for name, n in wins.items() if n == 0]
    if not stuck or not repeats or repeats == len(stuck):
        missing.append("slip spin + back arc")
    if not gated:
        missing.append("duty gating")
    line = (
        "wins "
        + ", ".join(f"{k}={v}" for k, v in wins.items())
        + f"; stuck {len(stuck)} ({repeats} repeat -> back arc); duty-gated {gated}; moves "
        + ", ".join(f"{k}={v}" for k, v in sorted(moves.items()))
    )
    return line, missing


def profile_subsume(config: RobotConfig, iterations: int, seed: int, top: int) -> str:
    backend = FakeBackend(SCRIPT)
    runtime = Runtime(config, backend, seed=seed)
    prof = cProfile.Profile()
    prof.enable()
    run_virtual(runtime.run(iterations / config.motor.rate_hz))
    prof.disable()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf)
    stats.sort_stats("tottime").print_stats(top)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--iterations", type=int, default=20_000, help="control iterations per run")
    ap.add_argument("--repeats", type=int, default=5, help="runs of each; the best counts")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--strict", action="store_true", help="exit 1 when a goal is not met")
    ap.add_argument(
        "--profile", action="store_true", help="also print a cProfile of one subsume run"
    )
    ap.add_argument(
        "--breakdown",
        action="store_true",
        help="also time subsume with its control iteration cut down (for information)",
    )
    args = ap.parse_args(argv)
    n, repeats, seed = args.iterations, max(1, args.repeats), args.seed

    config = bench_config()
    rate = config.motor.rate_hz
    print(
        f"control overhead: robot4-shaped stack, 4 behaviours, sensors and control at {rate:g} Hz"
    )
    print(
        f"python {platform.python_version()} ({platform.python_implementation()}), "
        f"py_trees {version('py_trees')}, {platform.machine()}; "
        f"{n} iterations per run, best of {repeats}"
    )

    # warm-up (imports, caches, first-call costs), not timed
    warm = max(200, n // 20)
    run_subsume(config, warm, seed)
    run_py_trees(config, warm, seed)
    run_py_trees(config, warm, seed, tick_once=True)
    run_flat(config, warm, seed)
    run_floor(config, warm)
    cuts = ("output", "write") if args.breakdown else ()
    for keep in cuts:
        run_subsume(config, warm, seed, cut=keep)

    times: dict[str, list[float]] = {
        "subsume": [],
        "py_trees": [],
        "tick_once": [],
        "flat": [],
        "floor": [],
        **{f"cut_{keep}": [] for keep in cuts},
    }
    cut_runtimes: dict[str, Runtime] = {}
    runtime: Runtime | None = None
    ref: dict[str, list[Powers]] = {}
    for _ in range(repeats):
        wall, runtime = run_subsume(config, n, seed)
        times["subsume"].append(wall)
        wall, ref["py_trees"] = run_py_trees(config, n, seed)
        times["py_trees"].append(wall)
        wall, ref["tick_once"] = run_py_trees(config, n, seed, tick_once=True)
        times["tick_once"].append(wall)
        wall, ref["flat"] = run_flat(config, n, seed)
        times["flat"].append(wall)
        times["floor"].append(run_floor(config, n))
        for keep in cuts:
            wall, cut_runtimes[keep] = run_subsume(config, n, seed, cut=keep)
            times[f"cut_{keep}"].append(wall)
    assert runtime is not None

    us = {k: min(v) / n * 1e6 for k, v in times.items()}
    powers = subsume_powers(runtime, n)
    line, missing = coverage(runtime)
    print(f"branches (subsume run): {line}")
    if missing:
        print(f"WARNING: branches not exercised: {', '.join(missing)} (more --iterations?)")
    same = ", ".join(
        f"{k} {agreement(powers, ref[k]):.2%}" for k in ("flat", "py_trees", "tick_once")
    )
    print(f"same motor output as subsume, share of iterations: {same}")
    print()
    for key, label in (
        ("subsume", "subsume (Runtime, FakeBackend, virtual time)"),
        ("py_trees", "py_trees (Selector, BehaviourTree.tick)"),
        ("tick_once", "py_trees (Selector, root.tick_once), info"),
        ("flat", "flat Python loop"),
        ("floor", "floor: 2 tasks woken, no work, info"),
    ):
        runs = " ".join(f"{t / n * 1e6:.2f}" for t in times[key])
        print(f"  {label:<46} {us[key]:8.2f} us/iteration   (runs: {runs})")
    ratio_pt = us["subsume"] / us["py_trees"]
    ratio_flat = us["subsume"] / us["flat"]
    met_pt = ratio_pt <= GOAL_PY_TREES
    met_flat = ratio_flat <= GOAL_FLAT
    print()
    print(
        f"subsume/py_trees = {ratio_pt:.3f}  (goal <= {GOAL_PY_TREES}): "
        f"{'met' if met_pt else 'NOT MET'}"
    )
    print(
        f"subsume/flat     = {ratio_flat:.3f}  (goal <= {GOAL_FLAT}): "
        f"{'met' if met_flat else 'NOT MET'}"
    )
    floor = us["floor"] / us["flat"]
    print(
        f"floor/flat       = {floor:.3f}  (waking two tasks per iteration, no work);"
        f" floor + flat = {floor + 1.0:.3f} x flat: the least a design with one task per"
        " behaviour can cost"
    )
    if cuts:
        print()
        print("breakdown (for information): subsume with its control iteration cut down")
        for keep, label in (
            ("output", "command, motor write, motor signal only"),
            ("write", "the winner's powers to the motors only"),
        ):
            cut = us[f"cut_{keep}"]
            same_cut = agreement(powers, subsume_powers(cut_runtimes[keep], n))
            print(
                f"  {label:<46} {cut:8.2f} us/iteration   = {cut / us['flat']:.3f} x flat;"
                f" {us['subsume'] - cut:.2f} us less than the full one;"
                f" same motor output {same_cut:.2%}"
            )
    if args.profile:
        print()
        print(profile_subsume(config, n, seed, 30))
    summary = {
        "subsume_us": round(us["subsume"], 3),
        "py_trees_us": round(us["py_trees"], 3),
        "flat_us": round(us["flat"], 3),
        "ratio_py_trees": round(ratio_pt, 4),
        "ratio_flat": round(ratio_flat, 4),
        "floor_us": round(us["floor"], 3),
        "ratio_floor_flat": round(floor, 4),
        **{f"cut_{keep}_us": round(us[f"cut_{keep}"], 3) for keep in cuts},
    }
    print(json.dumps(summary))
    sys.stdout.flush()
    return 1 if args.strict and not (met_pt and met_flat) else 0


if __name__ == "__main__":
    sys.exit(main())
