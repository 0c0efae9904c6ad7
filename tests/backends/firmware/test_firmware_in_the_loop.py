"""Each robot's own firmware, on simavr's emulated ATmega328P, drives it in the simulated arena.

The host is the real serial backend (manifest check, CONFIG, MOTOR, SENSORS) on the chip's
emulated UART; the chip's pins are wired to the simulator's sensors and wheels. Every time
here is virtual. Skips only when the AVR toolchain, a C compiler or simavr is missing
(``make test`` installs them).
"""

from __future__ import annotations

import asyncio
import itertools
import json
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO

from subsume.api import build_runtime
from subsume.backends.conformance import CHECKS, run_check
from subsume.backends.firmware.backend import FirmwareBackend, default_elf
from subsume.core.files import load_arena, load_robot
from subsume.core.motor import MotorState
from subsume.core.result import RunResult
from subsume.core.runtime import Runtime, make_bus
from subsume.core.trace import TraceWriter
from subsume.core.vtime import VirtualTimeLoop, run_virtual
from subsume.errors import BackendError
from subsume.schema.robot import RobotConfig

ROBOT4_FILE = REPO / "robots" / "robot4.yaml"
WALLFOLLOWER_FILE = REPO / "robots" / "wallfollower.yaml"


def _missing_tools() -> str | None:
    if shutil.which("avr-gcc") is None or not Path("/usr/share/arduino/Arduino.mk").exists():
        return "AVR toolchain not installed (firmware/install-toolchain.sh)"
    if not Path("/usr/include/simavr/sim_avr.h").exists() or shutil.which("cc") is None:
        return "simavr not installed (firmware/install-toolchain.sh --simavr)"
    return None


