"""Goal seeking: steer toward the brightest of the light sensors.

Seed, 2.2: two conditions must both hold — at least one sensor reads above ambient, and
there is enough difference among the sensors to show the light is not ambient. Then the
behaviour picks the sensor with the most light and suggests the matching move (a left
arc, straight ahead, or a right arc). It stays active while the light is sensed.

"Ambient" is the light that is ambient *here*. With ``ambient: estimate`` the behaviour
estimates it from the readings as the robot moves, so that one robot file works in dim and
bright rooms:

* each sensor's reading is smoothed (an exponential moving average with time constant
  ``smooth_s``), so that sensor noise cannot fake a difference among the sensors;
* the estimate is the darkest smoothed reading, followed at once when it falls and with
  time constant ``ambient_rise_s`` when it rises. The darkest sensor is the one looking
  furthest from the lit bulb, and whenever the bulb is not dead ahead, or is hidden, at
  least one of them reads the room's light alone; a bulb in view for a while cannot drag
  the estimate up to its own brightness;
* the first condition is then: the brightest smoothed reading exceeds the estimate by
  ``above_ambient``; the second, the brightest minus the darkest smoothed reading reaches
  ``contrast``.

On uniform light every sensor reads the same light plus noise: the smoothed readings differ
by far less than ``contrast``, so the behaviour never fires, at any level, and not while the
estimate is still catching up with room light that has just come on.

>>> est = AmbientEstimate(smooth_s=0.15, rise_s=10.0)
>>> for _ in range(40):
...     _ = est.update((0.10, 0.10, 0.30, 0.12), dt_s=0.05)
>>> round(est.level, 3)
0.1
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping, Sequence
from typing import Literal

from pydantic import BaseModel, Field, field_validator

from subsume.core.behaviour import Behaviour, Moment, SignalInfo, expect_kind
from subsume.core.registry import register
from subsume.schema.base import StrictModel
from subsume.text import plural


class LightSeekParams(StrictModel):
    ambient: float | Literal["estimate"] = Field(
        0.25,
        description="a reading must exceed this (calibrated units) to count as light; or"
        " 'estimate': the ambient light here, estimated from the readings",
    )
    above_ambient: float = Field(
        0.03, ge=0, description="with ambient: estimate, how far above the estimate is light"
    )
    smooth_s: float = Field(
        0.15, gt=0, description="with ambient: estimate, time constant of each sensor's smoothing"
    )
    ambient_rise_s: float = Field(
        10.0, gt=0, description="with ambient: estimate, time constant of a rising estimate"
    )
    contrast: float = Field(
        0.04, ge=0, description="brightest minus dimmest must reach this to rule out ambient"
    )
    moves: list[str] = Field(
        default_factory=lambda: ["arc_right", "forward", "forward", "arc_left"],
        min_length=1,
        description="the move for each light sensor being the brightest, in sensor order",
    )

    @field_validator("ambient", mode="before")
    @classmethod
    def _number_or_estimate(cls, value: object) -> object:
        # One message for the union, not one per member.
        if value == "estimate" or (isinstance(value, int | float) and not isinstance(value, bool)):
            return value
        raise ValueError(
            f"should be a number (calibrated light units) or 'estimate', not {value!r}"
        )


class AmbientEstimate:
    """Smoothed readings and the ambient light they show (see the module's docstring)."""

    def __init__(self, smooth_s: float, rise_s: float) -> None:
        self._smooth_s = smooth_s
        self._rise_s = rise_s
        self.smoothed: list[float] = []
        #: The estimate of the ambient light, in calibrated units (NaN before any reading).
        self.level = math.nan

    def update(self, readings: tuple[float, ...], dt_s: float) -> list[float]:
        """Take one reading of every sensor ``dt_s`` after the last; the smoothed readings."""
        if not self.smoothed or len(self.smoothed) != len(readings):
            self.smoothed = [float(r) for r in readings]
            self.level = min(self.smoothed)
            return self.smoothed
        a = 1.0 - math.exp(-dt_s / self._smooth_s) if dt_s > 0 else 0.0
        smoothed = [s + a * (r - s) for s, r in zip(self.smoothed, readings, strict=True)]
        self.smoothed = smoothed
        darkest = min(smoothed)
        if darkest <= self.level:
            self.level = darkest
        elif dt_s > 0:
            self.level += (darkest - self.level) * (1.0 - math.exp(-dt_s / self._rise_s))
        return smoothed


@register("light_seek")
class LightSeek(Behaviour):
    """Proposes the move of the brightest sensor while both seed conditions hold."""

    Params = LightSeekParams
    INPUTS = ("light",)
    MOVE_FIELDS = ("moves",)

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        problems = expect_kind("light", inputs, "light")
        light = inputs.get("light")
        moves = getattr(params, "moves", [])
        if not problems and light is not None and len(moves) != light.count:
            problems.append(
                (
                    ("params", "moves"),
                    f"{plural(len(moves), 'move')} for {plural(light.count, 'light sensor')}:"
                    " give one per sensor",
                )
            )
        return problems

    def setup(self) -> None:
        p: LightSeekParams = self.params  # type: ignore[assignment]
        self._contrast = p.contrast
        self._moves_by_sensor = p.moves
        self.estimate: AmbientEstimate | None = None
        if p.ambient == "estimate":
            self.estimate = AmbientEstimate(p.smooth_s, p.ambient_rise_s)
            self._ambient = math.nan
            self._above = p.above_ambient
        else:
            self._ambient = p.ambient
            self._above = 0.0

    def decide(self, readings: Sequence[float]) -> str | None:
        """The move for these readings, or None when the seed's conditions do not hold."""
        brightest = max(readings)
        ambient = self._ambient if self.estimate is None else self.estimate.level
        if brightest <= ambient + self._above or brightest - min(readings) < self._contrast:
            return None
        index = readings.index(brightest)
        moves = self._moves_by_sensor
        return moves[index] if index < len(moves) else None

    async def run(self) -> None:
        light = self.inputs.light
        if len(self._moves_by_sensor) != len(light.value):
            raise ValueError(
                f"params.moves has {plural(len(self._moves_by_sensor), 'entry', 'entries')}"
                f" but the '{light.name}' signal has {plural(len(light.value), 'reading')}"
            )
        loop = asyncio.get_running_loop()
        last = loop.time()
        while True:
            readings: Sequence[float] = await light.next()
            if self.estimate is not None:
                now = loop.time()
                readings = self.estimate.update(tuple(readings), now - last)
                last = now
            move = self.decide(readings)
            if move is None:
                if self.proposal is not None:  # (most readings see no bulb: no call then)
                    self.release()
            elif move != self.proposal:
                self.propose(move)

    @classmethod
    def explain(cls, params: BaseModel, moment: Moment) -> str:
        assert isinstance(params, LightSeekParams)
        light = moment.inputs.get("light")
        if not isinstance(light, list | tuple) or not light:
            return ""
        values = [float(v) for v in light]
        j = max(range(len(values)), key=values.__getitem__)
        hi, lo = values[j], min(values)
        seen = f"brightest light[{j}] {hi:.3f}, contrast {hi - lo:.3f}"
        if params.ambient == "estimate":
            # The estimate and the smoothed readings are the behaviour's own state, not in
            # the trace: say what it compares, with the raw readings.
            return (
                f"{seen} (raw): ambient estimated from the readings as the robot moves;"
                f" light must exceed it by {params.above_ambient:g}, smoothed contrast"
                f" >= {params.contrast:g}"
            )
        if hi <= params.ambient:
            return f"{seen}: not above ambient {params.ambient:g}"
        if hi - lo < params.contrast:
            return f"{seen}: contrast under {params.contrast:g}: only ambient light"
        move = f" -> {params.moves[j]}" if j < len(params.moves) else ""
        return (
            f"{seen}: above ambient {params.ambient:g} with contrast >= {params.contrast:g}{move}"
        )
