"""An emulated AVR microcontroller (simavr), stepped only when asked: the firmware backend's board.

:class:`Avr` loads a compiled ``.elf`` into simavr through a small C shim (``avr.c`` next to this
module), built with the system's C compiler the first time it is needed and cached under
``~/.cache/subsume`` (``$XDG_CACHE_HOME``; ``$SUBSUME_CACHE_DIR`` overrides). Nothing runs on its
own: :meth:`Avr.run_until` executes instructions up to a cycle count, so the emulated board and
the simulator share one clock and a run is deterministic.

>>> avr = Avr("firmware/robot4/build-uno/robot4.elf")  # doctest: +SKIP
>>> avr.set_adc_mv(0, 2500)  # doctest: +SKIP
>>> avr.run_until(16_000)  # one millisecond at 16 MHz  # doctest: +SKIP
>>> avr.uart_pull()  # doctest: +SKIP
b'...'
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import struct
import subprocess
import tempfile
from pathlib import Path

from subsume.errors import BackendError

__all__ = ["SHIM_SOURCE", "Avr", "build_shim", "elf_problem", "shim_path"]

#: The shim's C source, shipped inside the package.
SHIM_SOURCE = Path(__file__).with_name("avr.c")
#: Where Debian's libsimavr-dev puts its headers (its parts include "sim_irq.h" unqualified).
SIMAVR_INCLUDE = "/usr/include/simavr"
#: simavr's run states that end a run for good (``cpu_Done``, ``cpu_Crashed`` in sim_avr.h).
_CPU_DONE = 6
_CPU_CRASHED = 7
_INSTALL_HINT = (
    "install a C compiler and simavr (apt-get install gcc simavr libsimavr-dev"
    " libsimavrparts1, or firmware/install-toolchain.sh --simavr as root)"
)

_lib: ctypes.CDLL | None = None


#: ``e_machine`` of an AVR ELF file.
EM_AVR = 83


def elf_problem(data: bytes) -> str | None:
    """What keeps ``data`` from being AVR firmware simavr can load, or None.

    simavr trusts the file: another machine's program crashes the host process, a cut-off
    one prints the simulator's own errors; so the header and every table it points to are
    checked first (32-bit little-endian ELF, machine AVR, program and section headers and
    each segment's bytes within the file).
    """
    if len(data) < 52 or data[:4] != b"\x7fELF":
        return "not an ELF file"
    (machine,) = struct.unpack_from("<H" if data[5] == 1 else ">H", data, 18)  # both classes
    if machine != EM_AVR:
        return f"a program for another processor (ELF machine {machine}), not AVR firmware"
    if data[4] != 1 or data[5] != 1:
        return "not a 32-bit little-endian ELF file, as AVR firmware is"
    phoff, shoff = struct.unpack_from("<II", data, 28)
    phentsize, phnum, shentsize, shnum = struct.unpack_from("<HHHxxH", data, 42)
    if phoff + phnum * phentsize > len(data) or shoff + shnum * shentsize > len(data):
        return "cut off: its header points past the end of the file"
    for k in range(phnum):
        offset, _, _, filesz = struct.unpack_from("<IIII", data, phoff + k * phentsize + 4)
        if offset + filesz > len(data):
            return "cut off: a segment of the program runs past the end of the file"
    return None


def _cache_dir() -> Path:
    given = os.environ.get("SUBSUME_CACHE_DIR")
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "subsume"


def shim_path() -> Path:
    """Where the shim built from this package's source lives (its name carries the source's
    hash, so an edited source is built afresh)."""
    digest = hashlib.sha256(SHIM_SOURCE.read_bytes()).hexdigest()[:12]
    return _cache_dir() / f"libsubsume_avr-{digest}.so"


def build_shim(target: Path | None = None) -> Path:
    """Compile the shim to ``target`` (default :func:`shim_path`); a BackendError if it cannot."""
    target = target or shim_path()
    if target.exists():
        return target
    wanted = os.environ.get("CC") or "cc"
    cc = shutil.which(wanted) or (None if "CC" in os.environ else shutil.which("gcc"))
    if cc is None:
        raise BackendError(
            f"the firmware backend needs a C compiler ({wanted}) to build its simavr shim:"
            f" {_INSTALL_HINT}"
        )
    if not Path(SIMAVR_INCLUDE, "sim_avr.h").exists():
        raise BackendError(
            f"the firmware backend needs simavr's headers ({SIMAVR_INCLUDE}): {_INSTALL_HINT}"
        )
    target.parent.mkdir(parents=True, exist_ok=True)
    # Built next to the target and renamed: two runs building at once never load half a file.
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
    os.close(fd)
    command = [
        cc,
        "-shared",
        "-fPIC",
        "-O2",
        f"-I{SIMAVR_INCLUDE}",
        str(SHIM_SOURCE),
        "-o",
        tmp,
        "-lsimavr",
    ]
    try:
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            # The last line says most often what is missing ("cannot find -lsimavr").
            first = (done.stderr.strip().splitlines() or ["no output"])[-1]
            raise BackendError(f"building the simavr shim failed ({first}): {_INSTALL_HINT}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


def _load() -> ctypes.CDLL:
    global _lib
    if _lib is not None:
        return _lib
    path = build_shim()
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise BackendError(f"cannot load the simavr shim {path} ({exc}): {_INSTALL_HINT}") from None
    vp, u8p = ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint8)
    sig: dict[str, tuple[object, list[object]]] = {
        "subsume_avr_new": (
            vp,
            [
                ctypes.c_char_p,
                ctypes.c_char_p,
                ctypes.c_uint32,
                ctypes.c_uint32,
                ctypes.c_char_p,
                ctypes.c_int,
            ],
        ),
        "subsume_avr_free": (None, [vp]),
        "subsume_avr_run_until": (ctypes.c_int, [vp, ctypes.c_uint64]),
        "subsume_avr_cycle": (ctypes.c_uint64, [vp]),
        "subsume_avr_set_adc_mv": (None, [vp, ctypes.c_int, ctypes.c_uint32]),
        "subsume_avr_set_pin": (None, [vp, ctypes.c_char, ctypes.c_int, ctypes.c_int]),
        "subsume_avr_pulse": (
            ctypes.c_int,
            [vp, ctypes.c_char, ctypes.c_int, ctypes.c_uint32, ctypes.c_uint64],
        ),
        "subsume_avr_peek": (ctypes.c_uint8, [vp, ctypes.c_uint16]),
        "subsume_avr_uart_push": (ctypes.c_int, [vp, u8p, ctypes.c_int]),
        "subsume_avr_uart_pull": (ctypes.c_int, [vp, u8p, ctypes.c_int]),
        "subsume_avr_advance": (
            ctypes.c_int,
            [vp, ctypes.c_uint64, u8p, ctypes.c_int, ctypes.POINTER(ctypes.c_int)],
        ),
        "subsume_avr_uart_dropped": (ctypes.c_uint32, [vp]),
    }
    for name, (restype, argtypes) in sig.items():
        fn = getattr(lib, name)
        fn.restype = restype
        fn.argtypes = argtypes
    _lib = lib
    return lib


class Avr:
    """One emulated microcontroller running one firmware image.

    Pins are named by port letter and bit (``("D", 5)``); :mod:`subsume.backends.firmware.board`
    maps an Arduino board's pin numbers to them.
    """

    def __init__(
        self,
        elf: str | Path,
        *,
        mcu: str = "atmega328p",
        frequency_hz: int = 16_000_000,
        vcc_mv: int = 5000,
    ) -> None:
        lib = _load()
        self._lib = lib
        self.frequency_hz = frequency_hz
        self.vcc_mv = vcc_mv
        err = ctypes.create_string_buffer(256)
        handle = lib.subsume_avr_new(
            str(elf).encode(), mcu.encode(), frequency_hz, vcc_mv, err, len(err)
        )
        if not handle:
            raise BackendError(
                f"{err.value.decode(errors='replace')}: build it with `make -C firmware`?"
            )
        self._h: int | None = handle
        self._buf = (ctypes.c_uint8 * 8192)()
        self._state = ctypes.c_int(0)
        self._state_ref = ctypes.byref(self._state)
        self._advance = lib.subsume_avr_advance
        self.state = 0

    def close(self) -> None:
        """Free the emulated board; safe to call twice."""
        handle, self._h = getattr(self, "_h", None), None
        if handle is not None:
            self._lib.subsume_avr_free(handle)

    def __del__(self) -> None:
        self.close()

    @property
    def running(self) -> bool:
        """False once the firmware stopped for good (it crashed, or slept with interrupts off)."""
        return self.state not in (_CPU_DONE, _CPU_CRASHED)

    @property
    def crashed(self) -> bool:
        return self.state == _CPU_CRASHED

    @property
    def cycle(self) -> int:
        return int(self._lib.subsume_avr_cycle(self._h))

    def run_until(self, cycle: int) -> None:
        """Execute instructions until the cycle count reaches ``cycle``."""
        if self.running:
            self.state = self._lib.subsume_avr_run_until(self._h, cycle)

    def advance(self, cycle: int) -> bytes:
        """:meth:`run_until` ``cycle``, then :meth:`uart_pull`, in one call into the shim."""
        n = self._advance(self._h, cycle, self._buf, len(self._buf), self._state_ref)
        self.state = self._state.value
        if n == len(self._buf):
            return bytes(self._buf) + self.uart_pull()
        return bytes(self._buf[:n]) if n else b""

    def set_adc_mv(self, channel: int, mv: int) -> None:
        """The voltage on ADC input ``channel``, millivolts (sampled at the next conversion)."""
        self._lib.subsume_avr_set_adc_mv(self._h, channel, mv)

    def set_pin(self, port: str, bit: int, level: bool) -> None:
        """Drive input pin ``port``/``bit`` high or low from outside."""
        self._lib.subsume_avr_set_pin(self._h, port.encode(), bit, 1 if level else 0)

    def pulse(self, port: str, bit: int, toggles: int, half_period_cycles: int) -> None:
        """Toggle a pin ``toggles`` times, one every ``half_period_cycles`` (after any pending)."""
        if (
            self._lib.subsume_avr_pulse(self._h, port.encode(), bit, toggles, half_period_cycles)
            < 0
        ):
            raise BackendError("the emulated board has no pulse train left for another pin")

    def peek(self, addr: int) -> int:
        """A byte of the data space: an I/O register (PORTD is 0x2B on the ATmega328P)."""
        return int(self._lib.subsume_avr_peek(self._h, addr))

    def uart_push(self, data: bytes) -> int:
        """Queue bytes for the firmware's UART; returns how many fit (the rest are lost)."""
        buf = (ctypes.c_uint8 * len(data)).from_buffer_copy(data)
        return int(self._lib.subsume_avr_uart_push(self._h, buf, len(data)))

    def uart_pull(self) -> bytes:
        """Every byte the firmware sent since the last call."""
        out = b""
        buf = self._buf
        while True:
            n = self._lib.subsume_avr_uart_pull(self._h, buf, len(buf))
            out += bytes(buf[:n])
            if n < len(buf):
                return out

    @property
    def uart_dropped(self) -> int:
        """Bytes the firmware sent that were lost because nobody pulled them in time."""
        return int(self._lib.subsume_avr_uart_dropped(self._h))