def _build(robot: RobotConfig) -> Path:
    """The robot's firmware as ``make -C firmware`` builds it (make keeps it up to date)."""
    reason = _missing_tools()
    if reason is not None:
        pytest.skip(reason)
    result = subprocess.run(
        ["make", "-C", str(REPO / "firmware"), robot.robot],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, f"make -C firmware failed:\n{result.stdout}{result.stderr}"
    elf = default_elf(robot)
    assert elf.is_file(), f"make -C firmware built no {elf}"
    return elf


ROBOT4 = load_robot(ROBOT4_FILE)
WALLFOLLOWER = load_robot(WALLFOLLOWER_FILE)
ARENA = load_arena(REPO / "sims" / "arena.yaml")


@pytest.fixture(scope="module")
def robot4_elf() -> Path:
    return _build(ROBOT4)


@pytest.fixture(scope="module")
def wallfollower_elf() -> Path:
    return _build(WALLFOLLOWER)


def _run(
    config: RobotConfig,
    robot_file: Path,
    elf: Path,
    seed: int,
    duration_s: float,
    *,
    on_iteration: Callable[[Runtime, MotorState], None] | None = None,
    trace: Path | None = None,
) -> tuple[RunResult, Runtime]:
    writer = TraceWriter(trace) if trace is not None else None
    runtime = build_runtime(
        config,
        backend="firmware",
        seed=seed,
        robot_file=robot_file,
        options={"elf": elf},
        trace=writer,
        on_iteration=on_iteration,
    )
    assert isinstance(runtime.backend, FirmwareBackend)
    return run_virtual(runtime.run(duration_s)), runtime


def _stop_at_first_bulb(runtime: Runtime, _state: MotorState) -> None:
    if runtime.event_counts.get("bulb_reached"):
        runtime.request_stop("finished")


def test_robot4_reaches_a_bulb_through_its_own_firmware(robot4_elf: Path) -> None:
    reached = {}
    for seed in range(1, 6):
        result, _ = _run(
            ROBOT4, ROBOT4_FILE, robot4_elf, seed, 300.0, on_iteration=_stop_at_first_bulb
        )
        reached[seed] = result.metrics["reached_bulb"]
        link: dict[str, Any] = result.to_json()["link"]
        # The whole way through the real host path: the manifest agreed and SENSORS came all
        # along (20 ms reports), none of them damaged.
        assert link["state"] == "up" and link["stale_events"] == 0, link
        assert link["frames_ok"] >= result.sim_time_s / 0.02 * 0.9, link
        assert link["crc_errors"] == link["layout_errors"] == 0, link
    assert sum(reached.values()) >= 4, reached


def test_the_same_seed_gives_the_same_trace_twice(robot4_elf: Path, tmp_path: Path) -> None:
    first, _ = _run(ROBOT4, ROBOT4_FILE, robot4_elf, 3, 8.0, trace=tmp_path / "a.jsonl")
    second, _ = _run(ROBOT4, ROBOT4_FILE, robot4_elf, 3, 8.0, trace=tmp_path / "b.jsonl")
    assert first.trace_sha256 == second.trace_sha256
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes()
    other, _ = _run(ROBOT4, ROBOT4_FILE, robot4_elf, 4, 8.0, trace=tmp_path / "c.jsonl")
    assert other.trace_sha256 != first.trace_sha256  # the seed does reach the run


def test_every_control_step_through_the_firmware_sees_a_new_light_reading(
    robot4_elf: Path,
) -> None:
    # robot4's light (20 Hz) comes from 50 Hz reports, each due time's reading published at
    # the nearest report, the first of two at a tie; the control loop (20 Hz) starts at the
    # first report, so every step has a reading no step before it had, as in simulation.
    # Ties once went by float rounding: 30 to 37% of the steps saw the reading before.
    seen: list[tuple[float, ...]] = []

    def watch(runtime: Runtime, _state: MotorState) -> None:
        seen.append(tuple(runtime.bus["light"].value))

    _run(ROBOT4, ROBOT4_FILE, robot4_elf, 1, 10.0, on_iteration=watch)
    repeated = sum(a == b for a, b in itertools.pairwise(seen))
    assert len(seen) == 200 and repeated == 0, f"{repeated} of {len(seen)} steps"


def test_the_wall_follower_explores_through_its_own_firmware(wallfollower_elf: Path) -> None:
    result, runtime = _run(WALLFOLLOWER, WALLFOLLOWER_FILE, wallfollower_elf, 3, 120.0)
    assert result.metrics["rooms_visited"] >= 2, result.metrics
    assert result.to_json()["distance_m"] > 5.0
    # The bumper's switches reached the host through the firmware's digital inputs: the
    # escape layer, bound to them alone, acted on a press.
    assert runtime.event_counts.get("bump", 0) >= 1, runtime.event_counts


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_the_firmware_backend_conforms(check: str, robot4_elf: Path) -> None:
    run_check(check, lambda: FirmwareBackend(ROBOT4, ARENA, robot4_elf, seed=3), ROBOT4)


def test_the_firmware_stops_the_wheels_when_the_host_falls_silent(robot4_elf: Path) -> None:
    backend = FirmwareBackend(ROBOT4, ARENA, robot4_elf, seed=3)
    backend.attach(make_bus(ROBOT4))

    async def scenario() -> tuple[float, float, float, float]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        loop.set_stepper(backend)
        await backend.open()
        backend.set_motors(0.8, -0.4)
        await asyncio.sleep(0.1)
        assert backend.avr is not None and backend.world is not None
        peek = backend.avr.peek
        driving = backend.wiring.left.power(peek), backend.wiring.right.power(peek)
        # The wire is cut: nothing the host writes reaches the board any more.
        backend._to_firmware = lambda data: None  # type: ignore[method-assign]
        cut = loop.time()
        while backend.wiring.left.power(peek) != 0.0 and loop.time() - cut < 1.0:
            await asyncio.sleep(0.001)
        stopped_after = loop.time() - cut
        left_after = backend.wiring.right.power(peek)
        await backend.close()
        return driving[0], driving[1], stopped_after, left_after

    left, right, stopped_after, right_after = run_virtual(scenario())
    # The duty is round(|p| * 255) / 255: 0.8 -> 204/255, -0.4 -> -102/255.
    assert (left, right) == (204 / 255, -102 / 255)
    # The firmware's 250 ms motor timeout, counted from the last MOTOR frame it took.
    assert 0.2 <= stopped_after <= 0.26, stopped_after
    assert right_after == 0.0


def test_what_the_firmware_reads_off_its_pins_is_what_the_simulator_sensed(
    robot4_elf: Path,
) -> None:
    backend = FirmwareBackend(ROBOT4, ARENA, robot4_elf, seed=2)
    bus = make_bus(ROBOT4)
    backend.attach(bus)

    async def scenario() -> tuple[Any, list[float], int, float]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        loop.set_stepper(backend)
        await backend.open()
        await asyncio.sleep(0.3)  # standing still
        world = backend.world
        assert world is not None
        model: Any = world.sensor_model("light")
        light = bus["light"].value, model.intensities()
        backend.set_motors(0.8, 0.8)
        await asyncio.sleep(1.0)
        backend.set_motors(0.0, 0.0)
        await asyncio.sleep(0.5)  # stopped, and the last reports are in
        ticks, travel = bus["encoder"].value, world.travel_m
        await backend.close()
        return *light, ticks, travel

    published, sensed, ticks, travel_m = run_virtual(scenario())
    # ADC voltage, analogRead, the SENSORS frame and the calibration, back to where it began:
    # within the sensor's noise (0.005) and one ADC count.
    assert published == pytest.approx(sensed, abs=4 * 0.005 + 1 / 1023)
    assert len(set(published)) > 1  # the four sensors see different light
    # Each tick of real travel was one edge on the interrupt pin, counted by the firmware.
    assert travel_m > 0.15
    assert abs(ticks - travel_m * 400.0) <= 1.5  # robot4.yaml: ticks_per_m 400


def test_another_robots_firmware_is_refused_before_anything_moves(robot4_elf: Path) -> None:
    # The wall follower's robot file against robot4's firmware: the host compares the
    # manifests and refuses to drive, one line per difference, as with a real board.
    runtime = build_runtime(
        WALLFOLLOWER,
        backend="firmware",
        robot_file=WALLFOLLOWER_FILE,
        options={"elf": robot4_elf},
    )
    with pytest.raises(BackendError) as info:
        run_virtual(runtime.run(5.0))
    message = str(info.value)
    assert "does not match robot 'wallfollower'; not driving it" in message
    assert "  sensor 'range': file has 3 rangefinders, device reports 2\n" in message
    assert "  sensor 'bump': file has 2 bumps, device reports none\n" in message
    assert isinstance(runtime.backend, FirmwareBackend)
    assert runtime.backend.world is not None and runtime.backend.world.travel_m == 0.0


def test_subsume_run_drives_the_robot_through_its_firmware(
    robot4_elf: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from subsume.cli import main

    args = ["run", str(ROBOT4_FILE), "--backend", "firmware", "--elf", str(robot4_elf)]
    assert main([*args, "--duration", "3", "--seed", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["link"]["state"] == "up" and out["distance_m"] > 0.1, out
    # The board has a link, yet it and its world are emulated: the summary says simulated.
    assert main([*args, "--duration", "1"]) == 0
    assert "seed 0: 1.0 s simulated in " in capsys.readouterr().out
    assert main([*args[:4], "--elf", str(robot4_elf.with_name("missing.elf"))]) == 1
    err = capsys.readouterr().err
    assert "missing.elf does not exist: build it with `make -C firmware`" in err
    assert "Traceback" not in err


def test_whatif_runs_a_firmware_run_again_byte_for_byte(
    robot4_elf: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from subsume.cli import main

    trace, again = tmp_path / "t.jsonl", tmp_path / "again.jsonl"
    run = ["run", str(ROBOT4_FILE), "--backend", "firmware", "--elf", str(robot4_elf)]
    assert main([*run, "--duration", "4", "--seed", "5", "--trace", str(trace)]) == 0
    capsys.readouterr()
    assert main(["whatif", str(trace), "--trace", str(again)]) == 0
    assert "identical" in capsys.readouterr().out
    assert again.read_bytes() == trace.read_bytes()
    # A firmware that is not the one the run ran is refused, as a changed robot file is.
    other = tmp_path / "other.elf"
    other.write_bytes(robot4_elf.read_bytes() + b"\0")
    header = json.loads(trace.read_text(encoding="utf-8").splitlines()[0])
    header["backend"]["elf"] = str(other)
    lines = trace.read_text(encoding="utf-8").splitlines()
    trace.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n", encoding="utf-8")
    assert main(["whatif", str(trace)]) == 2
    assert f"the firmware {other} changed since this run" in capsys.readouterr().err
