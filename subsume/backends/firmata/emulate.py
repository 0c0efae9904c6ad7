"""``subsume emulate ROBOT --firmata``: one StandardFirmata board on a pseudo-terminal, with the
simulated robot behind it, until SIGINT or SIGTERM."""

from __future__ import annotations

import argparse

from subsume.backends.firmata.emulator import FirmataEmulator
from subsume.errors import UsageError

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    """``subsume emulate ROBOT --firmata``: serve one board until SIGINT or SIGTERM."""
    from subsume.backends.serial.emulator import emulated_robot, emulator_arena
    from subsume.core.files import load_arena
    from subsume.errors import BackendError

    config_path, config = emulated_robot(args)
    if config.hardware is None:
        raise UsageError(
            f"{config_path} has no hardware: section, so there is no board to emulate:"
            " add one (docs/hardware.md)"
        )
    arena = load_arena(emulator_arena(config, config_path, getattr(args, "arena", None)))
    try:
        emulator = FirmataEmulator(
            config,
            arena,
            seed=getattr(args, "seed", 0) or 0,
            unplug_after=getattr(args, "unplug_after", None),
            baud=getattr(args, "baud", None),
        )
    except BackendError as exc:
        raise UsageError(str(exc)) from None
    return emulator.serve_in_foreground(
        lambda s: (
            f"sent {s['analog_reports']} analog and {s['digital_reports']} digital"
            f" reports, received {s['pwm_writes']} PWM and {s['digital_writes']} digital writes,"
            f" lamps reached {s['lamps_reached']}"
        )
    )
