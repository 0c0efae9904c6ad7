"""Slip recovery: notice that the robot is stuck and get it unstuck.

Seed, 2.3: the robot is stuck when its powered wheels drive forward and yet the passive
wheel does not turn. At regular intervals the encoder is polled; if it moved less than a
threshold while the wheels were driving, the behaviour becomes active. If the robot has
not been stuck in recent history it spins in place for a fixed time; if it has, the last
recovery was not enough and it arcs backwards away from the obstacle.

"Away from the obstacle" needs a side. With ``spin_away`` and ``back_arc_away`` given, the
side is judged from what the robot knows, in this order:

1. the move it was making when it stalled: arcing left (right wheel faster), it drove
   into something on its left; arcing right, on its right;
2. the side on which its rangefinders (the optional ``range`` input) last saw something
   nearer than ``seen_m``, within ``seen_within_s``: every reading counts, those taken
   while a recovery turns the beams past what stands around the robot too;
3. otherwise, the side it turned away from last time.

A robot stuck again and again in the same place (each time within ``recent_s`` of the
last recovery and ``same_place_m`` of travel) is in a cycle: from the second repeat on it
takes the other side from last time, and after the back arc it spins away for
``cycle_spin_s``, so that it leaves in a new direction rather than repeat the move that
did not free it. (Spinning, not a longer back arc: a round body spinning in place sweeps
nothing new, while a long blind back arc finds the buckets behind it.) The ``stuck`` event
says which side was judged and how long the cycle is.
"""

from __future__ import annotations

import asyncio
import math
import operator
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal

from pydantic import BaseModel, Field, model_validator

from subsume.core.behaviour import (
    DISTANCES,
    Behaviour,
    Moment,
    SignalInfo,
    expect_indices,
    expect_kind,
    expect_unit,
)
from subsume.core.motor import MotorState
from subsume.core.registry import register
from subsume.core.signals import Signal
from subsume.schema.base import StrictModel
from subsume.text import plural

Side = Literal["left", "right"]
_OTHER: dict[Side, Side] = {"left": "right", "right": "left"}


class SlipRecoveryParams(StrictModel):
    # A floor of 1 ms: the encoder reports at tens of hertz, and a poll far below the float
    # resolution of the run's clock would spin without letting virtual time advance.
    poll_interval_s: float = Field(0.5, ge=0.001, description="how often the encoder is checked")
    min_ticks: int = Field(
        4, ge=1, description="fewer ticks than this in one interval means not moving"
    )
    spin_s: float = Field(1.0, gt=0, description="how long the first recovery spins")
    spin_move: str = "spin_left"
    back_arc_s: float = Field(1.5, gt=0, description="how long a repeated recovery arcs back")
    back_arc_move: str = "back_arc_left"
    recent_s: float = Field(
        6.0, gt=0, description="stuck again within this long after a recovery: arc backwards"
    )
    spin_away: dict[Side, str] | None = Field(
        None,
        description="the spin away from an obstacle on each side ({left: spin_right, right:"
        " spin_left}); without it every first recovery is spin_move",
    )
    back_arc_away: dict[Side, str] | None = Field(
        None,
        description="the back arc away from an obstacle on each side ({left: back_arc_left,"
        " right: back_arc_right}); without it every repeated recovery is back_arc_move",
    )
    left_sensors: list[int] = Field(
        default_factory=lambda: [0], description="range input: indices on the left side"
    )
    right_sensors: list[int] = Field(
        default_factory=lambda: [1], description="range input: indices on the right side"
    )
    seen_m: float = Field(0.6, gt=0, description="a range reading nearer than this saw something")
    seen_within_s: float = Field(
        3.0, gt=0, description="a sighting older than this says nothing about the side"
    )
    same_place_m: float = Field(
        0.3, ge=0, description="stuck again within this much travel: the same place"
    )
    ticks_per_m: float = Field(
        400.0, gt=0, description="encoder ticks per metre (for same_place_m)"
    )
    cycle_spin_s: float = Field(
        1.0,
        ge=0,
        description="in a cycle, spin away this long after the back arc (a round body"
        " spinning in place sweeps nothing new), seconds",
    )

    @model_validator(mode="after")
    def _both_sides(self) -> SlipRecoveryParams:
        for name in ("spin_away", "back_arc_away"):
            moves = getattr(self, name)
            if moves is not None and set(moves) != {"left", "right"}:
                raise ValueError(f"{name} needs a move for each side: {{left: ..., right: ...}}")
        return self


