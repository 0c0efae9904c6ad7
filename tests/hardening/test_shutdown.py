"""Ctrl-C and SIGTERM: the run ends within a second, the motors stop, the trace is complete.

The command line runs as a real subprocess; a plug-in layer sends the process the signal at
a known instant of the run's clock (as a user at the keyboard would, at a time the test
knows), so "within a second" is read from the trace, in the run's own time, and a busy
machine cannot make it false. The in-process tests show the stop reaching the motors.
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
from conftest import WAIT_S, make_config, wait_until

from subsume.backends.fake import FakeBackend
from subsume.cli import main
from subsume.core.behaviour import Behaviour
from subsume.core.registry import register
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.trace import read_trace

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"
SIGNALS = {"sigint": signal.SIGINT, "sigterm": signal.SIGTERM}
#: When the plug-in layer signals its own process, seconds of the run's clock.
SIGNAL_AT_S = 2.0
#: How long after the signal the run may go on, seconds of the run's clock (the promise).
ENDS_WITHIN_S = 1.0
#: A generous bound on how long a child may take, wall clock: reached only when it hangs.
HANG_S = 60.0

SIGNALLER_MODULE = f'''
import asyncio
import os
import signal

from subsume.core.behaviour import Behaviour


class SignalsItself(Behaviour):
    """Never proposes; at {SIGNAL_AT_S} s of the run's clock signals its own process."""

    SIGNUM = signal.SIGTERM

    async def run(self):
        await asyncio.sleep({SIGNAL_AT_S})
        os.kill(os.getpid(), self.SIGNUM)
        while True:
            await asyncio.sleep(1.0)


class Sigterm(SignalsItself):
    SIGNUM = signal.SIGTERM


class Sigint(SignalsItself):
    SIGNUM = signal.SIGINT
'''


def start_run(
    trace: Path, *extra: str, robot: Path = ROBOT4, env: dict[str, str] | None = None
) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "run", str(robot), "--trace", str(trace), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env=env,
    )


def robot_with(tmp_path: Path, *layers: tuple[str, str, int]) -> tuple[Path, dict[str, str]]:
    """robot4 with extra layers ``(name, type, priority)`` from the plug-in modules written
    to ``tmp_path``, and the environment that lets the child import them."""
    (tmp_path / "signaller.py").write_text(SIGNALLER_MODULE)
    (tmp_path / "deafmod.py").write_text(DEAF_MODULE)
    text = ROBOT4.read_text().replace("../sims/arena.yaml", str(REPO / "sims" / "arena.yaml"))
    extra = "".join(
        f"  - {{name: {name}, type: '{kind}', priority: {priority}}}\n"
        for name, kind, priority in layers
    )
    text = text.replace("behaviours:\n", f"behaviours:\n{extra}", 1)
    robot = tmp_path / "signalled.yaml"
    robot.write_text(text)
    return robot, {**os.environ, "PYTHONPATH": str(tmp_path)}


def run_signalled_child(
    tmp_path: Path, signame: str, *extra: str, deaf: str | None = None
) -> tuple[subprocess.Popen[str], str, str, Path]:
    """Run the CLI on robot4 with a layer that signals the process at ``SIGNAL_AT_S``."""
    layers = [("signaller", f"signaller:{signame.capitalize()}", 3)]
    if deaf is not None:
        layers.append(("deaf", f"deafmod:{deaf}", 5))
    robot, env = robot_with(tmp_path, *layers)
    trace = tmp_path / "run.jsonl"
    proc = start_run(trace, *extra, robot=robot, env=env)
    try:
        out, err = proc.communicate(timeout=HANG_S)  # returns the moment the child exits
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"the run did not end within {HANG_S:g} s of the wall clock")
    return proc, out, err, trace


def assert_ended_within_a_second_of_the_signal(end: dict[str, Any]) -> None:
    """The run's clock, in the end record, stopped within a second of the signal."""
    assert SIGNAL_AT_S <= end["sim_time_s"] <= SIGNAL_AT_S + ENDS_WITHIN_S, end["sim_time_s"]


def assert_complete_trace(
    trace: Path, stopped_by: str, *, may_be_empty: bool = False
) -> dict[str, Any]:
    data = trace.read_bytes()
    assert data.endswith(b"\n"), "the last line is incomplete"
    json.loads(data.splitlines()[-1])
    _, records = read_trace(trace)
    end = records[-1]
    assert end["type"] == "end"
    assert end["stopped_by"] == stopped_by
    iterations = [r for r in records if r["type"] == "it"]
    assert len(iterations) == end["iterations"]
    assert may_be_empty or iterations
    assert [r["k"] for r in iterations] == list(range(1, len(iterations) + 1))
    return end


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", sorted(SIGNALS))
def test_a_signal_ends_a_realtime_sim_run_within_a_second_with_a_complete_trace(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    proc, out, err, trace = run_signalled_child(tmp_path, name, "--realtime", "--duration", "30")
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert f"stopped by {name}" in out
    end = assert_complete_trace(trace, name)
    assert_ended_within_a_second_of_the_signal(end)
    # The trace reads back with the observing tools.
    capsys.readouterr()
    assert main(["explain", str(trace)]) == 0
    assert main(["explain", str(trace), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert summary


@pytest.mark.timeout(120)
def test_a_signal_ends_a_fast_virtual_time_run_within_a_second_too(tmp_path: Path) -> None:
    proc, out, err, trace = run_signalled_child(tmp_path, "sigterm", "--duration", "100000")
    assert proc.returncode == 0, err
    assert "stopped by sigterm" in out
    end = assert_complete_trace(trace, "sigterm")
    assert_ended_within_a_second_of_the_signal(end)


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


def run_signalled(signum: int, *, hang: bool) -> tuple[RunResult, FakeBackend]:
    cfg = make_config([{"name": "driver", "type": "t_shutdown_raises_signal", "priority": 10}])
    backend = FakeBackend()
    session = Session(cfg, backend=backend, hang_after_s=0.3, duration_s=10.0)
    driver = session.runtime.behaviours[0]
    assert isinstance(driver, RaisesSignal)
    driver.signum, driver.hang = signum, hang
    return session.run_sync(handle_signals=True), backend  # as the command line runs it


@pytest.mark.parametrize("name", sorted(SIGNALS))
def test_the_stop_on_a_signal_reaches_the_backends_motors(name: str) -> None:
    result, backend = run_signalled(SIGNALS[name], hang=False)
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
    result, backend = run_signalled(signal.SIGINT, hang=True)
    assert result.stopped_by == "sigint"
    # Broken into by the watchdog (left alone, the hang would end by itself after 20 s
    # with no failure at all).
    assert result.failures == {"driver": "BehaviourHang: hung: no await for 0.3 s"}
    assert backend.last_motors == (0.0, 0.0)


DEAF_MODULE = '''
import asyncio

