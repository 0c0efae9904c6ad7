"""Serial faults: garbage on the line, a baud-rate mismatch, a board that never says HELLO,
a port that is missing or forbidden, and Ctrl-C, SIGTERM, SIGHUP or SIGQUIT mid-run.

``subsume run`` runs as a child process against the emulated firmware on a pty, as a user
runs it. A fault that stops the run gives one line on stderr, a non-zero exit and no
traceback; and whatever happens, no MOTOR frame other than a stop reaches the board unless
the link is really up. What the host sent is read back from the raw bytes the emulator
received, so a frame the emulator could not decode (a mangled line) is still checked.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import random
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import (
    WAIT_S,
    assert_stopped_within_a_second,
    drove_for,
    stopped_last,
    wait_until,
)

from subsume.backends.serial.emulator import Emulator
from subsume.backends.serial.protocol import (
    FrameDecoder,
    Message,
    Motor,
    encode_frame,
)
from subsume.cli import main
from subsume.core.files import load_arena, load_robot
from subsume.core.trace import read_trace

pytest.importorskip("serial_asyncio_fast")

REPO = Path(__file__).resolve().parents[2]
ROBOT4_PATH = REPO / "robots" / "robot4.yaml"
ROBOT4 = load_robot(ROBOT4_PATH)
ARENA = load_arena(REPO / "sims" / "arena.yaml")
SUBSUME = [sys.executable, "-m", "subsume.cli"]
#: The handshake timeout of the robot file these tests use (the default is 2 s).
HELLO_TIMEOUT_S = 0.5
#: Drops CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH, then runs the rest of argv: as root,
#: that is what makes a mode-000 file unreadable, as it is for any other user.
DROP_DAC_THEN_EXEC = """
import ctypes, os, sys
libc = ctypes.CDLL(None, use_errno=True)
for cap in (1, 2):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, out of the bounding set
    if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
        sys.exit(f"prctl: errno {ctypes.get_errno()}")
os.execv(sys.executable, [sys.executable, *sys.argv[1:]])
"""


class RecordingDecoder(FrameDecoder):
    """The emulator's decoder, keeping every raw byte the host wrote (before any mangling)."""

    def __init__(self, mangle: Callable[[bytes], bytes] | None = None) -> None:
        super().__init__()
        self.raw = bytearray()
        self.mangle = mangle

    def feed(self, data: bytes | bytearray | memoryview) -> list[Any]:
        chunk = bytes(data)
        self.raw += chunk
        return super().feed(self.mangle(chunk) if self.mangle is not None else chunk)


def scramble(data: bytes) -> bytes:
    """Every byte mangled, as a receiver at the wrong baud rate sees them (one to one here)."""
    return bytes((b * 167 + 29) & 0xFF for b in data)


