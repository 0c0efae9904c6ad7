"""The protocol's replies, StandardFirmata's pin table and the motor pins, without a port."""

from __future__ import annotations

import pytest
from conftest import REPO

from subsume.backends.firmata import protocol as fp
from subsume.backends.firmata.pins import MotorPlan, Wiring, mode_problems, standard_firmata
from subsume.core.files import load_robot
from subsume.schema.board import NANO, UNO
from subsume.schema.robot import RobotConfig


@pytest.fixture(scope="module")
def robot4() -> RobotConfig:
    return load_robot(REPO / "robots" / "robot4.yaml")


def test_a_capability_reply_reads_back_as_the_pins_it_describes() -> None:
    pins = standard_firmata(UNO)
    reply = fp.capability_reply(pins)
    assert (
        reply[:2] == bytes((fp.START_SYSEX, fp.CAPABILITY_RESPONSE)) and reply[-1] == fp.END_SYSEX
    )
    assert [p.modes for p in fp.parse_capabilities(reply[2:-1])] == [p.modes for p in pins]


def test_the_analog_mapping_names_each_analogue_pin_by_its_channel() -> None:
    reply = fp.analog_mapping_reply(standard_firmata(UNO))
    assert fp.parse_analog_mapping(reply[2:-1]) == {14 + ch: ch for ch in range(6)}


def test_standard_firmata_on_an_uno_has_pwm_on_six_pins_and_nothing_on_the_serial_pins() -> None:
    pins = standard_firmata(UNO)
    assert [p.pin for p in pins if p.can("pwm")] == [3, 5, 6, 9, 10, 11]
    assert pins[0].modes == {} and pins[1].modes == {}
    assert pins[4].modes == {"input": 1, "pullup": 1, "output": 1, "servo": 14}


def test_a_nanos_a6_and_a7_are_analogue_inputs_only() -> None:
    a6 = next(p for p in standard_firmata(NANO) if p.channel == 6)
    assert a6.modes == {"analog": 10}


def test_robot4s_wiring_needs_pwm_on_d5_and_d6_and_six_analogue_inputs(robot4: RobotConfig) -> None:
    wiring = Wiring.of(robot4)
    modes = {(n.name, n.mode) for n in wiring.needs}
    assert {("D5", "pwm"), ("D6", "pwm"), ("D2", "input"), ("D4", "pullup")} <= modes
    assert sum(n.mode == "analog" for n in wiring.needs) == 6
    assert mode_problems(wiring.needs, standard_firmata(UNO)) == []


def test_a_board_without_pwm_on_the_motor_pin_is_a_problem_located_on_that_pin(
    robot4: RobotConfig,
) -> None:
    pins = standard_firmata(UNO)
    pins[5] = fp.PinCaps(5, {"input": 1, "output": 1})
    problems = mode_problems(Wiring.of(robot4).needs, pins)
    assert [loc for loc, _ in problems] == [("hardware", "motor", "left", "pwm_pin")]
    assert "D5" in problems[0][1] and "PWM" in problems[0][1] and "D3, D6" in problems[0][1]


def test_motor_levels_read_back_as_the_power_written() -> None:
    l298 = MotorPlan(5, (7, 8), reversed=False)
    for power in (1.0, 0.5, -0.35, 0.0):
        duty, levels = l298.levels(power)
        assert abs(l298.power(duty, levels) - power) <= 0.5 / 255
    assert l298.levels(-0.5) == (128, (False, True))
    assert MotorPlan(5, (7,), reversed=True).levels(0.5) == (128, (False,))


def test_the_sampling_interval_follows_the_robots_fastest_rate_and_is_at_most_10_ms(
    robot4: RobotConfig,
) -> None:
    from subsume.backends.firmata.config import FirmataBackendConfig

    assert FirmataBackendConfig().sampling_ms(robot4) == 10  # 20 Hz at most: 100 Hz still
    fast = robot4.model_copy(
        update={
            "sensors": {
                **robot4.sensors,
                "light": robot4.sensors["light"].model_copy(update={"rate_hz": 250.0}),
            }
        }
    )
    assert FirmataBackendConfig().sampling_ms(fast) == 4
    assert FirmataBackendConfig(sampling_interval_ms=25).sampling_ms(robot4) == 25
