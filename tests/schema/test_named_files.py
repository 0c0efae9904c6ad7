"""Files a robot file names: `check` and `run` refuse a missing one on the line naming it."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import REPO

from subsume.cli import main

ROBOT4 = (REPO / "robots" / "robot4.yaml").read_text()
ARENA_LINE = "backend: {type: sim, arena: ../sims/arena.yaml}"


def robot_naming(tmp_path: Path, backend: str) -> tuple[Path, int, int]:
    """robot4 in ``tmp_path`` with ``backend`` for its last line: the file, that line, its
    first column after ``backend: {``."""
    assert ARENA_LINE in ROBOT4
    text = ROBOT4.replace(ARENA_LINE, backend)
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    line = text[: text.index(backend)].count("\n") + 1
    return path, line, backend.index(",") + 3


def test_check_refuses_a_missing_arena_on_the_line_that_names_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot, line, col = robot_naming(tmp_path, "backend: {type: sim, arena: x.yaml}")
    assert main(["check", str(robot)]) == 2
    out, err = capsys.readouterr()
    assert out == ""  # no "ok"
    assert err == (
        f"{robot}:{line}:{col}: backend.arena: no such file 'x.yaml' (looked for"
        f" {tmp_path / 'x.yaml'}); the path is relative to this file: is it spelt right?\n"
    )
    # run says the same, before it opens anything.
    assert main(["run", str(robot), "--duration", "1"]) == 2
    assert capsys.readouterr().err == err


def test_run_with_its_own_arena_does_not_look_for_the_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot, _, _ = robot_naming(tmp_path, "backend: {type: sim, arena: x.yaml}")
    arena = REPO / "sims" / "arena.yaml"
    assert main(["run", str(robot), "--duration", "1", "--arena", str(arena)]) == 0
    assert "1.0 s simulated" in capsys.readouterr().out


def test_check_refuses_a_named_firmware_that_is_not_there(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "arena.yaml").write_text((REPO / "sims" / "arena.yaml").read_text())
    robot, line, col = robot_naming(tmp_path, "backend: {type: firmware, elf: gone.elf}")
    assert main(["check", str(robot)]) == 2
    assert capsys.readouterr().err.startswith(
        f"{robot}:{line}:{col}: backend.elf: no such file 'gone.elf'"
    )


def test_check_reports_the_problems_of_the_arena_it_names_in_the_arena(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = tmp_path / "bad_arena.yaml"
    arena.write_text("name: bad\nsize_m: [2.0, -1.0]\nlamps: []\n")
    robot, _, _ = robot_naming(tmp_path, "backend: {type: sim, arena: bad_arena.yaml}")
    assert main(["check", str(robot)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{arena}:2:")
    assert "size_m" in err
