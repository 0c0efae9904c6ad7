"""``subsume firmware ROBOT -o DIR``: write the robot's firmware as a buildable sketch folder.

Listed in :data:`subsume.cli.COMMAND_MODULES`; see ``docs/hardware.md``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from subsume.outputs import add_force_option, output_path

__all__ = ["add_parsers", "cmd_firmware"]


def add_parsers(subparsers: Any) -> None:
    """Register ``firmware``."""
    p = subparsers.add_parser(
        "firmware",
        help="write a robot's firmware (a sketch folder) from its hardware: section",
        description=(
            "Write DIR/NAME.ino (the generic protocol-v2 firmware; NAME is DIR's name, as the"
            " Arduino IDE wants), DIR/robot_config.h (the robot's manifest and pins) and"
            " DIR/Makefile (Debian's arduino-mk: make, make upload). The firmware's manifest"
            " is the robot file's, so the host drives it without a difference. DIR is a new"
            " or empty folder, or one this command wrote before (docs/outputs.md)."
        ),
    )
    p.add_argument("robot", type=Path, help="robot file with a hardware: section")
    p.add_argument(
        "-o",
        "--output",
        type=output_path,
        required=True,
        metavar="DIR",
        help="sketch folder to write",
    )
    add_force_option(
        p,
        "write into DIR even when it is the current folder or holds other files, replacing"
        " its Makefile and the rest (never through a symbolic link)",
    )
    p.add_argument(
        "--build",
        action="store_true",
        help="then build it with make (Debian's AVR toolchain) and print its size",
    )
    p.set_defaults(func=cmd_firmware)


def cmd_firmware(args: argparse.Namespace) -> int:
    from subsume.backends.serial.manifest import manifest_for
    from subsume.core.files import validate_robot
    from subsume.errors import ConfigError, UsageError
    from subsume.hardware.firmware import (
        FirmwareError,
        build_sketch,
        firmware_size,
        sketch_target,
        write_sketch,
    )
    from subsume.schema.loader import read_document
    from subsume.text import plural

    try:
        target = sketch_target(args.output, force=args.force)  # before any work
    except FirmwareError as exc:
        raise UsageError(f"{args.output}: {exc}") from None
    doc = read_document(args.robot)
    robot = validate_robot(doc)
    if robot.hardware is None:
        raise ConfigError(
            [
                doc.problem(
                    (),
                    "no hardware: section, so there is no firmware to write; add the board"
                    " and its pins (docs/hardware.md)",
                )
            ]
        )
    try:
        written = write_sketch(robot, target, origin=_shown(args.robot))
    except FirmwareError as exc:
        where = ("sensors",) if "SENSORS frame" in str(exc) else ()
        if not where:
            raise UsageError(f"{args.output}: {exc}") from None
        raise ConfigError([doc.problem(where, str(exc))]) from None
    manifest = manifest_for(robot)
    hw = robot.hardware
    print(
        f"{args.output}: firmware for '{robot.robot}' on a {hw.board}:"
        f" {plural(len(robot.sensors), 'sensor')}, manifest {len(manifest.encode())} bytes"
        f" (hash {manifest.hash:08x});"
        f" {', '.join(p.name for p in written)}"
        + ("" if args.build else f"; build it with: make -C {args.output}")
    )
    if args.build:
        try:
            elf = build_sketch(args.output, hw.board_spec)
            flash, ram = firmware_size(elf, hw.board_spec)
        except FirmwareError as exc:
            raise UsageError(str(exc)) from None
        print(
            f"{elf}: {flash} bytes of flash, {ram} bytes of RAM;"
            f" flash it with: make -C {args.output} upload"
        )
    return 0


def _shown(path: Path) -> str:
    """The robot file's path as the generated headers name it: relative where it can be."""
    try:
        return os.path.relpath(path)
    except ValueError:
        return str(path)
