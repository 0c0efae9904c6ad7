"""Robots on a Raspberry Pi's pins through gpiozero, on gpiozero's own mock pins, with the
simulator on the far side of every pin, all in virtual time.

Nothing of ours is mocked: the host side is gpiozero's ``Motor``, ``PhaseEnableMotor``,
``MCP3008``, ``RotaryEncoder``, ``Button``, ``LineSensor`` and ``DistanceSensor`` on
gpiozero's ``MockFactory`` pins; the far side is the simulated robot, through gpiozero's
``MockPWMPin``, ``MockTriggerPin`` and ``MockSPIDevice``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO

from subsume.backends.conformance import CHECKS, run_check
from subsume.backends.gpio.mock import MockPinsBackend
from subsume.core.files import load_robot
from subsume.core.session import Session, build_backend
from subsume.errors import BackendError
from subsume.schema.robot import RobotConfig

pytest.importorskip("gpiozero")

ROBOT4 = REPO / "robots" / "robot4.yaml"
WALLFOLLOWER = REPO / "robots" / "wallfollower.yaml"
LINEFOLLOWER = REPO / "robots" / "linefollower.yaml"

#: The line follower on a Pi: seven reflectance sensors on an MCP3008, an HC-SR04, and an
#: encoder on each powered wheel.
LINEFOLLOWER_GPIO = """
backends:
  - type: gpio
    motors:
      left:  {forward: GPIO17, backward: GPIO27}
      right: {forward: GPIO23, backward: GPIO24}
    sensors:
      line: {device: adc, channels: [0, 1, 2, 3, 4, 5, 6]}
      sonar: {device: distance_sensor, echo_pins: [GPIO20], trigger_pins: [GPIO21]}
      odometry: {device: rotary_encoder, pins: [[GPIO5, GPIO6], [GPIO19, GPIO26]]}
