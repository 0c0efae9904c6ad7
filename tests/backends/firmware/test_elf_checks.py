"""A file given as the firmware is checked before simavr loads it (simavr trusts it: another
machine's program crashed the host process, a cut-off one printed the simulator's errors)."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pytest
from conftest import REPO

from subsume.backends.firmware.avr import EM_AVR, elf_problem
from subsume.cli import main

ROBOT4 = REPO / "robots" / "robot4.yaml"


def elf_header(*, machine: int = EM_AVR, elf_class: int = 1, phnum: int = 0) -> bytes:
    """A 52-byte ELF header (little-endian), program headers right after it."""
    ident = b"\x7fELF" + bytes([elf_class, 1, 1]) + bytes(9)
    return ident + struct.pack(
        "<HHIIIIIHHHHHH", 2, machine, 1, 0, 52, 0, 0, 52, 32, phnum, 40, 0, 0
    )


def segment(offset: int, filesz: int) -> bytes:
    return struct.pack("<IIIIIIII", 1, offset, 0, 0, filesz, filesz, 5, 2)


def test_an_avr_elf_whose_tables_lie_within_it_passes() -> None:
    image = elf_header(phnum=1) + segment(84, 4) + b"\x00" * 4
    assert elf_problem(image) is None


@pytest.mark.parametrize(
    ("image", "problem"),
    [
        (b"#!/bin/sh\necho hi\n" * 4, "not an ELF file"),
        (elf_header()[:40], "not an ELF file"),
        (elf_header(machine=62), "a program for another processor (ELF machine 62)"),
        (elf_header(elf_class=2), "not a 32-bit little-endian ELF file"),
        (elf_header(phnum=1), "cut off: its header points past the end of the file"),
        (elf_header(phnum=1) + segment(84, 400), "cut off: a segment of the program"),
    ],
)
def test_a_file_that_is_not_whole_avr_firmware_is_named_for_what_it_is(
    image: bytes, problem: str
) -> None:
    found = elf_problem(image)
    assert found is not None and found.startswith(problem)


@pytest.mark.skipif(shutil.which("ls") is None, reason="no ls to stand in for a host program")
def test_a_host_program_as_firmware_is_refused_before_the_simulator_loads_it(
    capsys: pytest.CaptureFixture[str],
) -> None:
    ls = Path(shutil.which("ls") or "")
    argv = ["run", str(ROBOT4), "--backend", "firmware", "--elf", str(ls), "--duration", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "is a program for another processor" in err and "not AVR firmware" in err


def test_a_folder_as_firmware_is_called_a_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", str(ROBOT4), "--backend", "firmware", "--elf", str(tmp_path), "--duration", "1"]
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        f"subsume: firmware {tmp_path} is a folder: name the .elf file inside it\n"
    )


def test_a_cut_off_firmware_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cut = tmp_path / "cut.elf"
    cut.write_bytes(elf_header(phnum=2) + segment(116, 8))
    argv = ["run", str(ROBOT4), "--backend", "firmware", "--elf", str(cut), "--duration", "1"]
    assert main(argv) == 2
    assert "is cut off" in capsys.readouterr().err
