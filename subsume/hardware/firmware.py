"""The firmware of a robot file: one generic sketch and a header generated from the file.

:func:`sketch_files` gives the files of a buildable Arduino sketch folder: the generic
protocol-v2 firmware (``sketch/firmware.ino``, package data, the same for every robot), the
robot's ``robot_config.h`` (its manifest's bytes, the pin of every sensor element and motor
driver input) and a ``Makefile`` for Debian's arduino-mk. The manifest's bytes come from
:func:`subsume.backends.serial.manifest.manifest_for`, the function the host compares a
device's manifest with, so a board running the firmware agrees with its robot file by
construction.

Nothing here knows a sensor kind: each kind's ``board_input`` (analog, digital, counter)
and ``wire()`` say how it is read and packed.

No text from outside reaches a generated file as it is: a C comment gets it through
:func:`c_comment`, a Makefile comment through :func:`make_comment`, and the one word in
Make's or C's own syntax, the sketch's name, must be made of letters, digits, ``_ . -``.
Every other value there comes from the board's table or is a number.

Example::

    >>> from subsume.core.files import load_robot
    >>> files = sketch_files(load_robot("robots/wallfollower.yaml"), name="wallfollower")
    >>> sorted(files)
    ['Makefile', 'robot_config.h', 'wallfollower.ino']
    >>> "SENSOR_PINS[] = {A0, A1, A2, 3, 4};" in files["robot_config.h"]
    True
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from subsume.backends.serial.manifest import MANIFEST_CHUNK, Manifest, manifest_for
from subsume.outputs import FolderOutput
from subsume.schema.board import Board
from subsume.schema.hardware import HardwareConfig, MotorDriverPins

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = [
    "SERIAL_BAUD",
    "FirmwareError",
    "build_dir",
    "build_sketch",
    "c_comment",
    "firmware_size",
    "is_sketch_folder",
    "make_comment",
    "sketch_file_names",
    "sketch_files",
    "sketch_name",
    "sketch_target",
    "toolchain_missing",
    "write_sketch",
]

SERIAL_BAUD = 115200
"""The firmware's baud rate (8N1): the serial backend's default."""

_WIDTH = {"u8": 1, "u16": 2, "i16": 2, "u32": 4, "i32": 4, "bits": 0}
_ATTACH = {"analog": "ATTACH_ANALOG", "digital": "ATTACH_DIGITAL", "counter": "ATTACH_COUNTER"}


#: A sketch's name: it is a file name, ``TARGET`` in the Makefile and a word in its comments.
_SKETCH_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
#: How :func:`make_comment` shows what is not printable ASCII. A backslash is shown as an
#: escape too, so none is ever last on a line, where C and Make would join the next line on.
_SHOWN = {"\n": "\\n", "\r": "\\r", "\t": "\\t", "\\": "\\x5c"}


class FirmwareError(ValueError):
    """The robot file cannot become firmware (no ``hardware:``, readings too long)."""


def make_comment(text: str) -> str:
    r"""``text`` as inert words of a Makefile comment: one line of printable ASCII.

    A line break, a backslash and every character outside printable ASCII is shown as a C-style
    escape, so the text cannot end the comment or continue it onto the next line; ``$`` stays,
    as Make expands nothing in a comment.

    >>> make_comment("d\n$(shell id)\\")
    'd\\n$(shell id)\\x5c'
    """
    return "".join(
        ch if " " <= ch <= "~" and ch != "\\" else _SHOWN.get(ch) or _code_point(ch) for ch in text
    )


def c_comment(text: str) -> str:
    r"""``text`` as inert words of a C or C++ comment, ``//`` or ``/* */``, anywhere on its line.

    :func:`make_comment`'s one line, with ``*/`` (the end of a block comment) and ``??`` (a
    trigraph's start; ``??/`` is a backslash) broken by a backslash.

    >>> c_comment("*/ #error x ??/")
    '*\\/ #error x ?\\?/'
    """
    return re.sub(r"\?(?=\?)", r"?\\", make_comment(text).replace("*/", "*\\/"))


def _code_point(ch: str) -> str:
    n = ord(ch)
    return f"\\x{n:02x}" if n < 0x100 else f"\\u{n:04x}" if n < 0x10000 else f"\\U{n:08x}"


def _checked_name(name: str) -> str:
    if not _SKETCH_NAME.fullmatch(name):
        raise FirmwareError(
            f"'{make_comment(name)}' cannot name a sketch: use a folder named with letters,"
            " digits, _ . -"
        )
    return name


def sketch_name(folder: Path) -> str:
    """The sketch's name: its folder's (the Arduino IDE opens ``NAME/NAME.ino`` only)."""
    return _checked_name(folder.resolve().name)


def firmware_source() -> str:
    """The generic firmware's C++ source (package data)."""
    return (resources.files("subsume.hardware") / "sketch" / "firmware.ino").read_text(
        encoding="utf-8"
    )