from subsume.core.behaviour import Behaviour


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


@pytest.mark.timeout(120)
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
    extra = ["--realtime", "--duration", "30"] if pace == "--realtime" else ["--duration", "1e5"]
    proc, out, err, trace = run_signalled_child(tmp_path, "sigterm", *extra, deaf=kind)
    assert proc.returncode == 0, err
    assert "stopped by sigterm" in out
    assert "deaf: ignored cancellation" in out
    end = assert_complete_trace(trace, "sigterm")
    assert_ended_within_a_second_of_the_signal(end)
    assert end["failures"] == {"deaf": "ignored cancellation: still running 0.5 s later"}
    assert "Traceback" not in err


@pytest.mark.timeout(60)
def test_a_run_ends_soon_after_its_duration_whatever_a_behaviour_does_on_cancel(
    tmp_path: Path,
) -> None:
    trace = tmp_path / "deaf.jsonl"
    robot, env = robot_with(tmp_path, ("deaf", "deafmod:DeafBusy", 5))
    proc = start_run(trace, "--duration", "2", robot=robot, env=env)
    _, err = proc.communicate(timeout=HANG_S)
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
            # A signal between the header and the first iteration ends a run of none.
            assert_complete_trace(trace, "sigterm", may_be_empty=True)
            assert proc.returncode == 0, err
            trace.write_bytes(before)


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    ("sig", "stopped_by", "said"),
    [
        (signal.SIGHUP, "sighup", "subsume: hung up (SIGHUP) before the run started"),
        (signal.SIGQUIT, "sigquit", "subsume: quit (SIGQUIT) before the run started"),
    ],
)
@pytest.mark.parametrize("when", ["the trace is opened", "the run drives"])
def test_a_sighup_or_sigquit_in_the_start_or_the_run_leaves_the_old_trace_or_a_whole_one(
    tmp_path: Path, sig: signal.Signals, stopped_by: str, said: str, when: str
) -> None:
    trace = tmp_path / "t.jsonl"
    assert main(["run", str(ROBOT4), "--duration", "0.5", "--trace", str(trace)]) == 0
    before = trace.read_bytes()

    def new_trace() -> bytes | None:
        # The new trace grows beside the old one until the run ends.
        found = [p for p in tmp_path.iterdir() if p.name != "t.jsonl"]
        return found[0].read_bytes() if found else None

    def ready() -> bool:
        data = new_trace()
        return data is not None and (when == "the trace is opened" or b'"it"' in data)

    proc = start_run(trace, "--duration", "1e5", "--seed", "3")
    try:
        wait_until(ready, WAIT_S * 3, f"{when} in the child")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=WAIT_S * 3)
    finally:
        proc.kill()
        proc.wait()
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.jsonl"], "a temporary file is left"
    if proc.returncode == 0:  # the loop's handlers were in: the run stopped, its trace whole
        assert_complete_trace(trace, stopped_by, may_be_empty=when == "the trace is opened")
    else:  # still in the start: one line, and the old trace as it was
        assert when == "the trace is opened", err
        assert proc.returncode == 128 + sig, err
        assert err.strip().splitlines()[-1] == said
        assert trace.read_bytes() == before
