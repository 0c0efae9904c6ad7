"""Text from outside reaches a generated sketch only inert: escaped in comments, or refused.

A robot file's name and a plug-in's kind and unit are free text: they reach the comments of
``robot_config.h`` and the ``Makefile`` escaped, so nothing in them runs at ``make`` or reaches
the compiler as code. Every name of the robot file's own (robot, sensors, behaviours, pins)
is an identifier, refused on its line by ``check`` and ``firmware`` alike; free text that
reaches no generated file (the description, the arena's path) leaves the sketch as it is.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import pytest
from conftest import REPO

from subsume.cli import main
from subsume.core.files import load_robot
from subsume.hardware.firmware import (
    FirmwareError,
    c_comment,
    make_comment,
    sketch_files,
    toolchain_missing,
)
from subsume.schema.sensor import SensorConfig, WireFormat

ROBOT4 = (REPO / "robots" / "robot4.yaml").read_text().replace("../sims/", f"{REPO}/sims/")
MISSING = toolchain_missing()

#: Text meant to run at ``make`` (it would create PWNED) or to reach the compiler as code.
HOSTILE = {
    "newline and $(shell)": "d\n$(shell touch PWNED)\n#",
    "#error": "c\n#error INJECTED\n#",
    "#include": "i\n#include <no_such_header.h>\n#",
    "$$": "$$(shell touch PWNED) $$PWNED",
    "backslash-newline": "b\\\n$(shell touch PWNED)",
    "trailing backslash": "t\\",
    "backslash, blank, newline": "s\\ \n#error INJECTED",
    "block comment end": "*/ #error INJECTED /*",
    "trigraph": "g??/\n#error INJECTED",
    "quotes": 'q\'"` "\\"',
    "carriage return": "r\r#error INJECTED\r",
    "a rule": "m\nall:\n\ttouch PWNED\n#",
    "NUL": "n\x00#error INJECTED",
    "non-ASCII": "Größe-ロボット-🤖\u2028#error INJECTED",
}
#: What a path can hold: no NUL, any other byte ("/" makes a folder).
PATHS = {
    **{what: text for what, text in HOSTILE.items() if "\x00" not in text},
    "a byte that is not UTF-8": os.fsdecode(b"u\xff\n#error INJECTED"),
}


def _yaml(text: str) -> str:
    """``text`` as a YAML double-quoted string: every character outside printable ASCII escaped."""
    inert = (ch if " " <= ch <= "~" and ch not in '"\\' else f"\\U{ord(ch):08x}" for ch in text)
    return f'"{"".join(inert)}"'


def _cases(cases: dict[str, str]) -> list[object]:
    return [pytest.param(text, id=what) for what, text in cases.items()]


@pytest.mark.parametrize("text", _cases(HOSTILE))
@pytest.mark.parametrize("escape", [c_comment, make_comment])
def test_an_escaped_text_is_one_line_of_printable_ascii_that_says_what_it_was(
    escape: Callable[[str], str], text: str
) -> None:
    shown = escape(text)
    assert re.fullmatch(r"[ -~]*", shown), shown
    # A backslash is never last, nor before blanks only: neither C nor Make joins a line on.
    assert not re.search(r"\\\s*$", shown), shown
    if escape is c_comment:
        assert "*/" not in shown and "??" not in shown, shown
        shown = shown.replace("*\\/", "*/").replace("?\\?", "??")
    assert shown.encode("ascii").decode("unicode_escape") == text


def test_printable_text_without_a_backslash_is_shown_as_it_is() -> None:
    assert c_comment("robots/robot4.yaml") == "robots/robot4.yaml"
    assert make_comment("a $(b) 'c' #d */") == "a $(b) 'c' #d */"


def _generate(folder: Path, robot_file: str, text: str = ROBOT4, *args: str) -> dict[str, str]:
    """``subsume firmware ROBOT_FILE -o fw [ARGS]`` run in ``folder``: the files it wrote."""
    (folder / robot_file).parent.mkdir(parents=True, exist_ok=True)
    (folder / robot_file).write_text(text)
    cwd = Path.cwd()
    os.chdir(folder)
    try:
        assert main(["firmware", robot_file, "-o", "fw", *args]) == 0
    finally:
        os.chdir(cwd)
    return {p.name: p.read_text() for p in (folder / "fw").iterdir() if p.is_file()}


def _make(folder: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["make", "-C", str(folder), *args], capture_output=True, text=True, timeout=600, check=False
    )


def _side_effects(folder: Path) -> list[Path]:
    return list(folder.rglob("PWNED"))


@pytest.mark.parametrize("name", _cases(PATHS))
def test_a_hostile_robot_file_name_changes_only_the_words_of_two_comments(
    tmp_path: Path, name: str
) -> None:
    plain = _generate(tmp_path / "plain", "robot.yaml")
    files = _generate(tmp_path / "hostile", name)
    assert files == {
        **plain,
        "robot_config.h": plain["robot_config.h"].replace("robot.yaml", c_comment(name), 1),
        "Makefile": plain["Makefile"].replace("robot.yaml", make_comment(name), 1),
    }
    if shutil.which("make") is not None:
        # Make reads the whole Makefile, then stops at the missing arduino-mk: a $(shell ...)
        # anywhere in it would have run by then.
        read = _make(tmp_path / "hostile" / "fw", f"ARDUINO_DIR={tmp_path / 'none'}")
        assert "arduino-mk is missing" in read.stderr, read.stderr
        assert _side_effects(tmp_path) == []


@pytest.mark.parametrize("name", _cases(HOSTILE))
def test_a_sketch_is_named_only_with_letters_digits_and_underscore_dot_dash(
    tmp_path: Path, name: str
) -> None:
    (tmp_path / "robot.yaml").write_text(ROBOT4)
    config = load_robot(tmp_path / "robot.yaml")
    with pytest.raises(FirmwareError, match=r"^'[ -~]*' cannot name a sketch: use a folder") as e:
        sketch_files(config, name=name)
    assert "\n" not in str(e.value)
    assert sorted(sketch_files(config, name="robot4_v2.1-b")) == [
        "Makefile",
        "robot4_v2.1-b.ino",
        "robot_config.h",
    ]


@pytest.mark.skipif(MISSING is not None, reason=f"{MISSING} (scripts/install-firmware-tools.sh)")
def test_make_runs_nothing_from_a_hostile_file_name_and_the_firmware_builds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Every hostile path in one name; make builds its default goal, the firmware.
    _generate(tmp_path, "".join(PATHS.values()), ROBOT4, "--build")
    assert "fw/build-uno/fw.elf: " in capsys.readouterr().out
    assert (tmp_path / "fw" / "build-uno" / "fw.hex").is_file()
    assert _side_effects(tmp_path) == []


#: Each name of the robot file: the text that holds it, that text with the name as @, the
#: name's field in a message.
NAMES = {
    "robot": ("robot: robot4", "robot: @", "robot"),
    "sensor": ("  light: {kind", "  @: {kind", "sensors."),
    "behaviour": ("name: random_walk", "name: @", "behaviours.3.name"),
    "sensor kind": ("{kind: light,", "{kind: @,", "sensors.light.kind"),
    "pin": ("pwm_pin: D5", "pwm_pin: @", "hardware.motor.left.pwm_pin"),
    "wired sensor": ("    light: {pins", "    @: {pins", "hardware.sensors."),
    "board": ("board: uno", "board: @", "hardware.board"),
}


@pytest.mark.parametrize("text", _cases(HOSTILE))
@pytest.mark.parametrize(
    ("old", "new", "field"), [pytest.param(*v, id=k) for k, v in NAMES.items()]
)
def test_a_hostile_name_in_the_robot_file_is_refused_on_its_line_by_check_and_firmware(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    old: str,
    new: str,
    field: str,
    text: str,
) -> None:
    robot = tmp_path / "robot.yaml"
    robot.write_text(ROBOT4.replace(old, new.replace("@", _yaml(text)), 1))
    line = next(i for i, t in enumerate(ROBOT4.splitlines(), 1) if old in t)
    assert main(["check", str(robot)]) == 2
    checked = capsys.readouterr().err
    assert main(["firmware", str(robot), "-o", str(tmp_path / "fw")]) == 2
    assert capsys.readouterr().err == checked
    assert not (tmp_path / "fw").exists()
    problems = checked.splitlines()
    assert all(p.startswith(f"{robot}:") for p in problems), checked
    assert any(p.startswith(f"{robot}:{line}:") and f": {field}" in p for p in problems), checked


@pytest.mark.parametrize("text", _cases(PATHS))
def test_a_hostile_description_or_arena_path_leaves_the_sketch_as_it_is(
    tmp_path: Path, text: str
) -> None:
    plain = _generate(tmp_path / "plain", "robot.yaml")
    arena = tmp_path / "arenas" / f"{text}.yaml"
    arena.parent.mkdir(parents=True)
    shutil.copy(REPO / "sims" / "arena.yaml", arena)
    described = ROBOT4.replace(ROBOT4.splitlines()[3], f"description: {_yaml(text)}", 1).replace(
        f"{REPO}/sims/arena.yaml", _yaml(str(arena)), 1
    )
    assert f"description: {_yaml(text)}" in described and _yaml(str(arena)) in described
    assert _generate(tmp_path / "hostile", "robot.yaml", described) == plain


class _PlugInConfig(SensorConfig):
    """A plug-in kind, never registered: its kind name and unit are whatever its code says."""

    board_input: ClassVar[str | None] = "analog"
    unit: str

    def elements(self) -> int:
        return 4

    def wire(self) -> WireFormat:
        return WireFormat("u16", 4, self.unit)


def _with_plug_in_light(tmp_path: Path, kind: str, unit: str) -> dict[str, str]:
    """robot4's sketch with its light sensor of a plug-in kind named ``kind``, in ``unit``."""
    (tmp_path / "robot.yaml").write_text(ROBOT4)
    config = load_robot(tmp_path / "robot.yaml")
    light = _PlugInConfig(kind=kind, unit=unit)
    return sketch_files(
        config.model_copy(update={"sensors": {**config.sensors, "light": light}}), name="fw"
    )