def sketch_files(config: RobotConfig, *, name: str, origin: str = "") -> dict[str, str]:
    """The sketch folder's files by name: ``NAME.ino``, ``robot_config.h``, ``Makefile``.

    ``origin`` (the robot file's path) is named, escaped, in the generated files' headers.
    Raises :class:`FirmwareError` when ``name`` is not a sketch's name, the file has no
    ``hardware:`` section or its readings do not fit one SENSORS frame. The wiring itself was
    checked when the file was loaded.
    """
    _checked_name(name)
    hw = config.hardware
    if hw is None:
        raise FirmwareError(
            "the robot file has no hardware: section; add the board and its pins (docs/hardware.md)"
        )
    try:
        manifest = manifest_for(config)
    except ValueError as exc:
        raise FirmwareError(str(exc)) from None
    source = origin or config.robot
    return {
        f"{name}.ino": firmware_source(),
        "robot_config.h": robot_config_h(config, hw, manifest, source),
        "Makefile": makefile(hw, name, source),
    }


def write_sketch(
    config: RobotConfig, folder: Path | FolderOutput, *, origin: str = "", force: bool = False
) -> list[Path]:
    """Write the sketch folder (created if need be); return the files written.

    As :mod:`subsume.outputs` writes a folder: each file whole or the folder as it was, never
    into a folder holding anything but an earlier sketch unless ``force``, never through a
    symbolic link.
    """
    target = folder if isinstance(folder, FolderOutput) else sketch_target(folder, force=force)
    files = sketch_files(config, name=sketch_name(target.path), origin=origin)
    return target.write(files)


def sketch_file_names(name: str) -> tuple[str, ...]:
    """The files of sketch ``name``'s folder (the keys of :func:`sketch_files`)."""
    return (f"{name}.ino", "robot_config.h", "Makefile")


def sketch_target(folder: Path, *, force: bool = False) -> FolderOutput:
    """``folder`` checked as a sketch folder to write, before any work (:func:`write_sketch`)."""
    return FolderOutput.check(
        folder,
        sketch_file_names(sketch_name(folder)),
        what="the sketch",
        force=force,
        ours=is_sketch_folder,
        ours_is="'subsume firmware' wrote",
    )


#: What the generated files' first line says (robot_config.h's, the Makefile's).
_GENERATED = "Generated by `subsume firmware`"


def is_sketch_folder(folder: Path) -> bool:
    """True when ``folder`` holds only what ``subsume firmware`` wrote there and the build
    made of it: the sketch's three files, as generated, and ``build-*`` folders."""
    ours = set(sketch_file_names(folder.resolve().name))
    first_lines = {
        f"{folder.resolve().name}.ino": firmware_source().partition("\n")[0],
        "robot_config.h": _GENERATED,
        "Makefile": _GENERATED,
    }
    with os.scandir(folder) as it:
        entries = list(it)
    seen = False
    for entry in entries:
        if entry.name.startswith("build-") and entry.is_dir(follow_symlinks=False):
            continue
        if entry.name not in ours or not entry.is_file(follow_symlinks=False):
            return False
        try:
            with open(entry.path, encoding="utf-8", errors="replace") as f:
                first = f.readline(4096)
        except OSError:
            return False
        if first_lines[entry.name] not in first:
            return False
        seen = seen or entry.name == "robot_config.h"
    return seen


