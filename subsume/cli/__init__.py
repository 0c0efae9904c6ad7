"""The ``subsume`` command line.

Exit status: 0 done, 2 bad config or usage, 1 runtime failure. User mistakes get a clear
message and never a Python traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from subsume.argtypes import add_set_option, number, run_duration
from subsume.cli.run import cmd_run
from subsume.errors import SubsumeError, UsageError
from subsume.outputs import add_force_option
from subsume.text import printable
from subsume.version import __version__

__all__ = ["main"]

#: Commands that live in their own modules; each module has ``add_parsers(subparsers)``
#: and must import its heavy dependencies (matplotlib, dask) only inside the command.
COMMAND_MODULES: tuple[str, ...] = (
    "subsume.observe.view",
    "subsume.batch.commands",
    "subsume.observe.commands",
    "subsume.observe.compare",
    "subsume.schema.commands",
    "subsume.hardware.commands",
    "subsume.serve.commands",
    "subsume.backends.ros2.commands",
)
#: Optional dependencies by top-level module, and the extra that installs each.
OPTIONAL_MODULES = {
    "serial": "serial",
    "serial_asyncio_fast": "serial",
    "matplotlib": "plot",
    "PIL": "plot",
    "rich": "plot",
    "dask": "cluster",
    "distributed": "cluster",
    "pyarrow": "cluster",
    "rerun": "rerun",
    "foxglove": "mcap",
    "rclpy": "ros2",
    "std_msgs": "ros2",
    "sensor_msgs": "ros2",
    "geometry_msgs": "ros2",
    "nav_msgs": "ros2",
    "diagnostic_msgs": "ros2",
    "rosgraph_msgs": "ros2",
    "gpiozero": "gpio",
    "pyfirmata2": "firmata",
    "gymnasium": "gym",
    "onnxruntime": "onnx",
    "aiohttp": "serve",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _verbose_option() -> argparse.ArgumentParser:
    # No default: a subcommand's ``-v`` cannot undo one given before the subcommand.
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="log more"
    )
    return common


class _CommandParser(_Parser):
    """A subcommand's parser: it takes ``-v`` too (``subsume run f.yaml -v``), through
    argparse's ``parents``; its own subcommands (``arena generate``) are built the same way."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["parents"] = [*kwargs.get("parents", ()), _verbose_option()]
        super().__init__(*args, **kwargs)


#: What ``subsume --help`` says first and last (plain text: argparse prints it as it is).
DESCRIPTION = (
    "Subsumption-architecture robots from YAML: check a robot file, run it in simulation or"
    " on hardware, and look at the run."
)
EPILOG = (
    "Start with: subsume run robots/robot4.yaml (see README.md and docs/tutorial.md);"
    " subsume COMMAND --help for each command. Exit status: 0 done, 1 the run failed,"
    " 2 bad input (a located one-line message, no traceback)."
)

