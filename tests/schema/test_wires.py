"""Wires and commitment in a robot file: located errors, lint warnings, the schema."""

from __future__ import annotations

from pathlib import Path

import pytest

from subsume.cli import main
from subsume.core.files import validate_robot
from subsume.errors import ConfigError
from subsume.observe.lint import chatter_problems, lint
from subsume.schema.loader import parse_document

#: A valid wired robot that lints clean; each test changes one thing.
WIRED = """\
robot: wired
sensors:
  range: {kind: rangefinder, rate_hz: 20}
motor:
  rate_hz: 20
  moves: {forward: [0.8, 0.8], spin_left: [-0.6, 0.6], spin_right: [0.6, -0.6]}
behaviours:
  - name: avoid
    type: proximity_avoid
    priority: 30
    inputs: {range: range}
    min_hold_s: 0.5
  - name: wander
    type: random_walk
    priority: 10
wires:
  - suppress: {by: avoid, of: wander, hold_s: 0.5}
backend: {type: fake}
"""


def edit(old: str, new: str) -> str:
    assert WIRED.count(old) == 1, old
    return WIRED.replace(old, new)


def problems(text: str) -> list[str]:
    with pytest.raises(ConfigError) as err:
        validate_robot(parse_document(text, Path("bot.yaml")))
    return err.value.problems


def warnings(text: str) -> list[str]:
    doc = parse_document(text, Path("bot.yaml"))
    return lint(validate_robot(doc), doc)


def test_the_wired_robot_is_valid_and_lints_clean() -> None:
    cfg = validate_robot(parse_document(WIRED, Path("bot.yaml")))
    assert not cfg.strict_priority
    assert cfg.wires[0].kind == "suppress" and cfg.wires[0].spec.hold_s == 0.5
    assert warnings(WIRED) == []


def test_a_wire_naming_an_unknown_behaviour_is_an_error_at_its_name() -> None:
    text = edit("by: avoid, of: wander", "by: avoid, of: wandr")
    assert problems(text) == [
        "bot.yaml:17:27: wires.0.suppress.of: no behaviour named 'wandr'"
        " (behaviours: avoid, wander)"
    ]


def test_a_wire_on_itself_is_an_error() -> None:
    assert problems(edit("of: wander", "of: avoid")) == [
        "bot.yaml:17:27: wires.0.suppress.of: 'avoid' cannot suppress itself"
    ]


def test_a_cycle_of_wires_is_an_error_at_the_wire_that_closes_it() -> None:
    text = edit(
        "  - suppress: {by: avoid, of: wander, hold_s: 0.5}\n",
        "  - suppress: {by: avoid, of: wander, hold_s: 0.5}\n"
        "  - inhibit: {by: wander, of: avoid}\n",
    )
    [problem] = problems(text)
    assert problem.startswith("bot.yaml:18:27: wires.1.inhibit.of: this wire closes a cycle")


def test_a_wire_with_both_kinds_or_neither_is_an_error() -> None:
    text = edit("  - suppress: {by: avoid, of: wander, hold_s: 0.5}", "  - {hold: 1}")
    [problem] = problems(text)
    assert problem.startswith("bot.yaml:17:")
    assert "wires.0" in problem


def test_a_negative_hold_is_an_error_at_the_field() -> None:
    [problem] = problems(edit("hold_s: 0.5}", "hold_s: -1}"))
    assert problem.startswith("bot.yaml:17:39: wires.0.suppress.hold_s:")


def test_a_negative_min_hold_is_an_error_at_the_field() -> None:
    [problem] = problems(edit("min_hold_s: 0.5", "min_hold_s: -0.5"))
    assert problem.startswith("bot.yaml:12:5: behaviours.0.min_hold_s:")


def test_an_unknown_trigger_is_an_error() -> None:
    [problem] = problems(edit("  rate_hz: 20\n", "  rate_hz: 20\n  trigger: sometimes\n"))
    assert problem.startswith("bot.yaml:6:3: motor.trigger:")


def test_a_suppressor_that_always_wants_control_makes_its_target_unreachable() -> None:
    text = edit("by: avoid, of: wander", "by: wander, of: avoid")
    [warning] = warnings(text)
    assert warning.startswith("bot.yaml:17:16: warning: wires.0.suppress.by: 'wander'")
    assert "'avoid' can never win" in warning


def test_an_inhibited_always_active_layer_does_not_hide_the_layers_below() -> None:
    text = edit("    priority: 10\n", "    priority: 40\n").replace(
        "suppress: {by: avoid, of: wander, hold_s: 0.5}", "inhibit: {by: avoid, of: wander}"
    )
    assert warnings(text) == []


def test_a_wire_on_a_disabled_layer_is_reported() -> None:
    text = edit("    priority: 10\n", "    priority: 10\n    enabled: false\n")
    [warning] = warnings(text)
    assert "wires.0.suppress.of: 'wander' is disabled, so this wire never acts" in warning


def test_preempts_without_a_committed_layer_below_is_reported() -> None:
    text = edit("    min_hold_s: 0.5\n", "    preempts: true\n")
    [warning] = warnings(text)
    assert warning.startswith("bot.yaml:12:5: warning: behaviours.0.preempts:")


def test_chatter_warns_each_layer_of_the_pair_without_min_hold() -> None:
    cfg = validate_robot(parse_document(WIRED, Path("bot.yaml")))
    assert chatter_problems(cfg, 4, ("avoid", "wander"), 3.0) == []
    [(loc, message)] = chatter_problems(cfg, 9, ("avoid", "wander"), 3.0)
    assert loc == ("behaviours", 1, "name")
    assert "switched 9 times in one second at 3.00 s" in message and "'wander'" in message


def test_check_reports_a_wire_error_with_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(edit("by: avoid,", "by: avod,"))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:17:16: wires.0.suppress.by: no behaviour named 'avod'")
    assert "Traceback" not in err


def test_check_summarises_the_wires_of_a_valid_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "wired.yaml"
    path.write_text(edit("  rate_hz: 20\n", "  rate_hz: 20\n  trigger: on_change\n"))
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.rstrip().endswith("at 20 Hz (on_change); backend fake; avoid suppresses wander")


def test_the_schema_describes_wires_and_triggers(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["schema"]) == 0
    out = capsys.readouterr().out
    assert '"WireSpec"' in out and '"on_change"' in out and '"min_hold_s"' in out