def build_dir(board: Board) -> str:
    """The folder, inside the sketch folder, that the build writes (``build-uno``)."""
    return f"build-{board.name}"


#: What the build needs, and how to see it is there.
ARDUINO_DIR = Path("/usr/share/arduino")


def toolchain_missing() -> str | None:
    """Why the sketch cannot be built here (None: it can), as a sentence with its remedy."""
    if (
        shutil.which("avr-gcc") is None
        or shutil.which("make") is None
        or not (ARDUINO_DIR / "Arduino.mk").is_file()
        or not (ARDUINO_DIR / "hardware" / "arduino" / "avr" / "cores" / "arduino").is_dir()
    ):
        return (
            "Debian's AVR toolchain is not installed; install it with: sudo apt-get install"
            " gcc-avr avr-libc arduino-core-avr arduino-mk make"
        )
    return None


def build_sketch(folder: Path, board: Board) -> Path:
    """Build a sketch folder :func:`write_sketch` wrote, with ``make``; return its ``.elf``.

    Raises :class:`FirmwareError` when the toolchain is missing or the build fails.
    """
    missing = toolchain_missing()
    if missing is not None:
        raise FirmwareError(missing)
    result = subprocess.run(
        ["make", "-C", str(folder)], capture_output=True, text=True, check=False
    )
    if result.returncode != 0:
        lines = [ln for ln in (result.stderr or result.stdout).splitlines() if ln.strip()]
        last = lines[-1] if lines else f"exit status {result.returncode}"
        raise FirmwareError(f"building {folder} failed: {last}")
    return folder / build_dir(board) / f"{sketch_name(folder)}.elf"


def firmware_size(elf: Path, board: Board) -> tuple[int, int]:
    """Flash and RAM bytes of a built firmware, as ``avr-size`` counts them."""
    result = subprocess.run(
        ["avr-size", f"--mcu={board.mcu}", "-C", str(elf)],
        capture_output=True,
        text=True,
        check=False,
    )
    found = dict(re.findall(r"^(Program|Data):\s+(\d+) bytes", result.stdout, re.MULTILINE))
    if result.returncode != 0 or len(found) != 2:
        raise FirmwareError(f"avr-size could not read {elf}")
    return int(found["Program"]), int(found["Data"])


