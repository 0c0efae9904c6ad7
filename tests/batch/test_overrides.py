"""--set and --sweep: parsing, addressing fields (behaviours by name), validation like the file."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import REPO

from subsume.core.files import load_robot, validate_robot
from subsume.errors import ConfigError, UsageError
from subsume.schema.loader import Document, read_document
from subsume.schema.overrides import (
    Override,
    apply_overrides,
    combinations,
    format_value,
    parse_set,
    parse_sweep,
)

ROBOT4_PATH = REPO / "robots" / "robot4.yaml"
ROBOT4_TEXT = ROBOT4_PATH.read_text()


@pytest.fixture(scope="module")
def doc() -> Document:
    return read_document(ROBOT4_PATH)


def line_of(needle: str) -> int:
    return next(i for i, ln in enumerate(ROBOT4_TEXT.splitlines(), start=1) if needle in ln)


def problems(doc: Document, *sets: str) -> list[str]:
    with pytest.raises(ConfigError) as info:
        validate_robot(apply_overrides(doc, [parse_set(s) for s in sets]))
    return info.value.problems


def located(problem: str) -> tuple[str, int, str, str]:
    """(override, line, field, message) of ``--set X=V: FILE:LINE:COL: field: message``."""
    m = re.match(r"^(--(?:set|sweep) \S+?): (.+?):(\d+):(\d+): (\S+): (.+)$", problem)
    assert m, problem
    assert m.group(2) == str(ROBOT4_PATH)
    return m.group(1), int(m.group(3)), m.group(5), m.group(6)


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("a.b=0.35", 0.35),
        ("a.b=3", 3),
        ("a.b=arc_left", "arc_left"),
        ("a.b=true", True),
        ("a.b=[25, -25]", [25, -25]),
        ("a.b=[25,-25]", [25, -25]),
        ("a.b={x: 1, y: [2]}", {"x": 1, "y": [2]}),
        ("a.b=", None),
        ("a.b=x=y", "x=y"),
    ],
)
def test_set_values_are_yaml(text: str, value: object) -> None:
    ov = parse_set(text)
    assert ov.path == ("a", "b")
    assert ov.value == value
    assert ov.option == "--set"


def test_sweep_values_split_at_top_level_commas_only() -> None:
    assert parse_sweep("x=0.1,0.2,0.3").values == [0.1, 0.2, 0.3]
    assert parse_sweep("x=[25,-25],[30, -30]").values == [[25, -25], [30, -30]]
    assert parse_sweep("x=forward,arc_left").values == ["forward", "arc_left"]
    assert parse_sweep("x={a: 1, b: 2},{a: 3}").values == [{"a": 1, "b": 2}, {"a": 3}]
    assert parse_sweep("x=7").values == [7]


@pytest.mark.parametrize(
    ("parse", "text", "message"),
    [
        (parse_set, "no_equals", "expected FIELD.PATH=VALUE"),
        (parse_set, "=3", "field path is empty"),
        (parse_set, "a..b=3", "field path is empty"),
        (parse_set, "a=[1,", "not valid YAML"),
        (parse_sweep, "a=", "no values"),
        (parse_sweep, "a=[1,2", "not valid YAML"),
    ],
)
def test_malformed_options_are_usage_errors(parse: object, text: str, message: str) -> None:
    with pytest.raises(UsageError) as info:
        parse(text)  # type: ignore[operator]
    assert message in str(info.value)
    assert info.value.exit_code == 2
    assert "\n" not in str(info.value)


def test_behaviours_are_addressed_by_name(doc: Document) -> None:
    new = apply_overrides(doc, [parse_set("behaviours.goal_seeking.params.ambient=0.35")])
    cfg = validate_robot(new)
    seek = next(b for b in cfg.behaviours if b.name == "goal_seeking")
    assert seek.params["ambient"] == 0.35
    assert new.applied[0][0] == ("behaviours", 2, "params", "ambient")
    # The original document is left as it was.
    original = load_robot(REPO / "robots" / "robot4.yaml").behaviours[2].params["ambient"]
    assert doc.data["behaviours"][2]["params"]["ambient"] == original != 0.35


def test_list_indices_and_whole_lists(doc: Document) -> None:
    cfg = validate_robot(
        apply_overrides(
            doc,
            [parse_set("motor.duty.0.off_every=2"), parse_set("sensors.range.angles_deg=[25,-25]")],
        )
    )
    assert cfg.motor.duty[0].off_every == 2
    assert cfg.sensors["range"].angles_deg == [25.0, -25.0]  # type: ignore[union-attr]


def test_missing_mappings_along_the_path_are_created(doc: Document) -> None:
    cfg = validate_robot(apply_overrides(doc, [parse_set("sensors.light.calibration.scale=0.002")]))
    assert cfg.sensors["light"].calibration.scale == 0.002  # type: ignore[union-attr]


def test_later_overrides_win(doc: Document) -> None:
    sets = [parse_set("body.radius_m=0.1"), parse_set("body.radius_m=0.11")]
    assert validate_robot(apply_overrides(doc, sets)).body.radius_m == 0.11


def test_a_wrong_type_points_at_the_files_line_and_names_the_override(doc: Document) -> None:
    (p,) = problems(doc, "behaviours.goal_seeking.params.ambient=abc")
    ov, line, field, message = located(p)
    assert ov == "--set behaviours.goal_seeking.params.ambient=abc"
    assert line == line_of("params: {ambient: estimate")
    assert field == "behaviours.2.params.ambient"
    assert "should be a number" in message


def test_a_constraint_of_the_model_is_checked(doc: Document) -> None:
    (p,) = problems(doc, "motor.duty.0.off_every=1")
    _, line, field, message = located(p)
    assert (line, field) == (line_of("off_every: 3"), "motor.duty.0.off_every")
    assert "greater than or equal to 2" in message


def test_an_unknown_param_of_a_behaviour(doc: Document) -> None:
    (p,) = problems(doc, "behaviours.goal_seeking.params.ambiant=0.3")
    _, line, field, message = located(p)
    assert field == "behaviours.2.params.ambiant"
    assert line == line_of("params: {ambient: estimate")
    assert "unknown param for behaviour type 'light_seek'" in message


def test_an_unknown_top_level_key(doc: Document) -> None:
    (p,) = problems(doc, "bodyy.radius_m=0.1")
    assert located(p)[2:] == ("bodyy", "unknown key; did you mean 'body'?")


def test_an_unknown_key_points_at_its_parent(doc: Document) -> None:
    (p,) = problems(doc, "body.radius=0.1")
    _, line, field, message = located(p)
    assert (line, field, message) == (
        line_of("body:"),
        "body.radius",
        "unknown key; did you mean 'radius_m'?",
    )


def test_a_behaviour_name_that_does_not_exist(doc: Document) -> None:
    with pytest.raises(ConfigError) as info:
        apply_overrides(doc, [parse_set("behaviours.goal_seeker.params.ambient=0.3")])
    (p,) = info.value.problems
    _, line, field, message = located(p)
    assert (line, field) == (line_of("behaviours:"), "behaviours")
    assert "no behaviour named 'goal_seeker'" in message
    assert "goal_seeking" in message


def test_a_path_through_a_scalar(doc: Document) -> None:
    with pytest.raises(ConfigError) as info:
        apply_overrides(doc, [parse_set("body.radius_m.x=1")])
    (p,) = info.value.problems
    assert located(p)[2:] == ("body.radius_m", "is a number (0.12), so it has no field 'x'")


def test_a_list_index_out_of_range(doc: Document) -> None:
    with pytest.raises(ConfigError) as info:
        apply_overrides(doc, [parse_set("motor.duty.3.off_every=2")])
    assert "no entry 3 (the list has entries 0..0)" in info.value.problems[0]


def test_a_problem_elsewhere_caused_by_an_override_names_it(doc: Document) -> None:
    # Duplicate priority: reported at the other behaviour, still attributed to the --set.
    (p,) = problems(doc, "behaviours.bucket_avoidance.priority=30")
    ov, _, field, message = located(p)
    assert ov == "--set behaviours.bucket_avoidance.priority=30"
    assert field == "behaviours.1.priority"
    assert "already used" in message


def test_a_model_check_of_the_parent_is_attributed_to_the_override(doc: Document) -> None:
    (p,) = problems(doc, "sensors.range.angles_deg=[25]")
    ov, line, field, message = located(p)
    assert ov == "--set sensors.range.angles_deg=[25]"
    assert field == "sensors.range"
    assert line == line_of("range: {kind: rangefinder")
    assert "angles_deg has 1 entry but count is 2" in message


def test_combinations_are_the_product_of_the_sweeps_first_slowest() -> None:
    sets = [parse_set("body.mass_kg=2")]
    a, b = parse_sweep("x=1,2"), parse_sweep("y=a,b,c")
    combos = combinations(sets, [a, b])
    assert len(combos) == 6
    assert [[o.value for o in c] for c in combos] == [
        [2, 1, "a"],
        [2, 1, "b"],
        [2, 1, "c"],
        [2, 2, "a"],
        [2, 2, "b"],
        [2, 2, "c"],
    ]
    assert combinations(sets, []) == [sets]


def test_the_same_field_swept_twice_is_a_usage_error() -> None:
    with pytest.raises(UsageError):
        combinations([], [parse_sweep("x=1,2"), parse_sweep("x=3")])


def test_a_sweep_value_is_shown_as_typed() -> None:
    assert str(Override("--sweep", ("a", "b"), [25, -25])) == "--sweep a.b=[25, -25]"
    assert str(parse_set("a={x: 1}")) == "--set a={x: 1}"
    assert format_value("arc_left") == "arc_left"
    assert format_value(0.35) == "0.35"


def test_every_bad_sweep_value_is_reported(doc: Document, tmp_path: Path) -> None:
    from subsume.batch.commands import build_plan

    with pytest.raises(ConfigError) as info:
        build_plan(
            ROBOT4_PATH,
            episodes=1,
            sweeps=["behaviours.goal_seeking.params.ambient=0.2,abc,0.3,xyz"],
        )
    ps = info.value.problems
    assert [located(p)[0] for p in ps] == [
        "--sweep behaviours.goal_seeking.params.ambient=abc",
        "--sweep behaviours.goal_seeking.params.ambient=xyz",
    ]
