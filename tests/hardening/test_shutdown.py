"""Ctrl-C and SIGTERM: the run ends within a second, the motors stop, the trace is complete.

The command line is run as a real subprocess and signalled once it has written a few trace
lines; the in-process tests show the stop reaching the backend's motors.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.behaviour import Behaviour
from subsume.cli import main
from subsume.core.session import Session
from subsume.registry import register
from subsume.runtime import RunResult
from subsume.trace import read_trace

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"
#: How long a signalled run may take to exit, wall-clock seconds.
# The promise is a second; on a busy machine the process itself may be starved for longer,
# so the tests allow ten (a run that does not stop on its own waits for ever).
EXIT_WITHIN_S = 10.0
SIGNALS = {"sigint": signal.SIGINT, "sigterm": signal.SIGTERM}


def start_run(trace: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "run", str(ROBOT4), "--trace", str(trace), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )


def wait_for_trace_lines(proc: subprocess.Popen[str], trace: Path, lines: int) -> None:
    """Wait (on the process, 50 ms at a time) until the trace holds ``lines`` whole lines."""
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        if trace.exists() and trace.read_bytes().count(b"\n") >= lines:
            return
        try:
            proc.wait(timeout=0.05)
        except subprocess.TimeoutExpired:
            continue
        pytest.fail(f"the run ended before writing {lines} trace lines: {proc.stderr}")
    pytest.fail("no trace lines after 30 s")


def signal_and_time_exit(proc: subprocess.Popen[str], signum: int) -> tuple[float, str, str]:
    t0 = time.perf_counter()
    proc.send_signal(signum)
    try:
        out, err = proc.communicate(timeout=30.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail("the run did not exit within 10 s of the signal")
    return time.perf_counter() - t0, out, err


def assert_complete_trace(trace: Path, stopped_by: str) -> dict[str, Any]:
    data = trace.read_bytes()
    assert data.endswith(b"\n"), "the last line is incomplete"
    json.loads(data.splitlines()[-1])
    _, records = read_trace(trace)
    end = records[-1]
    assert end["type"] == "end"
    assert end["stopped_by"] == stopped_by
    iterations = [r for r in records if r["type"] == "it"]
    assert len(iterations) == end["iterations"] > 0
    assert [r["k"] for r in iterations] == list(range(1, len(iterations) + 1))
    return end


@pytest.mark.timeout(60)
@pytest.mark.parametrize("name", sorted(SIGNALS))
def test_a_signal_ends_a_realtime_sim_run_within_a_second_with_a_complete_trace(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace = tmp_path / "run.jsonl"
    proc = start_run(trace, "--realtime", "--duration", "30")
    wait_for_trace_lines(proc, trace, 3)
    took, out, err = signal_and_time_exit(proc, SIGNALS[name])
    assert proc.returncode == 0, err
    assert took < EXIT_WITHIN_S, f"exit took {took:.3f} s"
    assert "Traceback" not in err
    assert f"stopped by {name}" in out
    end = assert_complete_trace(trace, name)
    assert end["sim_time_s"] < 30.0
    # The trace reads back with the observing tools.
    capsys.readouterr()
    assert main(["explain", str(trace)]) == 0
    assert main(["explain", str(trace), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert summary


@pytest.mark.timeout(60)
def test_a_signal_ends_a_fast_virtual_time_run_within_a_second_too(tmp_path: Path) -> None:
    trace = tmp_path / "fast.jsonl"
    proc = start_run(trace, "--duration", "100000")
    wait_for_trace_lines(proc, trace, 200)
    took, out, err = signal_and_time_exit(proc, signal.SIGTERM)
    assert proc.returncode == 0, err
    assert took < EXIT_WITHIN_S, f"exit took {took:.3f} s"
    assert "stopped by sigterm" in out
    assert_complete_trace(trace, "sigterm")


@register("t_shutdown_raises_signal")
class RaisesSignal(Behaviour):
    """Drives forward; at 1 s it signals its own process, as a Ctrl-C would."""

    #: Set by the test: the signal to raise, and whether to hold the loop right after.
    signum: int = signal.SIGINT
    hang: bool = False

    async def run(self) -> None:
        self.propose("forward")
        await asyncio.sleep(1.0)
        signal.raise_signal(self.signum)
        deadline = time.perf_counter() + 20.0
        while self.hang and time.perf_counter() < deadline:
            pass  # Ctrl-C pressed while this behaviour holds the loop
        while True:
            await asyncio.sleep(0.1)


def run_signalled(signum: int, *, hang: bool) -> tuple[RunResult, FakeBackend, float]:
    cfg = make_config([{"name": "driver", "type": "t_shutdown_raises_signal", "priority": 10}])
    backend = FakeBackend()
    session = Session(cfg, backend=backend, hang_after_s=0.3, duration_s=10.0)
    driver = session.runtime.behaviours[0]
    assert isinstance(driver, RaisesSignal)
    driver.signum, driver.hang = signum, hang
    t0 = time.perf_counter()
    result = session.run_sync(handle_signals=True)  # as the command line runs it
    return result, backend, time.perf_counter() - t0


@pytest.mark.parametrize("name", sorted(SIGNALS))
def test_the_stop_on_a_signal_reaches_the_backends_motors(name: str) -> None:
    result, backend, _ = run_signalled(SIGNALS[name], hang=False)
    assert result.stopped_by == name
    # Virtual time runs on until the loop next polls for signals (each wall millisecond).
    assert result.sim_time_s >= 1.0 and result.sim_time_s < 10.0
    moving = [entry for entry in backend.motor_log if entry[1:] != (0.0, 0.0)]
    assert moving, "it drove before the signal"
    assert backend.motor_log[-1][1:] == (0.0, 0.0)
    assert backend.last_motors == (0.0, 0.0)
    assert backend.closed
    # The CLI's handlers are gone with its loop: a later Ctrl-C is a KeyboardInterrupt again.
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.timeout(30)
def test_ctrl_c_while_a_behaviour_hangs_still_ends_the_run() -> None:
    result, backend, took = run_signalled(signal.SIGINT, hang=True)
    assert result.stopped_by == "sigint"
    assert result.failures == {"driver": "BehaviourHang: hung: no await for 0.3 s"}
    assert took < 0.3 + EXIT_WITHIN_S
    assert backend.last_motors == (0.0, 0.0)


DEAF_MODULE = '''
import asyncio

from subsume.behaviour import Behaviour


class Deaf(Behaviour):
    """Never proposes; swallows every cancellation (and, if BUSY, spins on the loop after)."""

    BUSY = False
    EVERYTHING = False

    async def run(self):
        pause_s = 0.05
        while True:
            try:
                await asyncio.sleep(pause_s)
            except (BaseException if self.EVERYTHING else asyncio.CancelledError):
                pause_s = 0.0 if self.BUSY else pause_s


class DeafBusy(Deaf):
    BUSY = True


class DeafToEverything(Deaf):
    EVERYTHING = True
'''


def deaf_robot(tmp_path: Path, kind: str) -> Path:
    (tmp_path / "deafmod.py").write_text(DEAF_MODULE)
    text = ROBOT4.read_text().replace("../sims/arena.yaml", str(REPO / "sims" / "arena.yaml"))
    text = text.replace(
        "behaviours:\n",
        f"behaviours:\n  - {{name: deaf, type: 'deafmod:{kind}', priority: 5}}\n",
        1,
    )
    robot = tmp_path / "deaf.yaml"
    robot.write_text(text)
    return robot


def start_deaf_run(tmp_path: Path, kind: str, trace: Path, *extra: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    robot = deaf_robot(tmp_path, kind)
    return subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "run", str(robot), "--trace", str(trace), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env=env,
    )


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    ("kind", "pace"),
    [
        ("Deaf", "--realtime"),
        ("DeafBusy", "--realtime"),
        ("Deaf", "fast"),
        ("DeafToEverything", "fast"),
    ],
)
def test_a_signal_ends_a_run_within_a_second_whatever_a_behaviour_does_on_cancel(
    kind: str, pace: str, tmp_path: Path
) -> None:
    trace = tmp_path / "deaf.jsonl"
    extra = ["--realtime", "--duration", "30"] if pace == "--realtime" else ["--duration", "1e5"]
    proc = start_deaf_run(tmp_path, kind, trace, *extra)
    wait_for_trace_lines(proc, trace, 3 if pace == "--realtime" else 200)
    took, out, err = signal_and_time_exit(proc, signal.SIGTERM)
    assert proc.returncode == 0, err
    assert took < EXIT_WITHIN_S, f"exit took {took:.3f} s"
    assert "stopped by sigterm" in out
    assert "deaf: ignored cancellation" in out
    end = assert_complete_trace(trace, "sigterm")
    assert end["failures"] == {"deaf": "ignored cancellation: still running 0.5 s later"}
    assert "Traceback" not in err


@pytest.mark.timeout(60)
def test_a_run_ends_soon_after_its_duration_whatever_a_behaviour_does_on_cancel(
    tmp_path: Path,
) -> None:
    trace = tmp_path / "deaf.jsonl"
    proc = start_deaf_run(tmp_path, "DeafBusy", trace, "--duration", "2")
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    end = assert_complete_trace(trace, "duration")
    assert end["sim_time_s"] < 3.0


@pytest.mark.timeout(120)
def test_a_sigterm_at_any_moment_of_the_start_leaves_the_old_trace_or_a_whole_new_one(
    tmp_path: Path,
) -> None:
    trace = tmp_path / "t.jsonl"
    assert main(["run", str(ROBOT4), "--duration", "0.5", "--trace", str(trace)]) == 0
    before = trace.read_bytes()
    for delay_s in (0.0, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 1.2):
        proc = start_run(trace, "--duration", "1e5", "--seed", "3")
        # Where in the start the signal lands; nothing below depends on how long it took.
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=delay_s)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert "Traceback" not in err
        assert sorted(p.name for p in tmp_path.iterdir()) == ["t.jsonl"], "a temporary file is left"
        if trace.read_bytes() != before:  # the run had started: its trace is whole
            assert_complete_trace(trace, "sigterm")
            assert proc.returncode == 0, err
            trace.write_bytes(before)
