"""``subsume emulate ROBOT --firmata``: one StandardFirmata board on a pseudo-terminal, with the
simulated robot behind it, until SIGINT or SIGTERM."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from types import FrameType

from subsume.backends.firmata.emulator import FirmataEmulator
from subsume.errors import UsageError

__all__ = ["main"]


def main(args: argparse.Namespace) -> int:
    """``subsume emulate ROBOT --firmata``: serve one board until SIGINT or SIGTERM."""
    from subsume.backends.serial.emulator import emulator_arena
    from subsume.core.files import load_arena, load_robot
    from subsume.errors import BackendError

    given = getattr(args, "config", None)
    config_path = Path(given or "robots/robot4.yaml")
    if given is None and not config_path.exists():
        raise UsageError(f"no robot file given and there is no {config_path} here: give ROBOT")
    config = load_robot(config_path)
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
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {n: signal.signal(n, on_signal) for n in (signal.SIGINT, signal.SIGTERM)}
    try:
        emulator.start()
        print(f"port: {emulator.port}", flush=True)
        while not stop.is_set() and emulator.running:
            stop.wait(0.2)
    finally:
        emulator.stop()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    s = emulator.summary()
    how = "unplugged" if emulator.unplugged.is_set() else "stopped"
    print(
        f"firmata emulator {how}: sent {s['analog_reports']} analog and"
        f" {s['digital_reports']} digital reports, received {s['pwm_writes']} PWM and"
        f" {s['digital_writes']} digital writes, lamps reached {s['lamps_reached']}",
        file=sys.stderr,
    )
    if emulator.error is not None:
        print(f"subsume: emulator failed: {emulator.error}", file=sys.stderr)
        return 1
    return 0