def robot_config_h(config: RobotConfig, hw: HardwareConfig, manifest: Manifest, origin: str) -> str:
    """The generated header: manifest bytes, channel table, counter and motor pins."""
    board = hw.board_spec
    data = manifest.encode()
    out = [
        f"// Generated by `subsume firmware` from {c_comment(origin)}; do not edit: change"
        " the robot",
        "// file's hardware: section and generate again (docs/hardware.md).",
        f"// Robot '{c_comment(config.robot)}' on an Arduino {board.name} ({board.mcu},"
        f" {board.f_cpu_hz // 1_000_000} MHz); manifest hash {manifest.hash:08x}.",
        "#pragma once",
        "",
        f"#define SERIAL_BAUD {SERIAL_BAUD}",
        f"#define DEFAULT_MOTOR_TIMEOUT_MS {manifest.motor_timeout_ms}",
        "",
        "// The manifest, byte for byte as subsume.backends.serial.manifest:manifest_for",
        "// makes it from the robot file: the device sends it in MANIFEST parts.",
        f"#define MANIFEST_SIZE {len(data)}",
        f"#define MANIFEST_CHUNK {MANIFEST_CHUNK}",
        "static const uint8_t MANIFEST[MANIFEST_SIZE] PROGMEM = {",
    ]
    for i in range(0, len(data), 12):
        out.append("    " + " ".join(f"0x{b:02x}," for b in data[i : i + 12]))
    out += ["};", ""]

    pins: list[str] = []
    counter_pins: list[str] = []
    counter_dirs: list[str] = []
    rows: list[str] = []
    for name, sensor in config.sensors.items():
        attach = sensor.board_input
        assert attach is not None  # hardware_problems refused the file otherwise
        wire = sensor.wire()
        wired = hw.sensors[name]
        names = [board.pin(p).c_name for p in wired.pins]
        if attach == "counter":
            first = len(counter_pins)
            counter_pins += names
            dirs = wired.direction_pins or []
            counter_dirs += [board.pin(p).c_name for p in dirs] or ["NO_PIN"] * len(names)
            where = f"counter {first}" + (f"..{first + len(names) - 1}" if len(names) > 1 else "")
            where += f" on {', '.join(wired.pins)}"
            if dirs:
                where += f", direction on {', '.join(dirs)}"
        else:
            first = len(pins)
            pins += names
            where = f"on {', '.join(wired.pins)}"
        about = f"{name}: {wire.count} x {sensor.kind}, {wire.encoding} {wire.unit}, {where}"
        rows.append(
            f"    {{{_ATTACH[attach]}, {_WIDTH[wire.encoding]}, {wire.count}, {first}}},"
            f"  // {c_comment(about)}"
        )
    out += [
        "// Each sensor in manifest order: how it attaches, bytes per value (0: bits), values,",
        "// its first pin in SENSOR_PINS (or its first counter).",
        f"#define READINGS_SIZE {manifest.readings_size}",
        f"#define CHANNEL_COUNT {len(rows)}",
        f"static const uint8_t SENSOR_PINS[] = {{{', '.join(pins) or 'NO_PIN'}}};",
        f"static const Channel CHANNELS[{max(len(rows), 1)}] = {{",
        *(rows or ["    {ATTACH_ANALOG, 0, 0, 0},  // none"]),
        "};",
        "",
        f"#define COUNTER_COUNT {len(counter_pins)}",
    ]
    if counter_pins:
        out += [
            f"#define COUNTER_PINS {{{', '.join(counter_pins)}}}",
            f"#define COUNTER_DIR_PINS {{{', '.join(counter_dirs)}}}",
        ]
    out += [
        "",
        "// The motor driver: PWM pin, direction pins (NO_PIN: a DIR + PWM driver), reversed.",
        _motor("LEFT", hw.motor.left, board),
        _motor("RIGHT", hw.motor.right, board),
        "",
    ]
    return "\n".join(out)


def _motor(side: str, m: MotorDriverPins, board: Board) -> str:
    dirs = [board.pin(p).c_name for p in m.direction_pins] + ["NO_PIN"]
    reversed_ = "true" if m.reversed else "false"
    return (
        f"static const MotorPins MOTOR_{side} = {{{board.pin(m.pwm_pin).c_name}, {dirs[0]},"
        f" {dirs[1]}, {reversed_}}};  // {c_comment(', '.join([m.pwm_pin, *m.direction_pins]))}"
    )


def makefile(hw: HardwareConfig, name: str, origin: str) -> str:
    """A Makefile that builds the sketch with Debian's arduino-mk (``make``, ``make upload``)."""
    board = hw.board_spec
    sub = f"BOARD_SUB    = {board.board_sub}\n" if board.board_sub else ""
    return f"""\
# Generated by `subsume firmware` from {make_comment(origin)}: builds this sketch with Debian's
# arduino-mk (apt-get install gcc-avr avr-libc arduino-core-avr arduino-mk).
#   make                 build {build_dir(board)}/{name}.hex and .elf
#   make upload          flash it with avrdude (MONITOR_PORT=/dev/ttyACM0 by default)
TARGET       = {name}
BOARD_TAG    = {board.board_tag}
{sub}OBJDIR       = {build_dir(board)}
ARDUINO_DIR ?= /usr/share/arduino
ARDUINO_LIBS =
MONITOR_PORT ?= /dev/ttyACM0

# Debian's avr-gcc 5.4 float.h defines DECIMAL_DIG for C99 only; the core's WString.cpp needs it.
CXXFLAGS_STD = -std=gnu++11
CPPFLAGS    += -DDECIMAL_DIG=__DECIMAL_DIG__

ifeq ($(wildcard $(ARDUINO_DIR)/Arduino.mk),)
$(error arduino-mk is missing: apt-get install gcc-avr avr-libc arduino-core-avr arduino-mk)
endif
include $(ARDUINO_DIR)/Arduino.mk
"""