_positive = number(float, gt=0)
_probability = number(float, ge=0, le=1)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="subsume", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"subsume {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log more")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_CommandParser)

    p = sub.add_parser("check", help="validate robot and arena files")
    p.add_argument("files", nargs="+", type=Path)
    p.add_argument("--strict", action="store_true", help="treat lint warnings as errors")
    p.add_argument(
        "--device",
        metavar="PORT",
        help="also read the device's manifest on PORT and compare it with the robot file",
    )
    p.add_argument("--baud", type=int, help="serial baud rate for --device")
    p.add_argument(
        "--trace", type=Path, help="also lint a run of the robot: warn about chatter in it"
    )
    p.add_argument(
        "--pins",
        action="store_true",
        help="print the pins the robot file asks of its board against what the board offers",
    )
    p.add_argument(
        "--backend",
        metavar="NAME",
        help="with --pins: this backend's settings (default: every one with pins of its own)",
    )
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("schema", help="print the JSON Schema of robot (or arena) files")
    p.add_argument("--arena", action="store_true", help="the schema of arena files instead")
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("run", help="run a robot (simulated by default)")
    p.add_argument(
        "config",
        type=Path,
        nargs="?",
        help="robot file (none: run the robots the --arena file places, docs/multi-robot.md)",
    )
    p.add_argument(
        "--backend",
        metavar="NAME",
        help="use this backend instead of the robot file's backend: type"
        " (sim, serial, firmware, fake, or one a plug-in registers)",
    )
    p.add_argument("--arena", type=Path, help="arena file (sim and firmware backends)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--duration",
        type=run_duration,
        default=None,
        metavar="SECONDS",
        help="seconds (default 300), or inf: until Ctrl-C or SIGTERM (hardware, --realtime)",
    )
    add_set_option(
        p,
        "change a field of the robot file, as batch --set does"
        " (behaviours.goal_seeking.params.ambient=0.2); the value is YAML",
    )
    p.add_argument("--realtime", action="store_true", help="pace the simulation to the clock")
    p.add_argument("--trace", type=Path, help="write a JSON Lines trace here")
    add_force_option(
        p,
        "let --trace replace a file that is not a trace, and --plot and --rerun save an"
        " existing file (docs/outputs.md)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--live", action="store_true", help="live terminal view (implies --realtime)")
    p.add_argument(
        "--watch",
        action="store_true",
        help="reload the robot file when it changes (with --realtime, --live or hardware)",
    )
    p.add_argument(
        "--plot", type=Path, metavar="FILE", help="after the run, draw it (needs --trace)"
    )
    p.add_argument(
        "--rerun",
        nargs="+",
        metavar="MODE",
        help="stream the run to Rerun: 'spawn' a viewer, 'save FILE.rrd', or 'connect [ADDR]'"
        " (needs the 'rerun' extra)",
    )
    p.add_argument("--port", help="serial port (serial backend)")
    p.add_argument("--baud", type=int, help="serial baud rate (serial backend)")
    p.add_argument("--elf", type=Path, help="compiled firmware to run (firmware backend)")
    p.add_argument(
        "--mock-pins",
        action="store_true",
        help="gpio backend: on gpiozero's mock pins, driven by the simulator in virtual time",
    )
    p.add_argument(
        "--namespace", metavar="NS", help="ROS 2 namespace (ros2 backend; default: robot's name)"
    )
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("emulate", help="emulated firmware of a robot file on a pseudo-terminal")
    p.add_argument("robot", nargs="?", type=Path, help="robot file (default: robots/robot4.yaml)")
    p.add_argument("--config", type=Path, help="robot file, as ROBOT")
    p.add_argument(
        "--firmata",
        action="store_true",
        help="a board running StandardFirmata, wired as the robot file's hardware: section",
    )
    p.add_argument(
        "--baud",
        type=number(int, gt=0),
        default=None,
        help="--firmata: pace the board's output to this speed",
    )
    p.add_argument("--arena", type=Path, help="arena file (default: the robot file's own)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--corrupt-rate", type=_probability, default=0.0)
    p.add_argument("--drop-rate", type=_probability, default=0.0)
    p.add_argument("--freeze-after", type=_positive, default=None)
    p.add_argument("--unplug-after", type=_positive, default=None)
    p.set_defaults(func=cmd_emulate)

    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).add_parsers(sub)
    return parser


def cmd_check(args: argparse.Namespace) -> int:
    from subsume.core.files import (
        file_kind,
        named_file_problems,
        validate_arena,
        validate_robot,
    )
    from subsume.errors import ConfigError
    from subsume.observe.lint import lint, lint_trace
    from subsume.schema.loader import read_document

    status = 0
    for path in args.files:
        try:
            doc = read_document(path)
            kind = file_kind(doc)
            if kind == "robot":
                robot = validate_robot(doc)
                if missing := named_file_problems(robot, doc):
                    raise ConfigError(missing)
                warnings = lint(robot, doc)
                if args.trace is not None:
                    warnings.extend(lint_trace(robot, doc, args.trace))
                for warning in warnings:
                    print(printable(str(warning)), file=sys.stderr)
                if warnings and args.strict:
                    status = 2  # --strict: a warning fails the check like an error
                else:
                    print(printable(f"{path}: ok: {_robot_summary(robot)}"))
                if args.device:
                    status = max(status, _check_device(path, robot, args.device, args.baud))
                if args.pins:
                    status = max(status, _check_pins(path, robot, args.backend))
            else:
                arena = validate_arena(doc)
                _check_arena_fits_default_body(doc, arena)
                team = ""
                if arena.robots:
                    from subsume.team import TeamRun

                    # Every robot file loads, and seed 0's placement finds room for all.
                    placed = TeamRun(path, arena=arena, seed=0, duration_s=1.0).members
                    team = f"; places {len(placed)} robots"
                print(printable(f"{path}: ok: {_arena_summary(arena)}{team}"))
        except ConfigError as exc:
            print(printable(str(exc)), file=sys.stderr)
            status = 2
    return status