class FaultyEmulator(Emulator):
    """The emulated board with a bad line: noise bursts, noise only, or every byte mangled."""

    def __init__(
        self,
        *,
        garbage_every: int = 0,
        garbage_only: bool = False,
        mangle: Callable[[bytes], bytes] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(ROBOT4, ARENA, seed=7, **kwargs)
        self.garbage_every = garbage_every
        self.garbage_only = garbage_only
        self.mangle = mangle
        self.decoder: RecordingDecoder = RecordingDecoder(mangle)
        self.noise = random.Random(11)
        self.frames = 0
        self.garbage_bytes = 0

    def _send(self, msg: Message) -> None:
        self.frames += 1
        if self.garbage_only or (self.garbage_every and self.frames % self.garbage_every == 0):
            self._raw(self.noise.randbytes(self.noise.randint(8, 120)))
            self.garbage_bytes += 1
            if self.garbage_only:
                return
        if self.mangle is None:
            super()._send(msg)
            return
        frame = encode_frame(msg, self._tx_seq)
        self._tx_seq = (self._tx_seq + 1) & 0xFF
        self._raw(self.mangle(frame))

    def _raw(self, data: bytes) -> None:
        with contextlib.suppress(BlockingIOError):  # nobody reading: lost, as on a UART
            os.write(self._master, data)

    def host_motor_commands(self) -> list[tuple[float, float]]:
        """Every MOTOR frame the host wrote, decoded from the raw bytes."""
        frames = FrameDecoder().feed(bytes(self.decoder.raw))
        return [f.message.powers() for f in frames if isinstance(f.message, Motor)]


@pytest.fixture
def make_emulator() -> Iterator[Callable[..., FaultyEmulator]]:
    started: list[FaultyEmulator] = []

    def make(**kwargs: Any) -> FaultyEmulator:
        emu = FaultyEmulator(**kwargs)
        emu.start()
        started.append(emu)
        return emu

    yield make
    for emu in started:
        emu.stop()
        assert emu.error is None, f"the emulator thread failed: {emu.error!r}"


@pytest.fixture
def serial_robot(tmp_path: Path) -> Path:
    """robot4 with a serial backend and a short handshake timeout."""
    text = ROBOT4_PATH.read_text(encoding="utf-8")
    text, n = re.subn(
        r"^backend:.*$",
        f"backend: {{type: serial, hello_timeout_s: {HELLO_TIMEOUT_S}}}",
        text,
        flags=re.MULTILINE,
    )
    assert n == 1
    path = tmp_path / "robot4-serial.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def run_subsume(*args: str, prefix: list[str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*(prefix or [sys.executable]), "-m", "subsume.cli", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def assert_one_line_failure(done: subprocess.CompletedProcess[str], *expected: str) -> str:
    assert done.returncode not in (0, 2), (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, done.stderr
    [line] = lines
    assert line.startswith("subsume: "), line
    for part in expected:
        assert part in line, line
    assert done.stdout == ""
    return line


def assert_no_motion(emu: FaultyEmulator) -> None:
    assert all(p == (0.0, 0.0) for p in emu.host_motor_commands())
    assert all(m[1:] == (0.0, 0.0) for m in emu.motors())
    assert emu.motor == (0, 0)


# A run that cannot start ----------------------------------------------------------------------


def test_a_device_that_only_sends_garbage_never_gets_a_motor_command(
    make_emulator: Callable[..., FaultyEmulator], serial_robot: Path
) -> None:
    emu = make_emulator(garbage_only=True)
    done = run_subsume("run", str(serial_robot), "--port", emu.port, "--duration", "5")
    assert_one_line_failure(done, f"no HELLO from {emu.port} within {HELLO_TIMEOUT_S:g} s")
    assert emu.garbage_bytes > 0
    assert_no_motion(emu)


def test_a_baud_rate_mismatch_reports_no_hello_and_never_moves(
    make_emulator: Callable[..., FaultyEmulator], serial_robot: Path
) -> None:
    # A pty does not care about baud rates: the mismatch is simulated by mangling every
    # byte both ways, as two UARTs at different rates would.
    emu = make_emulator(mangle=scramble)
    done = run_subsume(
        "run", str(serial_robot), "--port", emu.port, "--baud", "9600", "--duration", "5"
    )
    assert_one_line_failure(done, "no HELLO from", "baud rate")
    assert emu.frames >= 1  # the board did talk (a boot HELLO at least), at the wrong rate
    assert emu.decoder.raw, "the host did try to talk"
    assert emu.counters["hello_requests"] == 0  # and nothing it said was understood
    assert_no_motion(emu)


def test_a_board_that_never_says_hello_fails_the_run_cleanly(
    make_emulator: Callable[..., FaultyEmulator], serial_robot: Path
) -> None:
    emu = make_emulator(freeze_after=0.0)  # no firmware: silent from power-on
    t0 = time.perf_counter()
    done = run_subsume("run", str(serial_robot), "--port", emu.port, "--duration", "5")
    assert time.perf_counter() - t0 < 10.0
    assert_one_line_failure(done, f"no HELLO from {emu.port} within {HELLO_TIMEOUT_S:g} s")
    assert emu.counters["hellos_sent"] == 0
    assert_no_motion(emu)


@pytest.mark.parametrize("how", ["missing", "dangling_link"])
def test_a_port_that_does_not_exist_is_one_clear_line(
    how: str, serial_robot: Path, tmp_path: Path
) -> None:
    port = tmp_path / "ttyNOPE"
    if how == "dangling_link":
        port.symlink_to(tmp_path / "unplugged")
    done = run_subsume("run", str(serial_robot), "--port", str(port), "--duration", "5")
    assert_one_line_failure(done, f"serial port {port} does not exist")


def test_a_port_without_permission_is_one_clear_line_and_no_motion(
    make_emulator: Callable[..., FaultyEmulator], serial_robot: Path, tmp_path: Path
) -> None:
    emu = make_emulator()
    link = tmp_path / "ttyROBOT"
    link.symlink_to(emu.port)
    os.chmod(emu.port, 0)
    prefix = None
    if os.geteuid() == 0:
        # Root ignores file modes; take away the capabilities that let it.
        libc = ctypes.CDLL(None, use_errno=True)
        if not hasattr(libc, "prctl"):
            pytest.skip("no prctl: cannot drop root's override of file modes")
        prefix = [sys.executable, "-c", DROP_DAC_THEN_EXEC]
    done = run_subsume(
        "run", str(serial_robot), "--port", str(link), "--duration", "5", prefix=prefix
    )
    if "prctl: errno" in done.stderr:
        pytest.skip(f"cannot drop capabilities here: {done.stderr.strip()}")
    assert_one_line_failure(done, f"no permission to open serial port {link}")
    assert not emu.decoder.raw
    assert_no_motion(emu)


# Faults during a run ---------------------------------------------------------------------------


def test_bursts_of_garbage_mid_run_are_counted_and_the_run_goes_on(
    make_emulator: Callable[..., FaultyEmulator],
) -> None:
    emu = make_emulator(garbage_every=20)
    done = run_subsume(
        "run", "robots/robot4.yaml", "--backend", "serial", "--port", emu.port,
        "--duration", "2", "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    out = json.loads(done.stdout)
    assert out["stopped_by"] == "duration" and out["iterations"] == 40
    link = out["link"]
    bad = link["crc_errors"] + link["cobs_errors"] + link["length_errors"] + link["oversize"]
    assert emu.garbage_bytes >= 3 and bad >= 1
    assert link["frames_ok"] > 50
    commands = emu.host_motor_commands()
    assert any(p != (0.0, 0.0) for p in commands), "it drove"
    assert all(-1 <= x <= 1 for p in commands for x in p)
    wait_until(lambda: stopped_last(emu), what="a stop frame last")


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "signum",
    # SIGHUP is what a dropped ssh session sends; each of these ends a process by default.
    [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT],
    ids=["sigint", "sigterm", "sighup", "sigquit"],
)
def test_a_signal_ends_a_serial_run_within_a_second_with_a_stop_and_a_complete_trace(
    make_emulator: Callable[..., FaultyEmulator],
    signum: signal.Signals,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    emu = make_emulator()
    trace = tmp_path / "serial.jsonl"
    proc = subprocess.Popen(
        [*SUBSUME, "run", "robots/robot4.yaml", "--backend", "serial", "--port", emu.port,
         "--duration", "30", "--trace", str(trace)],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        # Driving for a second, so the board has seen what a second of the run sends.
        wait_until(lambda: proc.poll() is not None or drove_for(emu, 1.0))
        assert proc.poll() is None, proc.communicate()
        sent_at = time.monotonic()
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=WAIT_S)  # returns the moment it exits
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    name = signum.name.lower()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert f"stopped by {name}" in out
    wait_until(lambda: stopped_last(emu), what="a stop frame last")
    assert_stopped_within_a_second(emu.motors(), sent_at)
    # What the host wrote moved the robot (read from the raw bytes, as the emulator saw them).
    assert any(p != (0.0, 0.0) for p in emu.host_motor_commands())
    # The trace is whole and ends with the end record.
    data = trace.read_bytes()
    assert data.endswith(b"\n")
    header, records = read_trace(trace)
    assert header["backend"]["type"] == "serial"
    assert records[-1]["type"] == "end" and records[-1]["stopped_by"] == name
    assert records[-1]["iterations"] == sum(1 for r in records if r["type"] == "it")
    capsys.readouterr()
    assert main(["explain", str(trace)]) == 0
    assert capsys.readouterr().out
