"""The firmware a run names none for is built on first use, and again when its sketch changes."""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import pytest
from conftest import REPO

from subsume.backends.firmware import build
from subsume.backends.firmware.build import ensure_built, stale_reason
from subsume.errors import BackendError


def _sketch(tmp_path: Path) -> tuple[Path, Path]:
    """A copy of robot4's sketch folder, unbuilt, and the elf its Makefile builds."""
    sketch = tmp_path / "robot4"
    sketch.mkdir()
    for name in ("Makefile", "robot4.ino", "robot_config.h"):
        shutil.copy2(REPO / "firmware" / "robot4" / name, sketch / name)
    return sketch, sketch / "build-uno" / "robot4.elf"


def test_a_missing_firmware_is_built_with_a_note_and_rebuilt_when_older_than_its_sketch(
    tmp_path: Path,
) -> None:
    if shutil.which("avr-gcc") is None or not build.ARDUINO_MK.is_file():
        pytest.skip(f"AVR toolchain not installed ({build.INSTALL_SCRIPT})")
    sketch, elf = _sketch(tmp_path)
    note = io.StringIO()
    assert ensure_built(sketch, elf, note=note) == elf
    assert elf.is_file()
    assert note.getvalue() == f"subsume: building robot4.elf (missing) with make -C {sketch}\n"
    # Up to date: nothing built, nothing said.
    note = io.StringIO()
    ensure_built(sketch, elf, note=note)
    assert note.getvalue() == ""
    # A header edited after the build makes the build stale (dates set, not waited for).
    for source in sketch.iterdir():
        os.utime(source, (1000, 1000))
    for built in (sketch / "build-uno").rglob("*"):
        os.utime(built, (2000, 2000))
    assert stale_reason(sketch, elf) is None
    os.utime(sketch / "robot_config.h", (3000, 3000))
    assert stale_reason(sketch, elf) == "older than robot_config.h"
    note = io.StringIO()
    ensure_built(sketch, elf, note=note)
    assert "(older than robot_config.h)" in note.getvalue()
    assert stale_reason(sketch, elf) is None


def test_without_avr_gcc_the_error_is_one_line_naming_the_install_script(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sketch, elf = _sketch(tmp_path)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(BackendError) as info:
        ensure_built(sketch, elf, note=io.StringIO())
    message = str(info.value)
    assert "\n" not in message
    assert "robot4.elf is missing and cannot be built here" in message
    assert message.endswith("run scripts/install-firmware-tools.sh")
    assert not elf.exists()


def test_a_robot_without_a_sketch_folder_is_left_to_the_missing_file_error(tmp_path: Path) -> None:
    elf = tmp_path / "nowhere" / "build-uno" / "x.elf"
    assert ensure_built(tmp_path / "nowhere", elf, note=io.StringIO()) == elf


def test_a_run_that_names_no_firmware_builds_the_robots_own_first(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from subsume.backends.base import RunContext
    from subsume.backends.firmware.backend import default_elf
    from subsume.backends.firmware.config import FirmwareBackendConfig
    from subsume.core.files import load_robot

    asked: list[tuple[Path, Path]] = []
    monkeypatch.setattr(build, "ensure_built", lambda s, e: asked.append((s, e)) or e)
    robot = load_robot(REPO / "robots" / "robot4.yaml")
    elf = FirmwareBackendConfig().elf_path(robot, RunContext())
    assert asked == [(REPO / "firmware" / "robot4", default_elf(robot))] and elf == asked[0][1]
    # A firmware named on the command line is run as it is.
    assert FirmwareBackendConfig().elf_path(robot, RunContext(options={"elf": "x.elf"})) == Path(
        "x.elf"
    )
    assert len(asked) == 1