def _check_device(path: Path, robot: Any, port: str, baud: int | None) -> int:
    """``check --device``: print the device's manifest and its differences from the file."""
    import asyncio

    from subsume.backends.serial.probe import probe

    result = asyncio.run(probe(robot, port, baud=baud))
    # The device's strings (names, kinds, firmware id) are untrusted bytes: escape them.
    for line in result.lines:
        print(printable(line))
    if result.differences:
        for line in result.differences:
            print(printable(f"{path}: device: {line}"), file=sys.stderr)
        return 2
    return 0


def _check_pins(path: Path, robot: Any, backend: str | None) -> int:
    """``check --pins``: each backend's pin table; 2 when the board cannot do what is asked."""
    from subsume.core.session import backend_config
    from subsume.schema.backend import BackendConfig, RunContext

    def has_pins(cfg: BackendConfig) -> bool:
        return type(cfg).pin_report is not BackendConfig.pin_report

    if backend is not None:
        configs = [backend_config(robot, backend)]
    else:
        configs = [c for c in (robot.backend, *robot.backends) if has_pins(c)] or [robot.backend]
    status = 0
    context = RunContext(robot_file=path)
    for cfg in configs:
        rows = cfg.pin_report(robot, context)
        table = [("pin", "wanted", "offered", "ok")]
        table += [(r.pin, r.wanted, r.offered, "ok" if r.ok else "NO") for r in rows]
        widths = [max(len(row[i]) for row in table) for i in range(3)]
        print(printable(f"{path}: pins of backend {cfg.type}:"))
        for row in table:
            cells = [cell.ljust(width) for cell, width in zip(row, widths, strict=False)]
            print(printable("  " + "  ".join([*cells, row[3]])))
        if not all(r.ok for r in rows):
            status = 2
            bad = sum(not r.ok for r in rows)
            print(
                printable(f"{path}: backend {cfg.type}: {bad} of {len(rows)} pins not offered"),
                file=sys.stderr,
            )
    return status


def _check_arena_fits_default_body(doc: Any, arena: Any) -> None:
    """Build the arena's world once with a default body: catches a start inside a bucket."""
    from subsume.backends.sim.world import World
    from subsume.errors import ConfigError
    from subsume.schema.robot import BodyConfig

    try:
        World(arena, BodyConfig(), {}, seed=0)
    except ValueError as exc:
        raise ConfigError([doc.problem(("start",), str(exc))]) from None


def _robot_summary(cfg: Any) -> str:
    layers = sorted(cfg.behaviours, key=lambda b: b.priority, reverse=True)
    stack = " > ".join(f"{b.name}({b.priority})" for b in layers)
    from subsume.text import plural

    sensors = ", ".join(
        f"{n}x{k}" if (k := _reading_size(s)) > 1 else n for n, s in cfg.sensors.items()
    )
    # Wires and the trigger only when used, so a strict-priority robot's line stays as it was.
    verbs = {"suppress": "suppresses", "inhibit": "inhibits"}
    wires = "".join(f"; {w.spec.by} {verbs[w.kind]} {w.spec.of}" for w in cfg.wires)
    trigger = "" if cfg.motor.trigger == "periodic" else f" ({cfg.motor.trigger})"
    return (
        f"robot '{cfg.robot}': {plural(len(layers), 'behaviour')}: {stack};"
        f" sensors: {sensors or 'none'};"
        f" {plural(len(cfg.motor.moves), 'move')} at {cfg.motor.rate_hz:g} Hz{trigger};"
        f" backend {cfg.backend.type}{wires}"
    )


def _reading_size(sensor: Any) -> int:
    """How many values a behaviour sees in one reading: a bumper's two switches are two, an
    odometer's pose three (from two raw counters), a plug-in kind's ``elements()``."""
    value = sensor.initial_value()
    return len(value) if isinstance(value, tuple | list) else int(sensor.elements())


