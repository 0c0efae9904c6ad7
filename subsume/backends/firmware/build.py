"""Building a robot's firmware on first use: the ``.elf`` that ``--backend firmware`` runs.

A run that names no firmware runs what ``make -C firmware`` builds for its robot, from the
sketch folder ``firmware/ROBOT/``. When that ``.elf`` is missing or older than a file of its
folder, it is built with the folder's own Makefile (Debian's AVR toolchain and arduino-mk, as
``scripts/install-firmware-tools.sh`` installs them), with a one-line note on stderr.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import TextIO

from subsume.errors import BackendError

__all__ = ["ARDUINO_MK", "INSTALL_SCRIPT", "ensure_built", "stale_reason"]

#: The install script that brings the AVR toolchain, named in the error when it is missing.
INSTALL_SCRIPT = "scripts/install-firmware-tools.sh"
#: arduino-mk's makefile, which each sketch's Makefile includes.
ARDUINO_MK = Path("/usr/share/arduino/Arduino.mk")
#: What a sketch folder's build reads: its sketch, headers and Makefile (not its build folder).
_SOURCE_SUFFIXES = frozenset({".ino", ".h", ".hpp", ".c", ".cpp", ".S"})
#: A build of the reference firmware takes about 10 s; this is for a machine far slower.
_BUILD_TIMEOUT_S = 600


def _sources(sketch: Path) -> list[Path]:
    return sorted(
        p
        for p in sketch.iterdir()
        if p.is_file() and (p.suffix in _SOURCE_SUFFIXES or p.name == "Makefile")
    )


def stale_reason(sketch: Path, elf: Path) -> str | None:
    """Why ``elf`` needs building from ``sketch`` (``missing``, ``older than X``), or None."""
    if not elf.is_file():
        return "missing"
    built = elf.stat().st_mtime
    newer = [p for p in _sources(sketch) if p.stat().st_mtime > built]
    return f"older than {newer[0].name}" if newer else None


def ensure_built(sketch: Path, elf: Path, *, note: TextIO | None = None) -> Path:
    """``elf``, built first from the sketch folder ``sketch`` when missing or stale.

    A folder that is not there is left to the caller (its error names the file). Raises
    :class:`BackendError` when the toolchain is missing or the build fails.
    """
    if not (sketch / "Makefile").is_file():
        return elf
    reason = stale_reason(sketch, elf)
    if reason is None:
        return elf
    if shutil.which("avr-gcc") is None or not ARDUINO_MK.is_file():
        raise BackendError(
            f"firmware {elf} is {reason} and cannot be built here: the AVR toolchain"
            f" (avr-gcc, arduino-mk) is not installed; run {INSTALL_SCRIPT}"
        )
    out = note if note is not None else sys.stderr
    print(f"subsume: building {elf.name} ({reason}) with make -C {sketch}", file=out, flush=True)
    try:
        result = subprocess.run(
            ["make", "-C", str(sketch)],
            capture_output=True,
            text=True,
            timeout=_BUILD_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise BackendError(f"building {elf} failed: {exc}") from None
    if result.returncode != 0 or not elf.is_file():
        lines = (result.stderr or result.stdout).strip().splitlines()
        last = lines[-1] if lines else f"make exited {result.returncode}"
        raise BackendError(f"building {elf} with make -C {sketch} failed: {last}")
    return elf
