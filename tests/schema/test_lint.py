"""``subsume check`` lints valid stacks: each warning, what triggers it and what does not."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import REPO

from subsume.cli import main
from subsume.core.files import validate_robot
from subsume.observe.lint import lint, lint_problems
from subsume.schema.loader import parse_document, read_document

#: A valid robot whose stack lints clean; the tests below change one thing each.
CLEAN = """\
robot: linted
sensors:
  range: {kind: rangefinder, rate_hz: 20}
  encoder: {kind: wheel_encoder, rate_hz: 10}
motor:
  rate_hz: 20
  moves:
    forward: [0.8, 0.8]
    spin_left: [-0.6, 0.6]
    spin_right: [0.6, -0.6]
    back_arc_left: [0.0, -0.8]
    coast: [0.0, 0.0]
  duty:
    - {behaviour: slip, off_every: 3}
behaviours:
  - name: avoid
    type: proximity_avoid
    priority: 30
    inputs: {range: range}
  - name: slip
    type: slip_recovery
    priority: 20
    inputs: {encoder: encoder, drive: motor}
  - name: wander
    type: random_walk
    priority: 10
backend: {type: fake}
"""


def warnings(text: str) -> list[str]:
    doc = parse_document(text, Path("bot.yaml"))
    return lint(validate_robot(doc), doc)


def edit(old: str, new: str) -> str:
    assert CLEAN.count(old) == 1, old
    return CLEAN.replace(old, new)


def test_the_clean_robot_has_no_warnings() -> None:
    assert warnings(CLEAN) == []


@pytest.mark.parametrize("robot", ["robot4.yaml", "wallfollower.yaml"])
def test_the_shipped_robots_lint_clean(robot: str) -> None:
    path = REPO / "robots" / robot
    doc = parse_document(path.read_text(encoding="utf-8"), path)
    assert lint(validate_robot(doc), doc) == []


# (a) A layer that always wants control, above others ----------------------------------------


def test_an_always_active_layer_above_others_makes_them_unreachable() -> None:
    text = edit(
        "    type: random_walk\n    priority: 10", "    type: random_walk\n    priority: 25"
    )
    assert warnings(text) == [
        "bot.yaml:26:5: warning: behaviours.2.priority: 'wander' (random_walk) always wants"
        " control, so the layer below it ('slip') can never win; give it the lowest priority"
    ]


def test_an_always_active_layer_at_the_bottom_is_fine_and_disabled_layers_do_not_count() -> None:
    disabled_below = edit(
        "    type: random_walk\n    priority: 10",
        "    type: random_walk\n    priority: 25",
    ).replace("    type: slip_recovery\n", "    type: slip_recovery\n    enabled: false\n")
    assert [w for w in warnings(disabled_below) if "always wants control" in w] == []
    assert warnings(CLEAN) == []


# (b) A sensor no behaviour reads -------------------------------------------------------------


def test_a_sensor_no_behaviour_reads_is_reported_where_it_is_declared() -> None:
    text = edit("  encoder: {kind", "  light: {kind: light}\n  encoder: {kind")
    assert warnings(text) == [
        "bot.yaml:4:3: warning: sensors.light: no behaviour reads sensor 'light';"
        " bind it or remove it"
    ]


def test_a_sensor_read_only_by_a_disabled_layer_is_not_reported() -> None:
    text = edit("    type: proximity_avoid\n", "    type: proximity_avoid\n    enabled: false\n")
    assert not any("sensors.range" in w for w in warnings(text))


# (c) A duty rule for a behaviour that never moves ---------------------------------------------


def test_a_duty_rule_for_a_behaviour_whose_moves_all_stop_is_reported() -> None:
    text = edit(
        "    inputs: {encoder: encoder, drive: motor}",
        "    inputs: {encoder: encoder, drive: motor}\n"
        "    params: {spin_move: stop, back_arc_move: coast}",
    )
    assert warnings(text) == [
        "bot.yaml:14:8: warning: motor.duty.0.behaviour: 'slip' never moves the robot"
        " (its moves: stop, coast), so switching its motors off changes nothing"
    ]


def test_a_duty_rule_for_a_behaviour_with_one_real_move_is_fine() -> None:
    text = edit(
        "    inputs: {encoder: encoder, drive: motor}",
        "    inputs: {encoder: encoder, drive: motor}\n    params: {spin_move: stop}",
    )
    assert warnings(text) == []


def test_a_duty_rule_for_a_disabled_behaviour_is_reported() -> None:
    text = edit("    type: slip_recovery\n", "    type: slip_recovery\n    enabled: false\n")
    assert warnings(text) == [
        "bot.yaml:14:8: warning: motor.duty.0.behaviour: 'slip' is disabled,"
        " so this duty rule never applies"
    ]


def test_a_duty_rule_for_a_type_that_proposes_raw_powers_is_not_judged() -> None:
    text = edit(
        "  - name: wander\n    type: random_walk",
        "  - name: wander\n    type: wall_follow\n    inputs: {range: range}\n"
        "    params: {left_sensor: 0, front_sensor: 0, right_sensor: 1}",
    ).replace("{behaviour: slip,", "{behaviour: wander,")
    assert warnings(text) == []


# (d) An input bound to a slow signal ----------------------------------------------------------


def test_an_input_much_slower_than_the_control_rate_is_reported_at_its_slot() -> None:
    text = edit(
        "  encoder: {kind: wheel_encoder, rate_hz: 10}",
        "  encoder: {kind: wheel_encoder, rate_hz: 4}",
    )
    assert warnings(text) == [
        "bot.yaml:23:14: warning: behaviours.1.inputs.encoder: 'encoder' is published at 4 Hz,"
        " under a quarter of the 20 Hz control rate: 'slip' acts on each reading for 5"
        " iterations; raise its rate_hz"
    ]


def test_an_input_at_a_quarter_of_the_control_rate_is_fine() -> None:
    text = edit(
        "  encoder: {kind: wheel_encoder, rate_hz: 10}",
        "  encoder: {kind: wheel_encoder, rate_hz: 5}",
    )
    assert warnings(text) == []


def test_the_motor_signal_runs_at_the_control_rate_and_is_never_slow() -> None:
    config = validate_robot(parse_document(CLEAN, Path("bot.yaml")))
    assert not any(loc[-1] == "drive" for loc, _ in lint_problems(config))


# The command ----------------------------------------------------------------------------------


@pytest.fixture
def linty(tmp_path: Path) -> Path:
    path = tmp_path / "linty.yaml"
    path.write_text(edit("  encoder: {kind", "  light: {kind: light}\n  encoder: {kind"))
    return path


def test_check_prints_warnings_and_still_passes(
    linty: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check", str(linty)]) == 0
    out, err = capsys.readouterr()
    assert err == f"{linty}:4:3: warning: sensors.light: no behaviour reads sensor 'light';" + (
        " bind it or remove it\n"
    )
    assert out.startswith(f"{linty}: ok: robot 'linted'")


def test_check_strict_fails_on_a_warning(linty: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", "--strict", str(linty)]) == 2
    out, err = capsys.readouterr()
    assert "warning: sensors.light" in err
    assert out == ""


def test_check_strict_passes_a_clean_robot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "clean.yaml"
    path.write_text(CLEAN)
    assert main(["check", "--strict", str(path)]) == 0
    assert capsys.readouterr().err == ""


def test_a_warning_names_a_few_of_the_layers_below_and_counts_the_rest(tmp_path: Path) -> None:
    text = (REPO / "robots" / "robot4.yaml").read_text()
    extra = "".join(
        f"  - {{name: rw{i}, type: random_walk, priority: {100 + i}}}\n" for i in range(30)
    )
    path = tmp_path / "tall.yaml"
    path.write_text(text.replace("behaviours:\n", "behaviours:\n" + extra, 1))
    doc = read_document(path)
    warnings = lint(validate_robot(doc), doc)
    top = next(w for w in warnings if "'rw29' (random_walk)" in w)
    assert "('rw28', 'rw27', 'rw26', 'rw25', 'rw24' and 28 more)" in top
