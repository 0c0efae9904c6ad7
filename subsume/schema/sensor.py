"""What every sensor kind is: a pydantic config model that also knows everything about its kind.

A sensor kind is one class, a subclass of :class:`SensorConfig` registered under its
``kind`` name (:data:`subsume.schema.plugins.SENSOR_KINDS`, entry-point group ``subsume.sensors``).
The class is the robot file's model for that kind and says, through a few methods:

- how many elements a reading has (:meth:`SensorConfig.elements`) and what a behaviour sees
  before the first one (:meth:`SensorConfig.initial_value`);
- how raw readings (ADC counts, ticks, switch states) become the values behaviours use
  (:meth:`SensorConfig.converter`), the same on the simulator and the hardware;
- how the simulator produces those raw readings from the world (:meth:`SensorConfig.sim_model`);
- how the readings travel on the serial link (:meth:`SensorConfig.wire`);
- how a view labels and draws it (:meth:`SensorConfig.view`) and what a valid value looks
  like (:meth:`SensorConfig.check_value`, used by the backend conformance suite).

Nothing outside ``subsume/sensors/`` branches on a sensor kind: the runtime, the backends and
the views ask the config object.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal, Protocol

from pydantic import Field, model_validator

from subsume.schema.base import StrictModel
from subsume.text import plural

if TYPE_CHECKING:
    from subsume.schema.robot import BodyConfig

__all__ = [
    "BoardInput",
    "Converter",
    "Degrees",
    "ElementPose",
    "Mount",
    "RowSensorConfig",
    "SensorConfig",
    "SensorView",
    "SimSensor",
    "SimWorld",
    "WireFormat",
]

#: Highest count of the 10-bit ADCs that analog sensors (light, range, line) are read with.
ADC_MAX = 1023


class NoiseStream(Protocol):
    """A seeded stream of standard normal draws (what ``SimWorld.noise`` gives)."""

    def take(self) -> float: ...
    def take_many(self, count: int) -> list[float]: ...


def to_counts(
    values: list[float], noise: NoiseStream, std: float, offset: float, gain: float
) -> tuple[int, ...]:
    """``round((value + noise - offset) * gain)`` for each value, clamped to the ADC's range.

    One loop with the clamping inline: per-value helper calls would cost as much as the rest
    of a reading.
    """
    counts: list[int] = []
    for value, z in zip(values, noise.take_many(len(values)), strict=True):
        count = round((value + std * z - offset) * gain)
        if count < 0:
            count = 0
        elif count > ADC_MAX:
            count = ADC_MAX
        counts.append(count)
    return tuple(counts)


#: Raw readings of one sensor (ADC counts, ticks, switch states) to the value behaviours see.
Converter = Callable[[tuple[int, ...]], Any]
#: An angle of a sensing element from the heading, degrees: a turn either way at most.
Degrees = Annotated[float, Field(ge=-360, le=360)]
WireEncoding = Literal["u8", "u16", "i16", "u32", "i32", "bits"]
#: How a kind's elements attach to a microcontroller board (``hardware:``, ``subsume firmware``):
#: ``analog`` an ADC pin each, ``digital`` a digital input each (active low, pull-up),
#: ``counter`` an external-interrupt pin each (see :mod:`subsume.schema.hardware`).
BoardInput = Literal["analog", "digital", "counter"]


class Mount(StrictModel):
    """Where a sensor (or one element of it) sits on the body and which way it looks.

    Body frame: ``x_m`` forward from the body's centre, ``y_m`` to the left, ``heading_deg``
    counter-clockwise from straight ahead.
    """

    x_m: float = Field(0.0, ge=-10, le=10, description="forward of the body's centre, metres")
    y_m: float = Field(0.0, ge=-10, le=10, description="left of the body's centre, metres")
    heading_deg: float = Field(
        0.0, ge=-360, le=360, description="where it looks, from straight ahead (+ = left)"
    )


@dataclass(frozen=True, slots=True)
class ElementPose:
    """One sensing element's pose in the body frame (heading in radians)."""

    x_m: float
    y_m: float
    heading_rad: float


@dataclass(frozen=True, slots=True)
class WireFormat:
    """How one sensor's raw reading travels on the serial link: ``count`` values of ``encoding``.

    ``bits`` packs ``count`` switch states into ``ceil(count / 8)`` bytes. ``unit`` says what a
    raw value counts (``adc``, ``ticks``, ``us``, ``cdeg``, ``switch``); ``scale`` is how many
    of the kind's units one raw step is (for a manifest reader; the converter is the truth).
    """

    encoding: WireEncoding
    count: int
    unit: str
    scale: float = 1.0

    @property
    def size_bytes(self) -> int:
        """Bytes this reading takes in a SENSORS frame."""
        if self.encoding == "bits":
            return (self.count + 7) // 8
        width = {"u8": 1, "u16": 2, "i16": 2, "u32": 4, "i32": 4}[self.encoding]
        return width * self.count