@register("slip_recovery")
class SlipRecovery(Behaviour):
    """Bound to the passive-wheel encoder and to the motor controller's own output."""

    Params = SlipRecoveryParams
    INPUTS = ("encoder", "drive")
    OPTIONAL_INPUTS = ("range",)
    MOVE_FIELDS = ("spin_move", "back_arc_move", "spin_away", "back_arc_away")

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        problems = [
            *expect_kind("encoder", inputs, "wheel_encoder"),
            *expect_kind("drive", inputs, "motor"),
        ]
        if "range" in inputs:
            range_problems = expect_unit("range", inputs, "m", DISTANCES)
            if not range_problems:
                indices = [
                    (("params", field, j), index)
                    for field in ("left_sensors", "right_sensors")
                    for j, index in enumerate(getattr(params, field, []))
                ]
                range_problems = expect_indices("range", inputs, indices, "rangefinders")
            problems.extend(range_problems)
        return problems

    def setup(self) -> None:
        p: SlipRecoveryParams = self.params  # type: ignore[assignment]
        self._p = p
        #: The side of the last sighting and when it was, from the range input.
        self._seen: tuple[Side, float] | None = None
        #: The side the last recovery turned away from.
        self._last_side: Side = "right" if p.spin_away is None else "left"
        # Looked at for every range reading: the input and each side's nearest, made once.
        self._range = self.inputs.get("range")
        self._nearest_left = _nearest(p.left_sensors)
        self._nearest_right = _nearest(p.right_sensors)

    def stalled_side(self, state: MotorState) -> Side | None:
        """The side the stalled move was turning to, or None for straight (or gated)."""
        if state.right > state.left + 1e-9:
            return "left"
        if state.left > state.right + 1e-9:
            return "right"
        return None

    def look(self, now: float) -> None:
        """Remember on which side the rangefinders see something near."""
        rng = self._range
        if rng is None or now - rng.stamp > rng.stale_after_s:  # rng.is_stale(now), inline
            return
        readings = rng.value
        left = self._nearest_left(readings)
        right = self._nearest_right(readings)
        if min(left, right) < self._p.seen_m:
            self._seen = ("left" if left <= right else "right", now)

    def side(self, state: MotorState, now: float, flip: bool) -> Side:
        """Where the obstacle is: the stalled move, then a recent sighting, then last time.

        With ``flip`` (a cycle: stuck yet again in the same place) the other side from last
        time, since that one did not free it.
        """
        if flip:
            return _OTHER[self._last_side]
        side = self.stalled_side(state)
        if side is None and self._seen is not None and now - self._seen[1] <= self._p.seen_within_s:
            side = self._seen[0]
        return side if side is not None else self._last_side

    async def _pause(self, seconds: float) -> None:
        """Wait ``seconds``, remembering every range sighting meanwhile.

        A spin or a back arc turns the beams past what stands around the robot; sampling
        them only at polls would miss exactly the sightings a next back arc needs.
        """
        rng = self.inputs.get("range")
        if rng is None:
            await asyncio.sleep(seconds)
            return
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        while (left := end - loop.time()) > 1e-9:
            watch = _Watch(self, rng, loop, end, left)
            try:
                await watch.woke
            finally:
                seen = watch.close()
            if seen:
                self.look(loop.time())

    async def run(self) -> None:
        p = self._p
        encoder, drive = self.inputs.encoder, self.inputs.drive
        loop = asyncio.get_running_loop()
        last_stuck = -math.inf
        last_ticks = encoder.value
        stuck_at_ticks: int | None = None
        cycle = 0
        while True:
            await self._pause(p.poll_interval_s)
            now = loop.time()
            ticks = encoder.value
            moved = abs(ticks - last_ticks)
            last_ticks = ticks
            state: MotorState = drive.value
            # The wheels must have been driving for the whole interval: right after a
            # spin the passive wheel has had no chance to turn yet.
            driving = state.driving and now - state.driving_since >= p.poll_interval_s
            if moved >= p.min_ticks or not driving or encoder.is_stale(now):
                continue
            repeat = now - last_stuck <= p.recent_s
            same_place = (
                repeat
                and stuck_at_ticks is not None
                and abs(ticks - stuck_at_ticks) <= p.same_place_m * p.ticks_per_m
            )
            # Repeats in the same place in a row: from the second one on, a cycle.
            cycle = cycle + 1 if same_place else 0
            side = self.side(state, now, flip=cycle >= 2)
            self.emit("stuck", repeat=repeat, ticks=moved, side=side, cycle=cycle)
            spin = p.spin_move if p.spin_away is None else p.spin_away[side]
            if repeat:
                self.propose(p.back_arc_move if p.back_arc_away is None else p.back_arc_away[side])
                await self._pause(p.back_arc_s)
                if cycle >= 2 and p.cycle_spin_s > 0:
                    self.propose(spin)
                    await self._pause(p.cycle_spin_s)
            else:
                self.propose(spin)
                await self._pause(p.spin_s)
            self._last_side = side
            self.release()
            last_stuck = loop.time()
            last_ticks = encoder.value
            stuck_at_ticks = last_ticks

    @classmethod
    def explain(cls, params: BaseModel, moment: Moment) -> str:
        assert isinstance(params, SlipRecoveryParams)
        ticks = moment.inputs.get("encoder")
        prefix = "" if ticks is None else f"encoder {plural(ticks, 'tick')}; "
        stuck = [(t, data) for t, kind, data in moment.events if kind == "stuck"]
        if not stuck:
            return f"{prefix}not stuck so far (polls every {params.poll_interval_s:g} s)"
        t, data = stuck[-1]
        how = "arcing back (stuck again soon after)" if data.get("repeat") else "spinning"
        side = data.get("side")
        if side is not None:
            how += f" away from an obstacle on the {side}"
            if data.get("cycle", 0) >= 2:
                how += f" (stuck {data['cycle']} times in a row here: a cycle, so the other side)"
        if moment.proposal is not None:
            at = data.get("ticks")
            counted = plural(at, "tick") if isinstance(at, int) else f"{at} ticks"
            return f"{prefix}stuck at {t:g} s ({counted}): {how}"
        return f"{prefix}last stuck at {t:g} s; that recovery is over"


