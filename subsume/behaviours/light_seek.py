"""Goal seeking: steer toward the brightest of the light sensors.

Seed, 2.2: two conditions must both hold — at least one sensor reads above ambient, and
there is enough difference among the sensors to show the light is not ambient. Then the
behaviour picks the sensor with the most light and suggests the matching move (a left
arc, straight ahead, or a right arc). It stays active while the light is sensed.
"""

from __future__ import annotations

from collections.abc import Mapping

from pydantic import BaseModel, Field

from subsume.behaviour import Behaviour, Moment, SignalInfo, expect_kind
from subsume.config.base import StrictModel
from subsume.registry import register


class LightSeekParams(StrictModel):
    ambient: float = Field(
        0.25, description="a reading must exceed this (calibrated units) to count as light"
    )
    contrast: float = Field(
        0.04, ge=0, description="brightest minus dimmest must reach this to rule out ambient"
    )
    moves: list[str] = Field(
        default_factory=lambda: ["arc_right", "forward", "forward", "arc_left"],
        min_length=1,
        description="the move for each light sensor being the brightest, in sensor order",
    )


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
                    f"{len(moves)} moves for {light.count} light sensors: give one per sensor",
                )
            )
        return problems

    def setup(self) -> None:
        p: LightSeekParams = self.params  # type: ignore[assignment]
        self._ambient = p.ambient
        self._contrast = p.contrast
        self._moves_by_sensor = p.moves

    def decide(self, readings: tuple[float, ...]) -> str | None:
        """The move for these readings, or None when the seed's conditions do not hold."""
        brightest = max(readings)
        if brightest <= self._ambient or brightest - min(readings) < self._contrast:
            return None
        index = readings.index(brightest)
        moves = self._moves_by_sensor
        return moves[index] if index < len(moves) else None

    async def run(self) -> None:
        light = self.inputs.light
        if len(self._moves_by_sensor) != len(light.value):
            raise ValueError(
                f"params.moves has {len(self._moves_by_sensor)} entries but the '{light.name}'"
                f" signal has {len(light.value)} readings"
            )
        while True:
            readings = await light.next()
            move = self.decide(readings)
            if move is None:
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
        if hi <= params.ambient:
            return f"{seen}: not above ambient {params.ambient:g}"
        if hi - lo < params.contrast:
            return f"{seen}: contrast under {params.contrast:g}: only ambient light"
        move = f" -> {params.moves[j]}" if j < len(params.moves) else ""
        return (
            f"{seen}: above ambient {params.ambient:g} with contrast >= {params.contrast:g}{move}"
        )
