"""Robot files: every error names the file, line, column and field, and exits 2."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import REPO

from subsume.cli import main
from subsume.core.files import load_robot
from subsume.errors import ConfigError

ROBOT4 = (REPO / "robots" / "robot4.yaml").read_text()


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    return path


def errors_of(path: Path) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_robot(path)
    return info.value.problems


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), start=1) if needle in line)


def assert_one_error(path: Path, line: int, field: str, message: str) -> None:
    problems = errors_of(path)
    assert len(problems) == 1, problems
    m = re.match(r"^(.+):(\d+):(\d+): (\S+): (.+)$", problems[0])
    assert m, problems[0]
    assert m.group(1) == str(path)
    assert int(m.group(2)) == line
    assert m.group(4) == field
    assert message in m.group(5)


def test_robot4_is_valid() -> None:
    cfg = load_robot(REPO / "robots" / "robot4.yaml")
    assert [b.name for b in sorted(cfg.behaviours, key=lambda b: -b.priority)] == [
        "bucket_avoidance",
        "slip_recovery",
        "goal_seeking",
        "random_walk",
    ]


def test_yaml_syntax_error_names_its_line(tmp_path: Path) -> None:
    text = ROBOT4.replace("rate_hz: 20\n  moves:", "rate_hz: [20\n  moves:")
    path = write(tmp_path, text)
    problems = errors_of(path)
    assert len(problems) == 1
    assert problems[0].startswith(f"{path}:")
    assert ": <yaml>: " in problems[0]
    assert int(problems[0].split(":")[1]) >= line_of(text, "rate_hz: [20")


def test_wrong_type_names_the_field_and_line(tmp_path: Path) -> None:
    text = ROBOT4.replace("mass_kg: 1.5", "mass_kg: heavy")
    path = write(tmp_path, text)
    assert_one_error(path, line_of(text, "mass_kg: heavy"), "body.mass_kg", "valid number")


@pytest.mark.parametrize(
    ("value", "what"),
    [
        ("[0.12, 0.2]", "not a list"),
        ("round", "not a string ('round')"),
        ("3", "not a number (3)"),
        ("", "not left empty"),
    ],
)
def test_a_section_that_is_not_a_mapping_says_so_without_a_class_name(
    tmp_path: Path, value: str, what: str
) -> None:
    body = ROBOT4[ROBOT4.index("body:\n") : ROBOT4.index("\nsensors:")]
    text = ROBOT4.replace(body, f"body: {value}\n")
    path = write(tmp_path, text)
    assert_one_error(
        path,
        line_of(text, f"body: {value}"),
        "body",
        f"should be a mapping of fields (key: value), {what}",
    )
    assert "BodyConfig" not in errors_of(path)[0]


def test_missing_field_names_the_parent_line(tmp_path: Path) -> None:
    text = ROBOT4.replace("    priority: 30\n", "")
    path = write(tmp_path, text)
    assert_one_error(
        path, line_of(text, "- name: slip_recovery"), "behaviours.1.priority", "missing"
    )


def test_unknown_key_is_an_error(tmp_path: Path) -> None:
    text = ROBOT4.replace("  mass_kg: 1.5", "  mass_kg: 1.5\n  colour: red")
    path = write(tmp_path, text)
    assert_one_error(path, line_of(text, "colour: red"), "body.colour", "unknown key")


def test_binding_to_a_missing_signal_is_an_error(tmp_path: Path) -> None:
    text = ROBOT4.replace("inputs: {light: light}", "inputs: {light: lights}")
    path = write(tmp_path, text)
    assert_one_error(
        path,
        line_of(text, "inputs: {light: lights}"),
        "behaviours.2.inputs.light",
        "no signal named 'lights'",
    )


def test_a_duplicate_priority_is_an_error(tmp_path: Path) -> None:
    text = ROBOT4.replace("priority: 10", "priority: 20")
    path = write(tmp_path, text)
    lines = [i for i, ln in enumerate(text.splitlines(), start=1) if "priority: 20" in ln]
    assert_one_error(path, lines[1], "behaviours.3.priority", "already used by 'goal_seeking'")


def test_an_unknown_behaviour_type_is_an_error(tmp_path: Path) -> None:
    text = ROBOT4.replace("type: random_walk", "type: random_stroll")
    path = write(tmp_path, text)
    assert_one_error(
        path, line_of(text, "type: random_stroll"), "behaviours.3.type", "unknown behaviour type"
    )


def test_a_bad_behaviour_param_is_an_error(tmp_path: Path) -> None:
    text = ROBOT4.replace("threshold_m: 0.40", "threshold_m: near")
    path = write(tmp_path, text)
    assert_one_error(
        path, line_of(text, "threshold_m: near"), "behaviours.0.params.threshold_m", "number"
    )


def test_a_param_naming_a_missing_move_is_an_error(tmp_path: Path) -> None:
    text = ROBOT4.replace(
        "moves: [arc_right, forward, forward, arc_left]",
        "moves: [arc_right, forward, forward, veer]",
    )
    path = write(tmp_path, text)
    assert_one_error(
        path, line_of(text, "veer]"), "behaviours.2.params.moves.3", "no move named 'veer'"
    )


def test_a_duty_rule_naming_a_missing_behaviour_is_an_error(tmp_path: Path) -> None:
    text = ROBOT4.replace(
        "{behaviour: goal_seeking, off_every: 3}", "{behaviour: goal_seeker, off_every: 3}"
    )
    path = write(tmp_path, text)
    assert_one_error(
        path, line_of(text, "goal_seeker,"), "motor.duty.0.behaviour", "no behaviour named"
    )


def test_a_power_out_of_range_is_an_error(tmp_path: Path) -> None:
    text = ROBOT4.replace("forward:       [0.8, 0.8]", "forward:       [0.8, 1.8]")
    path = write(tmp_path, text)
    assert_one_error(
        path, line_of(text, "[0.8, 1.8]"), "motor.moves.forward.1", "less than or equal to 1"
    )


def test_check_prints_one_summary_line_for_a_valid_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(REPO / "robots" / "robot4.yaml")]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    assert "bucket_avoidance(40) > slip_recovery(30) > goal_seeking(20) > random_walk(10)" in out[0]


def test_check_counts_one_of_a_thing_in_the_singular_and_a_bumper_as_its_two_switches(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = write(
        tmp_path,
        "robot: solo\n"
        "sensors:\n"
        "  bumper: {kind: bump}\n"
        "  range: {kind: rangefinder, count: 2, angles_deg: [-20, 20]}\n"
        "motor:\n"
        "  moves: {forward: [0.5, 0.5]}\n"
        "behaviours:\n"
        "  - {name: cruise, type: random_walk, priority: 10,\n"
        "     params: {forward_move: forward, spin_moves: [forward]}}\n",
    )
    arena = tmp_path / "arena.yaml"
    arena.write_text(
        "name: tiny\nsize_m: [2.0, 2.0]\nlamps: [{position_m: [1.5, 1.5]}]\n"
        "buckets: [{position_m: [0.5, 1.5]}]\nrocks: [{position_m: [1.5, 0.5], radius_m: 0.1}]\n"
        "start: {x_m: 0.5, y_m: 0.5, heading_deg: 45}\n"
    )
    assert main(["check", str(robot), str(arena)]) == 0
    out = capsys.readouterr().out
    # Every sensor whose reading has n values reads as n: the bumper's two switches too.
    assert "1 behaviour: cruise(10); sensors: bumperx2, rangex2; 1 move at 20 Hz" in out
    assert "arena 'tiny': 2 m x 2 m, 1 lamp, 1 bucket, 1 rock" in out


def test_check_exits_2_with_located_errors_and_no_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, ROBOT4.replace("mass_kg: 1.5", "mass_kg: [1"))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:")
    assert "Traceback" not in err


def test_check_of_a_missing_file_is_a_located_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check", str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml:1:1: <root>: file not found" in capsys.readouterr().err


def test_schema_is_json_schema_of_robot_files(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["title"] == "RobotConfig"
    assert "behaviours" in schema["properties"]
    assert schema["additionalProperties"] is False


def test_binding_a_slot_to_the_wrong_kind_of_signal_is_an_error(tmp_path: Path) -> None:
    text = ROBOT4.replace("inputs: {light: light}", "inputs: {light: range}")
    path = write(tmp_path, text)
    assert_one_error(
        path,
        line_of(text, "inputs: {light: range}"),
        "behaviours.2.inputs.light",
        "'range' is a rangefinder signal; this slot needs light",
    )


def test_goal_seeking_needs_one_move_per_light_sensor(tmp_path: Path) -> None:
    text = ROBOT4.replace("forward, forward, arc_left]", "forward, arc_left]")
    path = write(tmp_path, text)
    assert_one_error(
        path, line_of(text, "forward, arc_left]"), "behaviours.2.params.moves", "3 moves for 4"
    )


def test_bucket_avoidance_sensor_indices_must_exist(tmp_path: Path) -> None:
    text = ROBOT4.replace("right_sensors: [1]", "right_sensors: [2]")
    path = write(tmp_path, text)
    assert_one_error(
        path,
        line_of(text, "right_sensors: [2]"),
        "behaviours.0.params.right_sensors.0",
        "sensor index 2 is out of range for 2 rangefinders",
    )


def test_an_arena_whose_start_overlaps_a_bucket_is_a_located_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = (REPO / "sims" / "arena.yaml").read_text()
    bad = arena.replace("start: {x_m: 1.5, y_m: 1.5", "start: {x_m: 1.35, y_m: 2.3")
    path = tmp_path / "arena.yaml"
    path.write_text(bad)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    line = line_of(bad, "start:")
    assert err == f"{path}:{line}:1: start: the start (1.35, 2.3) overlaps bucket 0 at (1.35, 2.35)"
    robot = str(REPO / "robots" / "robot4.yaml")
    assert main(["run", robot, "--arena", str(path), "--duration", "1"]) == 2
    assert "overlaps bucket 0" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("old", "new", "field", "hint"),
    [
        ("radius_m: 0.12", "radius_mm: 0.12", "body.radius_mm", "radius_m"),
        ("type: random_walk", "type: random_wlak", "behaviours.3.type", "random_walk"),
        ("threshold_m: 0.40", "treshold_m: 0.40", "behaviours.0.params.treshold_m", "threshold_m"),
        ("inputs: {light: light}", "inputs: {light: lihgt}", "behaviours.2.inputs.light", "light"),
        ("forward, arc_left]", "forward, arc_lfet]", "behaviours.2.params.moves.3", "arc_left"),
        ("{behaviour: goal_seeking,", "{behaviour: goal_seeker,", "motor.duty.0.behaviour",
         "goal_seeking"),
    ],
)  # fmt: skip
def test_a_misspelt_name_gets_the_closest_known_one(
    tmp_path: Path, old: str, new: str, field: str, hint: str
) -> None:
    text = ROBOT4.replace(old, new, 1)
    assert text != ROBOT4
    path = write(tmp_path, text)
    assert_one_error(path, line_of(text, new), field, f"; did you mean '{hint}'?")


def test_an_arena_file_given_as_the_robot_is_one_line_that_says_so(
    capsys: pytest.CaptureFixture[str],
) -> None:
    arena = REPO / "sims" / "arena.yaml"
    assert main(["run", str(arena)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"{arena}:")
    assert "this is an arena file, not a robot file" in err
    assert f"--arena {arena}" in err


BACKENDS_LIST = "\nbackends:\n  - {type: serial, port: /dev/ttyUSB7, baud: 57600}\n"
#: robot4 without a backends: list of its own, for the tests that give it one.
ROBOT4_BARE = re.sub(r"\nbackends:\n(?:  .*\n)+", "\n", ROBOT4)


def test_run_backend_takes_another_backends_settings_from_the_backends_list(
    tmp_path: Path,
) -> None:
    from subsume.backends.serial.config import SerialBackendConfig
    from subsume.core.session import backend_config

    robot = load_robot(write(tmp_path, ROBOT4_BARE + BACKENDS_LIST))
    assert robot.backend.type == "sim"
    serial = backend_config(robot, "serial")
    assert isinstance(serial, SerialBackendConfig)
    assert (serial.type, serial.port, serial.baud) == (
        "serial",
        "/dev/ttyUSB7",
        57600,
    )
    # A backend the list does not name gets its defaults; the file's own stays its own.
    assert backend_config(robot, "fake").type == "fake"
    assert backend_config(robot, None) is robot.backend


def test_a_backend_set_twice_is_a_located_error(tmp_path: Path) -> None:
    text = ROBOT4_BARE + BACKENDS_LIST + "  - {type: sim}\n"
    path = write(tmp_path, text)
    assert_one_error(
        path,
        len(text.splitlines()),
        "backends.1.type",
        "backend 'sim' is already set in backend.type",
    )