@dataclass(frozen=True)
class SensorView:
    """How views label and draw a sensor.

    ``bar`` is the range of a bar per element (None: show the number only); ``rays`` is the
    longest reach of each element's beam, drawn from its pose as long as the reading (None: no
    beam); ``unit`` is printed after values; ``poses`` are the elements' poses on the body.
    """

    bar: tuple[float, float] | None = None
    rays: tuple[float, ...] | None = None
    unit: str = ""
    poses: tuple[ElementPose, ...] = field(default_factory=tuple)
    #: ``dot``: a mark per element on the body, shaded by its reading (light sensors).
    marker: Literal["dot"] | None = None
    #: The names of a two-state element's states, off then on (switches: ``("off", "on")``);
    #: None: its readings are numbers. Every view prints a reading through :meth:`text`.
    states: tuple[str, str] | None = None

    def element_text(self, value: float | None, digits: int = 3) -> str:
        """One element's reading as every view prints it.

        >>> SensorView(states=("off", "on")).element_text(1.0)
        'on'
        >>> SensorView().element_text(0.25), SensorView().element_text(412.0)
        ('0.250', '412')
        """
        if value is None or not math.isfinite(value):
            return "-"
        if self.states is not None:
            return self.states[1] if value else self.states[0]
        return str(int(value)) if float(value).is_integer() else f"{value:.{digits}f}"

    def text(self, value: Any, digits: int = 3) -> str:
        """A whole reading: one element, or a sequence of them as ``[off, on]``."""
        if isinstance(value, list | tuple):
            return "[" + ", ".join(self.element_text(_number(v), digits) for v in value) + "]"
        return self.element_text(_number(value), digits)

    def plain(self, value: Any) -> Any:
        """A reading as JSON holds it: a switch's elements as booleans (as in the trace)."""
        if self.states is None:
            return value
        if isinstance(value, list | tuple):
            return [self.plain(v) for v in value]
        number = _number(value)
        return None if number is None or not math.isfinite(number) else bool(number)


def _number(value: Any) -> float | None:
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


class SimSensor(Protocol):
    """A sensor's simulator model: the raw reading the hardware would send, now."""

    def read(self) -> tuple[int, ...]: ...


class SimWorld(Protocol):
    """What the simulated world offers a sensor model (``subsume.backends.sim.sensors``).

    The simulator passes its sensor services; a third-party kind needs nothing but this.
    """

    #: The body's pose after the latest physics step (``x_m``, ``y_m``, ``heading_rad``,
    #: ``cos_h``, ``sin_h``), its real travel (``travel_m``), each powered wheel's own travel
    #: (``left_wheel_m``, ``right_wheel_m``: what wheel encoders count, slip included), and
    #: the lit lamp.
    @property
    def state(self) -> Any: ...
    @property
    def body_radius_m(self) -> float: ...
    @property
    def time_s(self) -> float: ...
    @property
    def ambient(self) -> float: ...
    @property
    def lamps(self) -> Sequence[Any]: ...
    def noise(self, name: str) -> Any:
        """A seeded stream of standard normal draws, with ``take()`` and ``take_many(n)``."""
        ...

    def rng(self, name: str) -> Any:
        """A seeded ``numpy.random.Generator`` for ``name``."""
        ...

    def ray(
        self, start: tuple[float, float], end: tuple[float, float], min_height_m: float
    ) -> float | None:
        """Distance from ``start`` to the first obstacle at least ``min_height_m`` tall on the
        segment to ``end``, or None when there is none."""
        ...

    def ray_caster(self, min_height_m: float) -> Callable[[float, float, float, float], float]:
        """A fast ``cast(x0, y0, x1, y1) -> alpha`` (fraction of the way to the first hit of an
        obstacle at least ``min_height_m`` tall; 1.0 when none), for per-reading loops."""
        ...

    def contact_angles(self) -> list[float]:
        """Direction of each current contact of the body, radians from its heading (+ = left)."""
        ...

    def floor_reflectance(self, x_m: float, y_m: float) -> float:
        """Reflectance of the floor at a point, 0 (black) to 1 (white): tape is darker."""
        ...