def _nearest(indices: list[int]) -> Callable[[Sequence[float]], float]:
    """The least of the readings at ``indices``."""
    if len(indices) == 1:
        return operator.itemgetter(indices[0])
    if not indices:
        return lambda readings: min(readings[i] for i in indices)  # raises, as it did
    get = operator.itemgetter(*indices)
    return lambda readings: min(get(readings))


def _timed_out(watch: _Watch) -> None:
    watch.timed_out()


class _Watch:
    """One stretch of :meth:`SlipRecovery._pause`: its timer, and every range reading
    looked at in callbacks while it runs, not by waking the behaviour's task for each.

    What the task used to do, ``asyncio.wait((rng.next(),), timeout=left)`` in a loop, is
    kept step for step in the loop's own terms, so that runs stay the same to the byte: a
    reading's callback cancels the timer (as ``asyncio.wait``'s did), and one callback later,
    where the woken task used to run, the reading is looked at, a timer is set for what is
    left and the next reading is awaited; a reading within 1e-9 s of the end, or the timer,
    wakes the task, as before.
    """

    __slots__ = ("_end", "_fut", "_loop", "_owner", "_rearming", "_rng", "_timer", "woke")

    def __init__(
        self,
        owner: SlipRecovery,
        rng: Signal[Any],
        loop: asyncio.AbstractEventLoop,
        end: float,
        left: float,
    ) -> None:
        self._owner, self._rng, self._loop, self._end = owner, rng, loop, end
        self._rearming = False
        #: Done when the stretch is over: True when a reading ended it.
        self.woke: asyncio.Future[bool] = loop.create_future()
        self._timer = loop.call_later(left, _timed_out, self)
        self._fut = rng.next()
        self._fut.add_done_callback(self._on_reading)

    def _on_reading(self, _fut: asyncio.Future[Any]) -> None:
        woke = self.woke
        if woke.done():
            return
        self._timer.cancel()
        if self._end - self._loop.time() > 1e-9:
            self._rearming = True
            self._loop.call_soon(self._rearm)
        else:
            woke.set_result(True)

    def _rearm(self) -> None:
        self._rearming = False
        if self.woke.done():
            return
        loop = self._loop
        now = loop.time()
        self._owner.look(now)
        self._timer = loop.call_later(self._end - now, _timed_out, self)
        self._fut = self._rng.next()
        self._fut.add_done_callback(self._on_reading)

    def timed_out(self) -> None:
        if not self._rearming and not self.woke.done():
            self.woke.set_result(False)

    def close(self) -> bool:
        """Stop watching; True when the last reading awaited has arrived."""
        self._timer.cancel()
        self._fut.remove_done_callback(self._on_reading)
        if not self.woke.done():
            self.woke.cancel()  # a rearm still queued does nothing
        return self._fut.done()
