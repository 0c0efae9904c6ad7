"""The pins a robot file asks of a Raspberry Pi, checked against the board's pin map.

gpiozero knows every Pi's header (:class:`gpiozero.pins.pi.PiBoardInfo`): which physical
pins are GPIOs, which have a hardware PWM channel, which have a fixed pull-up. A robot file's
``gpio`` section is refused here, before anything moves, when a pin is not a GPIO of the
board, is used twice (the ADC's SPI pins count), asks for hardware PWM where there is none,
or names an ADC channel the chip does not have; each problem is one located line.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from subsume.backends.gpio.config import (
    BOARDS,
    AdcInput,
    ButtonInput,
    DistanceSensorInput,
    GpioBackendConfig,
    HBridgeMotorPins,
    LineSensorInput,
    RotaryEncoderInput,
)
from subsume.schema.backend import PinRow, RunContext

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = ["PinUse", "board_info", "gpio_problems", "pin_rows", "refuse_bad_pins", "uses"]

Loc = tuple[str | int, ...]

#: The SPI buses' pins by port: clock, MOSI, MISO, then the chip selects CE0, CE1, CE2.
_SPI_PINS = {0: (11, 10, 9, 8, 7), 1: (21, 20, 19, 18, 17, 16)}
#: What each device type reads, as the sensor kind's wire format names its raw unit.
_UNIT = {
    "adc": "adc",
    "line_sensor": "adc",
    "button": "switch",
    "rotary_encoder": "ticks",
    "distance_sensor": "us",
}


@dataclass(frozen=True)
class PinUse:
    """One pin the section asks for: where, what for, and what the pin must do."""

    loc: Loc  #: the field naming it, within the gpio section
    pin: int | str
    wanted: str
    pwm: bool = False  #: drives a motor's PWM
    floating: bool = False  #: read without the pull-up (a fixed pull-up breaks it)


def board_info(cfg: GpioBackendConfig) -> Any:
    """gpiozero's pin map of the board the section names."""
    from gpiozero.pins.pi import PiBoardInfo  # type: ignore[import-untyped]

    return PiBoardInfo.from_revision(int(BOARDS[cfg.board], 16))


def _motor_uses(cfg: GpioBackendConfig) -> Iterator[PinUse]:
    if cfg.motors is None:
        return
    for side in ("left", "right"):
        m = getattr(cfg.motors, side)
        at: Loc = ("motors", side)
        if isinstance(m, HBridgeMotorPins):
            yield PinUse((*at, "forward"), m.forward, f"{side} motor forward, PWM", pwm=True)
            yield PinUse((*at, "backward"), m.backward, f"{side} motor backward, PWM", pwm=True)
            if m.enable is not None:
                yield PinUse((*at, "enable"), m.enable, f"{side} motor enable, on")
        else:
            yield PinUse((*at, "phase"), m.phase, f"{side} motor phase, digital out")
            yield PinUse((*at, "enable"), m.enable, f"{side} motor enable, PWM", pwm=True)


def uses(cfg: GpioBackendConfig) -> list[PinUse]:
    """Every header pin the section uses: the ADC's SPI bus first (its pins are fixed, so a
    clash is the other wire's), then the motors, then the sensors."""
    out = list(_spi_uses(cfg))
    out.extend(_motor_uses(cfg))
    for name, s in cfg.sensors.items():
        at: Loc = ("sensors", name)
        if isinstance(s, ButtonInput):
            for i, p in enumerate(s.pins):
                out.append(PinUse((*at, "pins", i), p, f"{name}[{i}] switch, digital in"))
        elif isinstance(s, LineSensorInput):
            for i, p in enumerate(s.pins):
                use = f"{name}[{i}] line sensor, digital in"
                out.append(PinUse((*at, "pins", i), p, use, floating=True))
        elif isinstance(s, RotaryEncoderInput):
            for i, (a, b) in enumerate(s.pins):
                out.append(PinUse((*at, "pins", i, 0), a, f"{name}[{i}] encoder A, digital in"))
                out.append(PinUse((*at, "pins", i, 1), b, f"{name}[{i}] encoder B, digital in"))
        elif isinstance(s, DistanceSensorInput):
            for i, p in enumerate(s.echo_pins):
                use = f"{name}[{i}] HC-SR04 echo, digital in"
                out.append(PinUse((*at, "echo_pins", i), p, use, floating=True))
            for i, p in enumerate(s.trigger_pins):
                use = f"{name}[{i}] HC-SR04 trigger, digital out"
                out.append(PinUse((*at, "trigger_pins", i), p, use))
    return out


