"""The ``bump`` sensor kind: a front bumper with a left and a right switch."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from pydantic import Field

from subsume.schema.sensor import (
    BoardInput,
    Converter,
    SensorConfig,
    SensorView,
    SimWorld,
    WireFormat,
)

if TYPE_CHECKING:
    from subsume.schema.robot import BodyConfig

__all__ = ["BumpSensorConfig", "BumpSensorModel"]


class BumpSensorConfig(SensorConfig):
    """A front bumper with two switches: ``(left, right)``, each true while pressed.

    A touch within ``arc_deg`` of the heading closes the switch on its side; one within
    ``both_within_deg`` of straight ahead pushes the whole bumper in and closes both.
    """

    kind: Literal["bump"]
    board_input: ClassVar[BoardInput | None] = "digital"

    rate_hz: float = Field(50.0, ge=0.01, le=1000, description="how often a reading is published")
    arc_deg: float = Field(
        180.0, gt=0, le=360, description="width of the bumper, centred on the heading, degrees"
    )
    both_within_deg: float = Field(
        10.0, ge=0, le=180, description="a touch this close to straight ahead closes both switches"
    )

    @property
    def count(self) -> int:
        """Readings per value: the left and the right switch."""
        return 2

    def elements(self) -> int:
        return 2

    def initial_value(self) -> tuple[bool, ...]:
        return (False, False)

    def converter(self, body: BodyConfig) -> Converter:
        return _switches

    def check_value(self, value: Any) -> str | None:
        if isinstance(value, tuple) and len(value) == 2 and all(type(v) is bool for v in value):
            return None
        return "a (left, right) pair of bools"

    def wire(self) -> WireFormat:
        return WireFormat("bits", 2, "switch")

    def view(self, body_radius_m: float) -> SensorView:
        return SensorView(bar=(0.0, 1.0), states=("off", "on"))

    def sim_model(self, name: str, world: SimWorld) -> BumpSensorModel:
        return BumpSensorModel(self, world)


def _switches(raw: tuple[int, ...]) -> tuple[bool, ...]:
    return tuple(bool(r) for r in raw)


class BumpSensorModel:
    """A front bumper's two switches, closed by the body's current contacts.

    Each contact's direction from the centre is taken relative to the heading: within half of
    ``arc_deg`` to the left closes the left switch, to the right the right one, within
    ``both_within_deg`` of straight ahead both. A touch behind the bumper closes neither.
    """

    def __init__(self, cfg: BumpSensorConfig, world: SimWorld) -> None:
        self._world = world
        self._half_arc = math.radians(0.5 * cfg.arc_deg)
        self._both = math.radians(cfg.both_within_deg)

    def contact_angles(self) -> list[float]:
        """Direction of each current contact, radians from the heading (+ = left)."""
        return self._world.contact_angles()

    def read(self) -> tuple[int, ...]:
        """``(left, right)``: 1 while that switch is pressed, else 0."""
        left = right = 0
        for angle in self._world.contact_angles():
            if abs(angle) > self._half_arc:
                continue
            if abs(angle) <= self._both:
                left = right = 1
            elif angle > 0.0:
                left = 1
            else:
                right = 1
        return (left, right)