class SensorConfig(StrictModel):
    """Base of every sensor kind's config model (see the module docstring)."""

    kind: str
    rate_hz: float = Field(20.0, ge=0.01, le=1000, description="how often a reading is published")
    stale_after_periods: int = Field(
        3, ge=1, le=1000, description="a signal with no update for this many periods is stale"
    )
    mount: Mount | list[Mount] | None = Field(
        None,
        description=(
            "where the sensor sits on the body: one mount for the whole sensor (its elements"
            " look out at their angles from there), or one per element; null: each element on"
            " the body's edge, looking out along its angle"
        ),
    )

    #: How the generated firmware reads this kind on a board (None: it has no driver, and a
    #: ``hardware:`` section cannot wire it).
    board_input: ClassVar[BoardInput | None] = None

    @model_validator(mode="after")
    def _mounts_match_elements(self) -> SensorConfig:
        if isinstance(self.mount, list) and len(self.mount) != self.elements():
            raise ValueError(
                f"mount lists {plural(len(self.mount), 'pose')} but the sensor has"
                f" {plural(self.elements(), 'element')}; give one mount, or one per element"
            )
        return self

    # What a reading is ---------------------------------------------------------------------

    def elements(self) -> int:
        """How many values one reading has."""
        return 1

    def initial_value(self) -> Any:
        """The value the signal holds before the first reading."""
        return 0

    def converter(self, body: BodyConfig) -> Converter:
        """A function from one raw reading to the value behaviours see (bound once; hot path).

        Called once per run, so a kind with state (odometry integrating ticks) gets it fresh.
        """
        return _first

    def check_value(self, value: Any) -> str | None:
        """None when ``value`` is a valid reading of this sensor, else what was expected."""
        if isinstance(value, int) and not isinstance(value, bool):
            return None
        return "an int"

    # Where it is ---------------------------------------------------------------------------

    def element_angles_deg(self) -> Sequence[float]:
        """Each element's direction from the mount, degrees (+ = left)."""
        return [0.0] * self.elements()

    def element_poses(self, body_radius_m: float) -> list[ElementPose]:
        """Each element's pose in the body frame, from ``mount`` and the element angles."""
        angles = self.element_angles_deg()
        mount = self.mount
        if isinstance(mount, list):
            return [
                ElementPose(m.x_m, m.y_m, math.radians(m.heading_deg + a))
                for m, a in zip(mount, self._own_angles(), strict=True)
            ]
        if mount is not None:
            return [
                ElementPose(mount.x_m, mount.y_m, math.radians(mount.heading_deg + a))
                for a in angles
            ]
        return [
            ElementPose(
                body_radius_m * math.cos(math.radians(a)),
                body_radius_m * math.sin(math.radians(a)),
                math.radians(a),
            )
            for a in angles
        ]

    def _own_angles(self) -> Sequence[float]:
        # With one mount per element, each mount's heading is the element's direction; an
        # explicit angle list adds to it.
        if "angles_deg" in self.model_fields_set:
            return self.element_angles_deg()
        return [0.0] * self.elements()

    # How it is simulated, carried and shown -------------------------------------------------

    def sim_model(self, name: str, world: SimWorld) -> SimSensor:
        """The simulator's model of this sensor in ``world`` (noise streams named by ``name``)."""
        raise NotImplementedError(f"sensor kind '{self.kind}' has no simulator model")

    def wire(self) -> WireFormat:
        """How the raw reading travels in a SENSORS frame."""
        return WireFormat("u16", self.elements(), "adc")

    def view(self, body_radius_m: float) -> SensorView:
        """How views label and draw this sensor."""
        return SensorView(poses=tuple(self.element_poses(body_radius_m)))


class RowSensorConfig(SensorConfig):
    """A sensor of ``count`` like elements, each looking out along its ``angles_deg`` entry.

    Kinds redefine the two fields with their own defaults; the rest is shared.
    """

    count: int = Field(1, ge=1, le=16, description="number of elements")
    angles_deg: list[Degrees] = Field(
        default_factory=lambda: [0.0],
        description="where each element points, relative to the heading, degrees (+ = left)",
    )

    @model_validator(mode="after")
    def _angles_match_count(self) -> RowSensorConfig:
        angles_match_count(self.angles_deg, self.count)
        return self

    def elements(self) -> int:
        return self.count

    def element_angles_deg(self) -> Sequence[float]:
        return self.angles_deg


#: A single-element reading's value: ``raw[0]``. ``itemgetter`` runs in C, where a Python
#: function would add a call to every reading of such a sensor (an encoder, a heading).
_first: Converter = operator.itemgetter(0)


def floats_check(value: Any, count: int, lo: float = -math.inf, hi: float = math.inf) -> str | None:
    """The :meth:`SensorConfig.check_value` of a kind whose reading is ``count`` finite floats."""
    want = f"a tuple of {count} finite floats"
    if lo > -math.inf or hi < math.inf:
        want += f" within [{lo:g}, {hi:g}]"
    if (
        isinstance(value, tuple)
        and len(value) == count
        and all(
            isinstance(v, float) and math.isfinite(v) and lo - 1e-9 <= v <= hi + 1e-9 for v in value
        )
    ):
        return None
    return want


def angles_match_count(angles: Sequence[float] | None, count: int) -> None:
    """Raise ValueError when an ``angles_deg`` list does not have ``count`` entries."""
    if angles is not None and len(angles) != count:
        raise ValueError(
            f"angles_deg has {plural(len(angles), 'entry', 'entries')} but count is {count}"
        )