def _spi_uses(cfg: GpioBackendConfig) -> Iterator[PinUse]:
    if not any(isinstance(s, AdcInput) for s in cfg.sensors.values()):
        return
    spi = _SPI_PINS[cfg.adc.spi_port]
    bus = f"SPI{cfg.adc.spi_port}"
    for role, p in zip(("clock", "MOSI", "MISO"), spi[:3], strict=True):
        yield PinUse(("adc", "spi_port"), p, f"{cfg.adc.chip} {bus} {role}")
    if cfg.adc.spi_device + 3 < len(spi):
        select = spi[3 + cfg.adc.spi_device]
        yield PinUse(("adc", "spi_device"), select, f"{cfg.adc.chip} {bus} CE{cfg.adc.spi_device}")


def _find(board: Any, pin: int | str) -> Any:
    for _header, info in board.find_pin(pin):
        return info
    return None


def _offered(info: Any) -> str:
    if info is None:
        return "absent"
    if "gpio" not in info.interfaces:
        return f"{info.name}, not a GPIO"
    modes = ["digital in/out", "software PWM"]
    if "pwm" in info.interfaces:
        modes.append("hardware PWM")
    if info.pull == "up":
        modes.append("fixed pull-up")
    return ", ".join(modes)


def _hardware_pwm_pins(board: Any) -> str:
    names = sorted(
        {
            info.name
            for header in board.headers.values()
            for info in header.pins.values()
            if "pwm" in info.interfaces and "gpio" in info.interfaces
        },
        key=lambda n: int(n[4:]),
    )
    return ", ".join(names)


def _pin_problem(cfg: GpioBackendConfig, board: Any, use: PinUse, info: Any) -> str | None:
    if info is None:
        return f"pin {use.pin!r} is not on the {board.model}'s header (say GPIO17, or BOARD11)"
    if "gpio" not in info.interfaces:
        return (
            f"pin {use.pin!r} is {info.name} (physical pin {info.number}), not a GPIO pin:"
            " wire it to a GPIO"
        )
    if use.pwm and cfg.pwm == "hardware" and "pwm" not in info.interfaces:
        return (
            f"{info.name} has no hardware PWM channel (on the {board.model}:"
            f" {_hardware_pwm_pins(board)}): move the wire, or set pwm: software"
        )
    if use.floating and info.pull == "up":
        return (
            f"{info.name} has a fixed pull-up resistor, which holds this input high:"
            " use another pin"
        )
    return None


def gpio_problems(cfg: GpioBackendConfig, robot: RobotConfig) -> list[tuple[Loc, str]]:
    """Every problem of the section for ``robot``, each at the field to fix (section-relative)."""
    problems: list[tuple[Loc, str]] = []
    if cfg.motors is None:
        problems.append(((), "the gpio backend needs motors: {left: {...}, right: {...}}"))
    for name, sensor in robot.sensors.items():
        if name not in cfg.sensors:
            problems.append((("sensors",), f"sensor '{name}' has no pins here: add sensors.{name}"))
            continue
        wired = cfg.sensors[name]
        wire = sensor.wire()
        want = _UNIT[wired.device]
        if wire.unit != want:
            problems.append(
                (
                    ("sensors", name, "device"),
                    f"a {wired.device} does not read sensor '{name}' (kind {sensor.kind},"
                    f" raw unit {wire.unit})",
                )
            )
            continue
        problems.extend(_count_problems(name, wired, wire.count))
    for name in cfg.sensors:
        if name not in robot.sensors:
            known = ", ".join(robot.sensors) or "none"
            problems.append((("sensors", name), f"the robot has no sensor '{name}' ({known})"))
    problems.extend(_adc_problems(cfg))
    board = board_info(cfg)
    first: dict[str, PinUse] = {}
    for use in uses(cfg):
        info = _find(board, use.pin)
        if (message := _pin_problem(cfg, board, use, info)) is not None:
            problems.append((use.loc, message))
            continue
        before = first.setdefault(info.name, use)
        if before is not use:
            where = ".".join(map(str, before.loc))
            problems.append((use.loc, f"{info.name} is already used by {where} ({before.wanted})"))
    return problems