@pytest.mark.parametrize("text", _cases(HOSTILE))
def test_a_plug_in_kinds_name_and_unit_reach_the_header_as_comment_words(
    tmp_path: Path, text: str
) -> None:
    word = text[:32]  # the manifest carries at most 32 characters of each
    files = _with_plug_in_light(tmp_path, word, word)
    plain = _with_plug_in_light(tmp_path, "k" * len(word), "u" * len(word))
    row = "light: 4 x {}, u16 {}, on A0, A1, A2, A3"
    assert plain["robot_config.h"].count(row.format("k" * len(word), "u" * len(word))) == 1
    expected = plain["robot_config.h"].replace(
        row.format("k" * len(word), "u" * len(word)), c_comment(row.format(word, word))
    )
    # The manifest carries kind and unit too, as bytes in hex: only its bytes and hash differ.
    manifest = re.compile(r"^    (0x[0-9a-f]{2}, )*0x[0-9a-f]{2},$|manifest hash [0-9a-f]{8}")
    for got, want in zip(files["robot_config.h"].splitlines(), expected.splitlines(), strict=True):
        assert got == want or (manifest.search(got) and manifest.search(want)), got
    assert files["Makefile"] == plain["Makefile"] and files["fw.ino"] == plain["fw.ino"]


@pytest.mark.skipif(MISSING is not None, reason=f"{MISSING} (scripts/install-firmware-tools.sh)")
def test_a_header_with_a_hostile_plug_in_kind_and_unit_compiles(tmp_path: Path) -> None:
    files = _with_plug_in_light(tmp_path, "*/\n#error INJECTED ??/\\", "\\\n#include <no_such.h>\r")
    sketch = tmp_path / "fw"
    sketch.mkdir()
    for filename, text in files.items():
        (sketch / filename).write_text(text)
    built = _make(sketch, "build-uno/fw.ino.o")
    assert built.returncode == 0, built.stdout + built.stderr


def test_a_sensor_name_too_long_for_the_manifest_is_refused_on_its_line_by_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    long = "light_" + "x" * 27
    robot = tmp_path / "robot.yaml"
    robot.write_text(
        ROBOT4.replace("  light: {kind", f"  {long}: {{kind", 1)
        .replace("inputs: {light: light}", f"inputs: {{light: {long}}}")
        .replace("    light: {pins", f"    {long}: {{pins")
    )
    line = next(i for i, t in enumerate(ROBOT4.splitlines(), 1) if "  light: {kind" in t)
    refusal = (
        f"{robot}:{line}:3: sensors.{long}: 33 characters long; the board's manifest carries"
        " a sensor name of at most 32, so shorten it\n"
    )
    assert main(["check", str(robot)]) == 2
    assert capsys.readouterr().err == refusal
    assert main(["firmware", str(robot), "-o", str(tmp_path / "fw")]) == 2
    assert capsys.readouterr().err == refusal
