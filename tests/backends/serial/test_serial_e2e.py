"""``subsume run ... --backend serial`` as a user runs it, against the emulated firmware.

The emulator runs in this process (so the test can read what it received); ``subsume`` runs
as a child process that opens the emulator's pty like a real serial port.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import (
    REPO,
    WAIT_S,
    assert_stopped_within_a_second,
    drove_for,
    stopped_last,
    wait_until,
)

from subsume.backends.serial.emulator import Emulator
from subsume.core.files import load_arena, load_robot

pytest.importorskip("serial_asyncio_fast")

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")
ARENA = load_arena(REPO / "sims" / "arena.yaml")
SUBSUME = [sys.executable, "-m", "subsume.cli"]


@pytest.fixture
def emulator() -> Iterator[Emulator]:
    with Emulator(ROBOT4, ARENA, seed=7) as emu:
        yield emu
        assert emu.error is None, f"the emulator thread failed: {emu.error!r}"


def run_subsume(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*SUBSUME, *args], cwd=REPO, capture_output=True, text=True, timeout=timeout, check=False
    )


def moving(emu: Emulator) -> bool:
    return any(m[1:] != (0.0, 0.0) for m in emu.motors())


def test_robot4_runs_end_to_end_over_the_emulator(emulator: Emulator) -> None:
    done = run_subsume(
        "run", "robots/robot4.yaml", "--backend", "serial", "--port", emulator.port,
        "--duration", "3", "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    out: dict[str, Any] = json.loads(done.stdout)
    assert out["stopped_by"] == "duration" and out["iterations"] == 60
    link = out["link"]
    # 50 SENSORS a second for 3 s (a busy machine may have let the link go stale a moment).
    assert link["frames_ok"] > 100 and link["state"] in ("up", "stale")
    assert link["reconnects"] == 0
    assert link["crc_errors"] == 0 and link["seq_gaps"] == 0
    assert moving(emulator)
    wait_until(lambda: stopped_last(emulator), what="a stop frame last")
    assert emulator.decoder.errors == 0


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_ctrl_c_or_sigterm_ends_the_run_within_a_second_with_a_stop_frame(
    emulator: Emulator, signum: signal.Signals
) -> None:
    proc = subprocess.Popen(
        [*SUBSUME, "run", "robots/robot4.yaml", "--backend", "serial", "--port", emulator.port,
         "--duration", "30"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        # Driving for a second, so the board has seen what a second of the run sends.
        wait_until(lambda: proc.poll() is not None or drove_for(emulator, 1.0))
        assert proc.poll() is None, proc.communicate()
        sent_at = time.monotonic()
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=WAIT_S)  # returns the moment it exits
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert f"stopped by {signum.name.lower()}" in out
    assert "link: frames_ok" in out
    assert "Traceback" not in err
    wait_until(lambda: stopped_last(emulator), what="a stop frame last")
    assert_stopped_within_a_second(emulator.motors(), sent_at)


def test_a_host_that_hangs_is_stopped_by_the_firmware_timeout(emulator: Emulator) -> None:
    proc = subprocess.Popen(
        [*SUBSUME, "run", "robots/robot4.yaml", "--backend", "serial", "--port", emulator.port,
         "--duration", "30"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        wait_until(lambda: moving(emulator) or proc.poll() is not None)
        assert proc.poll() is None, proc.communicate()
        # Wait for a moment the robot is driving, then freeze the whole host process.
        wait_until(lambda: emulator.motor != (0, 0))
        timeouts = emulator.counters["motor_timeouts"]  # one at boot, before any host
        proc.send_signal(signal.SIGSTOP)
        wait_until(lambda: emulator.counters["motor_timeouts"] > timeouts, what="a motor timeout")
        assert emulator.motor == (0, 0) and emulator.motor_timed_out
        assert emulator.motor_timeout_at_ms is not None
        assert emulator.motor_timeout_at_ms - emulator.last_motor_ms >= 250
        proc.send_signal(signal.SIGCONT)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    wait_until(lambda: stopped_last(emulator), what="a stop frame last")


def test_a_port_that_does_not_exist_is_one_line_and_no_traceback(tmp_path: Path) -> None:
    missing = tmp_path / "ttyACM0"
    done = run_subsume("run", "robots/robot4.yaml", "--backend", "serial", "--port", str(missing))
    assert done.returncode in (1, 2)
    assert done.stderr == (
        f"subsume: serial port {missing} does not exist: is the robot plugged in and the path"
        " right?\n"
    )
    assert done.stdout == ""


def test_no_port_is_a_usage_error() -> None:
    done = run_subsume("run", "robots/robot4.yaml", "--backend", "serial")
    assert done.returncode == 2
    assert done.stderr == "subsume: no serial port given: use --port PATH\n"


def test_a_board_that_never_says_hello_is_a_clear_message_and_no_motion(tmp_path: Path) -> None:
    text = (REPO / "robots" / "robot4.yaml").read_text()
    old = "backend: {type: sim, arena: ../sims/arena.yaml}"
    assert old in text
    robot = tmp_path / "robot4_serial.yaml"
    robot.write_text(text.replace(old, "backend: {type: serial, hello_timeout_s: 0.5}"))
    with Emulator(ROBOT4, ARENA, freeze_after=0.0) as silent:
        done = run_subsume("run", str(robot), "--port", silent.port)
        assert done.returncode == 1
        assert done.stderr == (
            f"subsume: no HELLO from {silent.port} within 0.5 s: is the firmware flashed and"
            " the baud rate right?\n"
        )
        assert not moving(silent)
        assert silent.decoder.frames_ok >= 2  # HELLO requests did go out