def _arena_summary(arena: Any) -> str:
    from subsume.text import plural

    w, h = arena.size_m
    return (
        f"arena '{arena.name}': {w:g} m x {h:g} m, {plural(len(arena.lamps), 'lamp')},"
        f" {plural(len(arena.buckets), 'bucket')}, {plural(len(arena.rocks), 'rock')}"
    )


def cmd_schema(args: argparse.Namespace) -> int:
    if args.arena:
        from subsume.schema.arena import arena_schema

        schema = arena_schema()
    else:
        from subsume.schema.robot import robot_schema

        schema = robot_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    print(json.dumps(schema, indent=2, sort_keys=True))
    return 0


def cmd_emulate(args: argparse.Namespace) -> int:
    if args.robot is not None:
        if args.config is not None and args.config != args.robot:
            raise UsageError("give the robot file once: ROBOT or --config ROBOT")
        args.config = args.robot
    if args.firmata:
        serial_only = [
            f"--{name.replace('_', '-')}"
            for name in ("corrupt_rate", "drop_rate", "freeze_after")
            if getattr(args, name)
        ]
        if serial_only:
            raise UsageError(f"{', '.join(serial_only)}: for the serial emulator, not --firmata")
        from subsume.backends.firmata.emulator import main as firmata_main

        return firmata_main(args)
    if args.baud is not None:
        raise UsageError("--baud paces the --firmata board's output; the serial emulator has none")
    from subsume.backends.serial.emulator import main as emulate_main

    return emulate_main(args)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="subsume: %(levelname)s: %(message)s",
    )
    before = _abandoned()
    code = _dispatch(args)
    if _abandoned() > before or _stray_threads():
        # This run gave up on a task that ignored cancellation. A normal exit would collect
        # it, and Python closes a coroutine by running its code again: one that catches
        # everything would then never let the process end. Leave at once. So too when a
        # plug-in left a thread that is not a daemon: Python would wait for it forever.
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)
    return code


def _checkout() -> Path | None:
    """The source checkout this package runs from (an editable install), if it is one."""
    import subsume

    root = Path(subsume.__file__).resolve().parent.parent
    pyproject = root / "pyproject.toml"
    try:
        if 'name = "subsume-robotics"' in pyproject.read_text(encoding="utf-8"):
            return root
    except OSError:
        pass
    return None


def install_command(extra: str) -> str:
    """How to install an extra here: from the checkout, or from PyPI when installed from it.

    ``pip install 'subsume-robotics[plot]'`` from a checkout would fetch the released
    package from PyPI next to the working copy, or fail without a network.
    """
    checkout = _checkout()
    pypi = f"pip install 'subsume-robotics[{extra}]'"
    if checkout is None:
        return pypi
    pip = Path(sys.executable).with_name("pip")
    shown = os.path.relpath(pip) if pip.is_relative_to(Path.cwd()) else str(pip)
    return f"{shown} install -e '{checkout}[{extra}]' (this checkout; from PyPI: {pypi})"


def _dispatch(args: argparse.Namespace) -> int:
    """Run the command; every error becomes its one line and exit status."""
    try:
        code: int = args.func(args)
    except SubsumeError as exc:
        text = f"subsume: {exc}" if not _is_located(exc) else str(exc)
        print(printable(text), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("subsume: interrupted", file=sys.stderr)
        return 130
    except ImportError as exc:
        root = (exc.name or "").split(".")[0]
        if root not in OPTIONAL_MODULES:
            raise
        print(
            f"subsume: this needs the optional dependency '{root}', which is not installed;"
            f" install it with: {install_command(OPTIONAL_MODULES[root])}",
            file=sys.stderr,
        )
        return 2
    except BrokenPipeError:
        return 1
    except Exception as exc:
        # A failure while running (not a user mistake): say what broke in one line; the
        # traceback is for developers, with --verbose.
        if args.verbose:
            raise
        print(f"subsume: run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return code


def _abandoned() -> int:
    vtime = sys.modules.get("subsume.core.vtime")  # not imported: no run, nothing abandoned
    return 0 if vtime is None else int(vtime.abandoned())


def _stray_threads() -> bool:
    plugins = sys.modules.get("subsume.schema.plugins")
    return plugins is not None and bool(plugins.stray_threads())


def _is_located(exc: SubsumeError) -> bool:
    from subsume.errors import ConfigError

    return isinstance(exc, ConfigError)
