"""Keep clear: a guard that remembers what the rangefinders saw and keeps the body off it.

A shield made of reflexes on the current readings (bucket avoidance) guards only what the
beams see now. Two narrow beams on the front see nothing beside the shoulders, and a Sharp
rangefinder reads an object a few centimetres from it as far away (its curve folds back):
spin away from a bucket and it ends up beside the robot, close and unseen, and a layer
below that then drives forward touches it. This layer is the shield's memory:

- every reading nearer than ``seen_m`` puts the point it hit in a short-term map in the
  robot's own frame (from the beam's mount and angle), which each control period moves
  with the robot's motion: the turn from a ``heading`` input (an IMU) when bound, the
  distance from the passive-wheel ``encoder`` when bound, and otherwise the drive's last
  powers through the body's wheel base and top speed (which a robot wedged against a rock
  does not follow: without an IMU the map turns when the body does not);
- the *keep-out* distance is the body's radius plus the *braking distance*: what the
  robot covers at top speed in ``periods`` control periods (the layers below may ask for
  full power at any period, and it takes one period to notice), plus ``margin_m``;
- while a remembered point is within it, this layer takes control: a point ahead of the
  robot's lateral axis (bearing within ``behind_deg``) makes it spin in place away from
  it (a round body spinning sweeps nothing new, so the distance stays); with every such
  point behind it drives straight forward, out of the keep-out distance; then it gives
  control back. A drive out that the encoder says is going nowhere (the nose against a
  wall, for ``unstick_s``) spins in place a quarter turn or so, to put the point straight
  behind (or, already so, along the wall), and drives again.
- a Sharp rangefinder reads an object nearer than its fold-back distance as far away. With
  ``fold_back_m``, a beam whose reading jumps from nearer than twice that to ``seen_m`` or
  more in one period, after falling, is taken to have come that near: a point is
  remembered half of it along the beam (a body passing a bucket close beside stops
  seeing it just as it is nearest).
- a body pushing against something (a wall, a rock) can slide sideways, which neither the
  passive-wheel encoder nor the IMU sees, and the map would go with it. With
  ``slide_max_m``, the forward travel the layers below asked for that the encoder did not see is
  taken as a slide toward every remembered point (up to ``slide_max_m``): each is then
  that much nearer than the map says, until it is seen again.
- a body held by something no beam sees (a rock under the beams, a wall too near a sensor to
  read) can be pushed along it into a bucket no beam has seen either. With ``held_s``,
  when the layers below have asked the wheels for travel that the encoder and the IMU
  together saw under a quarter of, for that long, a point is remembered at the body's
  edge where it pushed (ahead, or behind when it reversed): the body turns from it and
  drives out as from a bucket, rather than scrape along it.
- a beam sees one point of a bucket's face, and a body that passes it close beside meets
  another. With ``bucket_radius_m``, each point is taken for the near face of a bucket
  that wide, seen head on: its centre is kept that much farther off than the keep-out
  distance.
- a point is forgotten after ``memory_s`` (None: never, by time), after the body has
  travelled ``memory_m`` since it was seen (dead reckoning drifts with motion, not time:
  a robot wedged beside a bucket must not forget it by waiting), or beyond ``forget_m``.

Whatever a layer below asks for, the body never comes nearer than the braking distance to
anything the beams have seen while it remembers it, and it takes at most one period's
travel at top speed to be overruled. Nothing is seen behind: with ``max_reverse_m`` the
layers below may drive backwards only that far in a row (0: one period's travel), after
which this layer drives forward as far again.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping

from pydantic import BaseModel, Field

from subsume.core.behaviour import (
    DISTANCES,
    Behaviour,
    Moment,
    SignalInfo,
    expect_kind,
    expect_unit,
)
from subsume.core.motor import MotorState
from subsume.core.registry import register
from subsume.schema.base import StrictModel
from subsume.text import plural


class KeepClearParams(StrictModel):
    body_radius_m: float = Field(gt=0, description="the round body's radius, metres")
    wheel_base_m: float = Field(gt=0, description="distance between the powered wheels, metres")
    max_speed_m_s: float = Field(gt=0, description="wheel surface speed at full power, m/s")
    angles_deg: list[float] = Field(
        min_length=1,
        description="each rangefinder's angle, degrees (+ = left), mounted on the front edge",
    )
    seen_m: float = Field(0.7, gt=0, description="readings nearer than this are remembered")
    periods: float = Field(
        3.0, gt=0, description="braking distance: top speed over this many control periods"
    )
    margin_m: float = Field(0.05, ge=0, description="added to the braking distance, metres")
    behind_deg: float = Field(
        100.0, ge=90, le=180, description="a point at a bearing beyond this is behind"
    )
    memory_s: float | None = Field(
        60.0, gt=0, description="how long a point is remembered, seconds (None: no limit)"
    )
    memory_m: float | None = Field(
        None,
        gt=0,
        description="a point is forgotten once the body has travelled this far since it was"
        " seen (turns counted at the body's radius), metres; None: no limit",
    )
    fold_back_m: float = Field(
        0.0,
        ge=0,
        description="the rangefinders' fold-back distance: a reading that jumps from nearer"
        " than twice this to far keeps a point half of it along the beam, metres (0: off)",
    )
    slide_max_m: float = Field(
        0.0,
        ge=0,
        description="forward travel asked of the drive that the encoder did not see is taken"
        " as a slide toward every remembered point, up to this far, metres (needs an encoder)",
    )
    unstick_s: float | None = Field(
        None,
        gt=0,
        description="a drive out the encoder sees make no headway this long turns in place"
        " and drives again (needs an encoder), seconds; None: never",
    )
    held_s: float | None = Field(
        None,
        gt=0,
        description="the layers below asked the wheels to move this long and the encoder and"
        " the IMU saw under a quarter of it: the body is held by something no beam sees, and"
        " a point is remembered at its edge, where it pushed (needs both), seconds; None: off",
    )
    bucket_radius_m: float = Field(
        0.0,
        ge=0,
        description="each point is taken for the near face of a bucket this wide, seen along"
        " its beam: the disc behind it is kept clear of, not the point alone, metres (0: off)",
    )
    forget_m: float = Field(
        1.2, gt=0, description="a point farther than this from the body is forgotten, metres"
    )
    spacing_m: float = Field(
        0.02, gt=0, description="a new point this near a remembered one adds nothing, metres"
    )
    ticks_per_m: float | None = Field(
        None, gt=0, description="the encoder's ticks per metre of travel (with an encoder input)"
    )
    max_reverse_m: float | None = Field(
        None,
        ge=0,
        description="the layers below may drive backwards this far in a row (no beam looks"
        " behind); then this layer drives forward as far again. None: no limit",
    )
    spin_power: float = Field(0.6, gt=0, le=1, description="wheel power of the spin away")
    drive_power: float = Field(0.4, gt=0, le=1, description="wheel power of the drive out")


@register("keep_clear")
class KeepClear(Behaviour[KeepClearParams]):
    """A guard over the layers below: nothing the beams saw comes within braking distance."""

    Params = KeepClearParams
    INPUTS = ("range", "drive")
    OPTIONAL_INPUTS = ("encoder", "heading")

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        problems = expect_unit("range", inputs, "m", DISTANCES)
        problems += expect_kind("drive", inputs, "motor")
        if "heading" in inputs:
            problems += expect_kind("heading", inputs, "heading")
        if problems:
            return problems
        angles = getattr(params, "angles_deg", [])
        count = inputs["range"].count
        if len(angles) != count:
            problems.append(
                (
                    ("params", "angles_deg"),
                    f"{plural(len(angles), 'angle')} for {plural(count, 'rangefinder')};"
                    " give one for each",
                )
            )
        if "encoder" in inputs and getattr(params, "ticks_per_m", None) is None:
            problems.append((("params", "ticks_per_m"), "an encoder input needs ticks_per_m"))
        return problems

    @classmethod
    def explain(cls, params: KeepClearParams, moment: Moment) -> str:
        if moment.proposal is None:
            return "nothing remembered within the keep-out distance"
        if moment.proposal == "forward" or (
            isinstance(moment.proposal, tuple) and moment.proposal[0] > 0 < moment.proposal[1]
        ):
            return "a remembered point behind, within the keep-out distance: driving out"
        return "a remembered point ahead, within the keep-out distance: spinning away"

    def setup(self) -> None:
        p = self.params
        r = p.body_radius_m
        self._beams = [
            (r * math.cos(a), r * math.sin(a), math.cos(a), math.sin(a))
            for a in (math.radians(d) for d in p.angles_deg)
        ]
        #: Remembered points (time seen, x, y) in the robot's frame, metres, +x ahead.
        self.points: list[tuple[float, float, float]] = []
        #: The body's travel when each point was seen (``memory_m``), in the same order.
        self.seen_at: list[float] = []
        #: How far the body may have slid toward each point unseen since (``slide_max_m``).
        self.slid: list[float] = []
        self.travel_m = 0.0
        self.keep_out_m = 0.0

    def _move(self, forward_m: float, turn_rad: float, now: float, slid_m: float = 0.0) -> None:
        """Move every remembered point by the robot's own motion (the inverse transform),
        and forget those too old or too far to matter."""
        p = self.params
        far2 = (p.forget_m + p.bucket_radius_m) ** 2
        oldest = -math.inf if p.memory_s is None else now - p.memory_s
        first = -math.inf if p.memory_m is None else self.travel_m - p.memory_m
        # The body first turns half, goes forward, turns the other half: an arc's chord.
        c, s = math.cos(turn_rad), math.sin(turn_rad)
        h = turn_rad / 2
        dx, dy = forward_m * math.cos(h), forward_m * math.sin(h)
        cap = p.slide_max_m
        kept: list[tuple[float, float, float]] = []
        seen_at: list[float] = []
        slid: list[float] = []
        for (t, x, y), at, u in zip(self.points, self.seen_at, self.slid, strict=True):
            x, y = x - dx, y - dy
            x, y = c * x + s * y, -s * x + c * y
            if t >= oldest and at >= first and x * x + y * y <= far2:
                kept.append((t, x, y))
                seen_at.append(at)
                slid.append(min(cap, u + slid_m))
        self.points, self.seen_at, self.slid = kept, seen_at, slid

    def _remember(self, now: float, x: float, y: float, ux: float = 1.0, uy: float = 0.0) -> None:
        """Add a point seen along the unit direction ``(ux, uy)``, unless one already
        remembered stands within ``spacing_m`` of it (a beam that sees a still bucket hits
        the same place again and again). What is kept is the centre of the bucket whose near
        face it is (``bucket_radius_m``; the point itself when 0)."""
        r = self.params.bucket_radius_m
        x, y = x + r * ux, y + r * uy
        near2 = self.params.spacing_m**2
        for k, (_, px, py) in enumerate(self.points):
            if (px - x) ** 2 + (py - y) ** 2 < near2:
                self.slid[k] = 0.0  # seen again where the map has it
                return
        self.points.append((now, x, y))
        self.seen_at.append(self.travel_m)
        self.slid.append(0.0)

    def _danger(self) -> tuple[float, float] | None:
        """The nearest remembered point within the keep-out distance, if any."""
        limit = self.keep_out_m
        best: tuple[float, float] | None = None
        best_d = limit
        for (_, x, y), u in zip(self.points, self.slid, strict=True):
            d = math.hypot(x, y) - u - self.params.bucket_radius_m
            if d < best_d:
                best, best_d = (x, y), d
        return best

    async def run(self) -> None:
        p = self.params
        rng, drive = self.inputs.range, self.inputs.drive
        encoder = self.inputs.get("encoder")
        heading = self.inputs.get("heading")
        last_heading = float(heading.value) if heading is not None else 0.0
        loop = asyncio.get_running_loop()
        period = rng.period_s if math.isfinite(rng.period_s) and rng.period_s > 0 else 0.05
        self.keep_out_m = p.body_radius_m + p.max_speed_m_s * period * p.periods + p.margin_m
        cutoff = math.cos(math.radians(p.behind_deg))
        last_t = loop.time()
        last_ticks = float(encoder.value) if encoder is not None else 0.0
        spin_sign = 0.0
        backed = undo = 0.0
        # The drive out's headway (unstick_s): since when it has driven, how far it got;
        # and the turn still to make in place before it drives again.
        driving_since, headway = math.inf, 0.0
        # Forward travel asked of the drive and seen by the encoder since the encoder's last
        # reading (slide_max_m): it reads at its own rate, often slower than the beams.
        asked = seen = 0.0
        enc_period = encoder.period_s if encoder is not None else math.inf
        if not math.isfinite(enc_period) or enc_period <= 0:
            enc_period = period
        settled_at = last_t
        last_readings = [math.inf] * len(self._beams)
        earlier = [math.inf] * len(self._beams)
        unstick_rad, unstick_sign, flip = 0.0, 0.0, 1.0
        # Wheel travel the layers below asked for and the body's seen motion (held_s).
        held_s = p.held_s if encoder is not None and heading is not None else None
        push_asked = push_seen = push_forward = 0.0
        push_since = last_t
        while True:
            readings = await rng.next()
            now = loop.time()
            dt, last_t = now - last_t, now
            state: MotorState = drive.value
            left, right = float(state.left), float(state.right)
            if heading is not None:
                yaw = float(heading.value)
                turn = math.radians((yaw - last_heading + 180.0) % 360.0 - 180.0)
                last_heading = yaw
            else:
                turn = (right - left) * p.max_speed_m_s / p.wheel_base_m * dt
            if encoder is not None and p.ticks_per_m is not None:
                ticks = float(encoder.value)
                forward = (ticks - last_ticks) / p.ticks_per_m
                last_ticks = ticks
            else:
                forward = (left + right) / 2 * p.max_speed_m_s * dt
            self.travel_m += abs(forward) + abs(turn) * p.body_radius_m
            slid = 0.0
            if p.slide_max_m > 0.0 and encoder is not None:
                # Its own drive out counts for nothing: that pushes away from the points.
                if state.winner != self.name:
                    asked += abs(left + right) / 2 * p.max_speed_m_s * dt
                seen += abs(forward)
                if now - settled_at >= enc_period - 1e-9:
                    slid, asked, seen, settled_at = max(0.0, asked - seen), 0.0, 0.0, now
            if self.points:
                self._move(forward, turn, now, slid)
            if held_s is not None:
                if state.winner is not None and state.winner != self.name:
                    # Each wheel's surface travel; a body that follows its wheels shows at
                    # least as much as encoder travel plus the turn at the wheels.
                    push_asked += (abs(left) + abs(right)) / 2 * p.max_speed_m_s * dt
                    push_forward += (left + right) * dt
                push_seen += abs(forward) + abs(turn) * p.wheel_base_m / 2
                if now - push_since >= held_s - 1e-9:
                    # Asked for at least a tenth of full power's travel, and saw under a
                    # quarter of it (a start from rest, the encoder's ticks, lag far less).
                    asked_enough = push_asked >= 0.1 * p.max_speed_m_s * held_s
                    if asked_enough and push_seen < 0.25 * push_asked:
                        edge = p.body_radius_m if push_forward >= 0.0 else -p.body_radius_m
                        self._remember(now, edge, 0.0, 1.0 if edge > 0 else -1.0)
                    push_asked = push_seen = push_forward = 0.0
                    push_since = now
            for k, ((mx, my, cx, cy), d) in enumerate(zip(self._beams, readings, strict=False)):
                d = float(d)
                before, was = earlier[k], last_readings[k]
                earlier[k], last_readings[k] = was, d
                if d >= p.seen_m and was < 2 * p.fold_back_m and was < before < p.seen_m:
                    # Coming nearer, then gone: nearer than the sensor reads (its curve
                    # folds back), not gone. A beam swept off an edge reads no nearer first.
                    d = p.fold_back_m / 2
                if d < p.seen_m:
                    self._remember(now, mx + d * cx, my + d * cy, cx, cy)
            # Backwards, by the drive's powers (the encoder reports more slowly): what the
            # layers below reversed in a row, and what this layer has driven back since.
            commanded = (left + right) / 2 * p.max_speed_m_s * dt
            if state.winner == self.name:
                if undo > 0.0:
                    undo = max(0.0, undo - commanded)
            elif commanded < 0.0:
                backed -= commanded
            elif commanded > 0.0:
                backed = 0.0
            if p.max_reverse_m is not None and backed > p.max_reverse_m + 1e-12:
                undo, backed = undo + backed, 0.0
            near = self._danger()
            if near is None:
                spin_sign = unstick_rad = 0.0
                driving_since = math.inf
                if undo > 0.0:
                    if self.proposal != (p.drive_power, p.drive_power):
                        self.propose((p.drive_power, p.drive_power))
                elif self.proposal is not None:
                    self.release()
                continue
            limit = self.keep_out_m + p.bucket_radius_m
            inside = [
                (px, py)
                for (_, px, py), u in zip(self.points, self.slid, strict=True)
                if math.hypot(px, py) - u < limit
            ]
            if any(px > cutoff * math.hypot(px, py) for px, py in inside):
                if spin_sign == 0.0:
                    # Away from the nearest: a point on the left (y > 0) turns the robot right.
                    spin_sign = -1.0 if near[1] > 0 else 1.0
                power = spin_sign * p.spin_power
                command = (-power, power)
                unstick_rad = 0.0
                driving_since = math.inf
            elif unstick_rad > 0.0:
                # Turning in place before driving out again (a round body spinning sweeps
                # nothing new); the turn is the map's, from the IMU when bound.
                unstick_rad -= abs(turn)
                power = unstick_sign * p.spin_power
                command = (-power, power)
                if unstick_rad <= 0.0:
                    unstick_rad, driving_since = 0.0, math.inf
            else:
                spin_sign = 0.0
                command = (p.drive_power, p.drive_power)
                if driving_since == math.inf:
                    driving_since, headway = now, 0.0
                else:
                    headway += max(0.0, forward)
                if (
                    p.unstick_s is not None
                    and encoder is not None
                    and now - driving_since >= p.unstick_s
                ):
                    # A quarter of what the drive out would cover in the time: no headway.
                    if headway < 0.25 * p.drive_power * p.max_speed_m_s * (now - driving_since):
                        bearing = math.atan2(near[1], near[0])
                        if abs(bearing) < math.radians(165.0):
                            # Put the point straight behind: one on the left turns it right.
                            unstick_sign = -1.0 if bearing > 0 else 1.0
                            unstick_rad = math.pi - abs(bearing)
                        else:
                            # Already behind, the nose against something: along it, one
                            # way then the other.
                            unstick_sign, flip = flip, -flip
                            unstick_rad = math.radians(60.0)
                        power = unstick_sign * p.spin_power
                        command = (-power, power)
                    driving_since, headway = now, 0.0
            if command != self.proposal:
                self.propose(command)