def _count_problems(name: str, wired: Any, count: int) -> list[tuple[Loc, str]]:
    if isinstance(wired, AdcInput):
        lists: list[tuple[str, int]] = [("channels", len(wired.channels))]
    elif isinstance(wired, DistanceSensorInput):
        lists = [("echo_pins", len(wired.echo_pins)), ("trigger_pins", len(wired.trigger_pins))]
    else:
        lists = [("pins", len(wired.pins))]
    return [
        (("sensors", name, field), f"sensor '{name}' has {count} elements, this lists {n}")
        for field, n in lists
        if n != count
    ]


def _adc_problems(cfg: GpioBackendConfig) -> list[tuple[Loc, str]]:
    problems: list[tuple[Loc, str]] = []
    chip = cfg.adc
    if chip.spi_port == 0 and chip.spi_device > 1:
        problems.append((("adc", "spi_device"), "SPI0 has chip selects CE0 and CE1 only"))
    seen: dict[int, Loc] = {}
    for name, s in cfg.sensors.items():
        if not isinstance(s, AdcInput):
            continue
        for i, ch in enumerate(s.channels):
            loc: Loc = ("sensors", name, "channels", i)
            if ch >= chip.channels:
                problems.append(
                    (loc, f"the {chip.chip} has channels 0 to {chip.channels - 1}, not {ch}")
                )
            elif ch in seen:
                where = ".".join(map(str, seen[ch]))
                problems.append((loc, f"{chip.chip} channel {ch} is already used by {where}"))
            else:
                seen[ch] = loc
    return problems


def section_loc(cfg: GpioBackendConfig, robot: RobotConfig) -> Loc | None:
    """Where the section sits in the robot file: ``backend`` or ``backends.K`` (None: the
    file has none, and these are the defaults)."""
    if robot.backend is cfg:
        return ("backend",)
    for k, other in enumerate(robot.backends):
        if other is cfg:
            return ("backends", k)
    return None


def _in_the_file(cfg: GpioBackendConfig, robot: RobotConfig) -> Loc:
    at = section_loc(cfg, robot)
    if at is None:
        from subsume.errors import UsageError

        raise UsageError(
            f"robot '{robot.robot}' has no gpio settings: add a `- {{type: gpio, motors: ...,"
            " sensors: ...}` entry to its backends: list (docs/hardware.md, Raspberry Pi GPIO)"
        )
    return at


def refuse_bad_pins(cfg: GpioBackendConfig, robot: RobotConfig, context: RunContext) -> None:
    """Raise one located ConfigError listing every problem of the section, if any."""
    problems = gpio_problems(cfg, robot)
    if not problems:
        return
    from subsume.errors import ConfigError

    at = _in_the_file(cfg, robot)
    if context.robot_file is None:
        raise ConfigError(
            [f"{'.'.join(map(str, (*at, *loc)))}: {message}" for loc, message in problems]
        )
    from subsume.schema.loader import read_document

    doc = read_document(context.robot_file)
    # In the file's order, as a reader fixes them.
    problems.sort(key=lambda p: doc.where((*at, *p[0])))
    raise ConfigError([doc.problem((*at, *loc), message) for loc, message in problems])


def pin_rows(cfg: GpioBackendConfig, robot: RobotConfig) -> list[PinRow]:
    """``check --pins``: every pin and ADC channel asked for, against the board's offer."""
    _in_the_file(cfg, robot)
    board = board_info(cfg)
    rows: list[PinRow] = []
    seen: set[str] = set()
    for use in uses(cfg):
        info = _find(board, use.pin)
        offered = _offered(info)
        ok = info is not None and "gpio" in info.interfaces
        if ok and use.pwm and cfg.pwm == "hardware" and "pwm" not in info.interfaces:
            ok, offered = False, f"{offered}; no hardware PWM"
        if ok and use.floating and info.pull == "up":
            ok = False
        name = str(use.pin) if info is None else info.name
        if ok and name in seen:
            ok, offered = False, f"{offered}; used twice"
        seen.add(name)
        shown = name if info is None else f"{name} (pin {info.number})"
        rows.append(PinRow(shown, use.wanted, offered, ok))
    chip = cfg.adc
    used: set[int] = set()
    for name, s in cfg.sensors.items():
        if not isinstance(s, AdcInput):
            continue
        for i, ch in enumerate(s.channels):
            there = ch < chip.channels
            offered = f"analog in, {chip.bits}-bit" if there else "absent"
            ok = there and ch not in used
            if there and not ok:
                offered += "; used twice"
            used.add(ch)
            rows.append(PinRow(f"{chip.chip} CH{ch}", f"{name}[{i}] analog", offered, ok))
    return rows