"""


def mock_pins(robot: RobotConfig, robot_file: Path, seed: int) -> MockPinsBackend:
    backend = build_backend(
        robot, backend="gpio", seed=seed, robot_file=robot_file, options={"mock_pins": True}
    )
    assert isinstance(backend, MockPinsBackend)
    return backend


def pin_states(backend: MockPinsBackend) -> dict[str, float]:
    """Every mock pin's state by name (a PWM pin's is its duty)."""
    assert backend.factory is not None
    return {info.name: float(pin.state) for info, pin in backend.factory.pins.items()}


def iterations(trace: Path) -> list[dict[str, Any]]:
    records = [json.loads(line) for line in trace.read_text().splitlines()[1:]]
    return [r for r in records if r.get("type") == "it"]


def linefollower_file(tmp_path: Path, gpio: str = LINEFOLLOWER_GPIO) -> Path:
    text = LINEFOLLOWER.read_text().replace("../sims/", f"{REPO}/sims/") + gpio
    path = tmp_path / "linefollower.yaml"
    path.write_text(text)
    return path


def test_robot4_reaches_a_bulb_through_gpiozero() -> None:
    robot = load_robot(ROBOT4)
    backend = mock_pins(robot, ROBOT4, seed=3)
    result = Session(robot, backend=backend, robot_file=ROBOT4, seed=3, duration_s=40.0).run_sync()
    assert result.stopped_by == "duration"
    assert result.metrics["bulbs_reached"] >= 1
    # Every light and range reading was an SPI exchange with the mock MCP3008: 6 channels at
    # 20 Hz for 40 s, and the first reading at the start.
    assert result.backend["adc_reads"] == 6 * (20 * 40 + 1)
    assert backend.last_motors == (0.0, 0.0)
    assert backend.world is not None and backend.world.wheels == (0.0, 0.0)


@pytest.mark.parametrize(
    ("robot_file", "seed"), [(ROBOT4, 3), (WALLFOLLOWER, 1)], ids=["robot4", "wallfollower"]
)
def test_every_reading_through_the_pins_is_the_simulators_own(
    robot_file: Path, seed: int, tmp_path: Path
) -> None:
    robot = load_robot(robot_file)
    sim, pins = tmp_path / "sim.jsonl", tmp_path / "pins.jsonl"
    Session(robot_file, seed=seed, duration_s=20.0, trace=sim).run_sync()
    backend = mock_pins(robot, robot_file, seed)
    Session(
        robot, backend=backend, robot_file=robot_file, seed=seed, duration_s=20.0, trace=pins
    ).run_sync()
    through_pins, simulated = iterations(pins), iterations(sim)
    assert len(through_pins) == 20 * 20
    # Same readings, same decisions, same powers, same poses: the pins lose nothing.
    assert through_pins == simulated


def test_sonar_encoders_and_adc_of_the_line_follower_come_through_exactly(
    tmp_path: Path,
) -> None:
    path = linefollower_file(tmp_path)
    robot = load_robot(path)
    sim, pins = tmp_path / "sim.jsonl", tmp_path / "pins.jsonl"
    Session(robot, robot_file=path, seed=5, duration_s=15.0, trace=sim).run_sync()
    backend = mock_pins(robot, path, seed=5)
    Session(robot, backend=backend, robot_file=path, seed=5, duration_s=15.0, trace=pins).run_sync()
    through_pins, simulated = iterations(pins), iterations(sim)
    assert through_pins == simulated
    sonar = {it["sensors"]["sonar"][0] for it in through_pins}
    ticks = [it["sensors"]["odometry"] for it in through_pins]
    assert len(sonar) > 10, "the sonar's echo should vary as the robot moves"
    assert ticks[-1] != ticks[0], "the wheel encoders should count"


def test_digital_line_sensors_read_the_tape_as_dark(tmp_path: Path) -> None:
    gpio = LINEFOLLOWER_GPIO.replace(
        "line: {device: adc, channels: [0, 1, 2, 3, 4, 5, 6]}",
        "line: {device: line_sensor, pins: [GPIO2, GPIO3, GPIO4, GPIO14, GPIO15, GPIO18, GPIO22]}",
    )
    # GPIO2 and GPIO3 hold a fixed pull-up: a line sensor there always reads high.
    path = linefollower_file(tmp_path, gpio.replace("GPIO2, GPIO3,", "GPIO7, GPIO8,"))
    robot = load_robot(path)
    backend = mock_pins(robot, path, seed=5)
    trace = tmp_path / "pins.jsonl"
    Session(robot, backend=backend, robot_file=path, duration_s=5.0, trace=trace).run_sync()
    readings = [v for it in iterations(trace) for v in it["sensors"]["line"]]
    assert set(readings) == {0.0, 1.0}, "a digital line sensor reads dark (0) or light (1)"


def test_motor_powers_become_pwm_duty_on_the_motor_pins() -> None:
    robot = load_robot(ROBOT4)
    backend = mock_pins(robot, ROBOT4, seed=0)
    seen: dict[str, Any] = {}

    class Probe:
        def iteration(self, now: float, state: Any) -> None:
            if "pins" in seen or backend.factory is None:
                return
            backend.set_motors(0.5, -0.3)
            states = pin_states(backend)
            seen["pins"] = [states[f"GPIO{n}"] for n in (17, 27, 22, 23, 24, 25)]
            assert backend.world is not None
            seen["wheels"] = backend.world.wheels

    Session(robot, backend=backend, duration_s=0.2, observers=[Probe()]).run_sync()
    # Left: IN1 at 50% duty, IN2 low, ENA held on; right: IN3 low, IN4 at 30%, ENB on.
    assert seen["pins"] == [0.5, 0.0, 1.0, 0.0, 0.3, 1.0]
    assert seen["wheels"] == pytest.approx((0.5, -0.3))


def test_a_phase_enable_driver_takes_direction_from_phase_and_speed_from_enable() -> None:
    robot = load_robot(WALLFOLLOWER)
    backend = mock_pins(robot, WALLFOLLOWER, seed=0)
    seen: dict[str, Any] = {}

    class Probe:
        def iteration(self, now: float, state: Any) -> None:
            if "pins" in seen or backend.factory is None:
                return
            backend.set_motors(-0.4, 0.6)
            states = pin_states(backend)
            seen["pins"] = [states[f"GPIO{n}"] for n in (5, 12, 6, 13)]
            assert backend.world is not None
            seen["wheels"] = backend.world.wheels

    Session(robot, backend=backend, duration_s=0.2, observers=[Probe()]).run_sync()
    assert seen["pins"] == [1.0, 0.4, 0.0, 0.6]
    assert seen["wheels"] == pytest.approx((-0.4, 0.6))


def test_the_pins_vanishing_mid_run_stop_the_robot_and_end_the_run_with_the_reason(
    tmp_path: Path,
) -> None:
    robot = load_robot(ROBOT4)
    backend = mock_pins(robot, ROBOT4, seed=3)

    class Unplug:
        def iteration(self, now: float, state: Any) -> None:
            if now >= 5.0 and backend.factory is not None and backend.lost is None:
                backend.factory.close()  # every pin released under the devices' feet

    trace = tmp_path / "t.jsonl"
    session = Session(robot, backend=backend, duration_s=30.0, trace=trace, observers=[Unplug()])
    with pytest.raises(BackendError, match="GPIO device stopped answering"):
        session.run_sync()
    assert backend.lost is not None
    assert backend.world is not None and backend.world.wheels == (0.0, 0.0)
    assert backend.last_motors == (0.0, 0.0)
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    lost = [r for r in records if r.get("kind") == "gpio_lost"]
    assert len(lost) == 1 and 5.0 <= lost[0]["t"] <= 5.1
    assert records[-1]["type"] == "end" and records[-1]["stopped_by"] == "error"
    assert iterations(trace)[-1]["t"] <= 5.1


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_the_mock_pins_backend_conforms(check: str) -> None:
    robot = load_robot(ROBOT4)
    run_check(check, lambda: mock_pins(robot, ROBOT4, seed=3), robot)


def test_a_stop_request_as_a_signal_sends_it_stops_the_motor_pins() -> None:
    robot = load_robot(ROBOT4)
    backend = mock_pins(robot, ROBOT4, seed=3)
    before: list[tuple[float, float]] = []
    session: Session

    class Interrupt:
        def iteration(self, now: float, state: Any) -> None:
            if now >= 3.0 and not before:
                assert backend.world is not None
                before.append(backend.world.wheels)
                session.request_stop("sigint")  # what SIGINT and SIGTERM do (run_sync)

    session = Session(robot, backend=backend, seed=3, duration_s=30.0, observers=[Interrupt()])
    result = session.run_sync()
    assert result.stopped_by == "sigint"
    assert before[0] != (0.0, 0.0), "the motors were driven before the stop"
    # The simulated wheels turn as the motor pins say: both pins of each motor at zero duty.
    assert backend.world is not None and backend.world.wheels == (0.0, 0.0)


def test_an_error_during_the_run_still_stops_the_motors() -> None:
    robot = load_robot(ROBOT4)
    backend = mock_pins(robot, ROBOT4, seed=3)

    class Breaks:
        def iteration(self, now: float, state: Any) -> None:
            if now >= 2.0:
                raise RuntimeError("an observer broke")

    with pytest.raises(RuntimeError, match="an observer broke"):
        Session(robot, backend=backend, seed=3, duration_s=30.0, observers=[Breaks()]).run_sync()
    assert backend.world is not None and backend.world.wheels == (0.0, 0.0)
    assert backend.last_motors == (0.0, 0.0)
    assert backend.devices is None, "every gpiozero device is closed"


def test_run_backend_gpio_mock_pins_from_the_command_line_reaches_a_bulb(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from subsume.cli import main

    argv = ["run", str(ROBOT4), "--backend", "gpio", "--mock-pins", "--seed", "3"]
    assert main([*argv, "--duration", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["metrics"]["bulbs_reached"] >= 1
    assert out["pins"] == "mock" and out["adc_reads"] == 6 * (20 * 20 + 1)


@pytest.mark.parametrize("check", ["set_motors_is_applied", "readings_have_the_declared_shape"])
def test_the_real_time_gpio_backend_conforms_on_gpiozeros_mock_factory(check: str) -> None:
    # On the wall clock (a real-time backend): short, and only the checks that do not count
    # readings against the clock. No far side: the ADC reads 0, the encoder stays put.
    from gpiozero.pins.mock import MockFactory, MockPWMPin

    from subsume.backends.gpio.backend import GpioBackend
    from subsume.core.session import backend_config

    robot = load_robot(ROBOT4)
    settings = backend_config(robot, "gpio")

    def make() -> GpioBackend:
        return GpioBackend(robot, settings, factory=MockFactory(pin_class=MockPWMPin))

    run_check(check, make, robot, seconds=0.3)


def test_the_same_seed_on_mock_pins_gives_the_same_trace_byte_for_byte(tmp_path: Path) -> None:
    path = linefollower_file(tmp_path)
    robot = load_robot(path)
    traces = []
    for k in range(2):
        trace = tmp_path / f"run{k}.jsonl"
        backend = mock_pins(robot, path, seed=7)
        Session(
            robot, backend=backend, robot_file=path, seed=7, duration_s=6.0, trace=trace
        ).run_sync()
        traces.append(trace.read_bytes())
    assert traces[0] == traces[1]
    header = json.loads(traces[0].splitlines()[0])
    assert header["backend"]["pins"] == "mock"
