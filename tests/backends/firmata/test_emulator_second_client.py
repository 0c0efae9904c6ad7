"""The StandardFirmata emulator read by a second, independent client, pymata-express
(asyncio; its own parser, written against StandardFirmata): it is not tuned to our client.

Real time over a pty: outcomes are awaited with generous deadlines, never timed.
"""

from __future__ import annotations

import asyncio
import contextlib
import io

import pytest
from conftest import REPO, until

from subsume.backends.firmata.emulator import FirmataEmulator
from subsume.core.files import load_arena, load_robot

pymata_express = pytest.importorskip("pymata_express.pymata_express")


def _pins(report: list[int]) -> list[dict[int, int]]:
    """A capability report's pins, read as the protocol document lays it out."""
    pins: list[dict[int, int]] = []
    modes: dict[int, int] = {}
    i = 0
    while i < len(report):
        if report[i] == 0x7F:
            pins.append(modes)
            modes = {}
            i += 1
        else:
            modes[report[i]] = report[i + 1]
            i += 2
    return pins


def test_pymata_express_reads_the_capabilities_and_an_analog_pin() -> None:
    robot = load_robot(REPO / "robots" / "robot4.yaml")
    arena = load_arena(REPO / "sims" / "arena.yaml")
    found: dict[str, object] = {}

    async def talk(port: str, emu: FirmataEmulator) -> None:
        board = pymata_express.PymataExpress(
            com_port=port,
            baud_rate=57600,  # at 115200 it asks for FirmataExpress's own ARE_YOU_THERE
            arduino_wait=0,  # the emulator does not reset when its port opens
            autostart=False,
            shutdown_on_exception=False,
            close_loop_on_shutdown=False,
        )
        with contextlib.redirect_stdout(io.StringIO()):  # it prints its progress
            await board.start_aio()
        found["firmware"] = await board.get_firmware_version()
        found["capabilities"] = await board.get_capability_report()
        found["analog_map"] = await board.get_analog_map()
        await board.set_pin_mode_analog_input(0)  # A0: robot4's rightmost light sensor
        await until(lambda: board.analog_pins[0].current_value > 0, what="an A0 report")
        found["a0"] = (await board.analog_read(0))[0]
        found["a0_sent"] = list(emu.analog_sent[0])
        # The library's own way out: its reader stops before the port closes (closed under it,
        # the reader would spin for ever).
        await board.shutdown()

    with FirmataEmulator(robot, arena) as emu:
        asyncio.run(talk(emu.port, emu))

    assert found["firmware"] == "2.5 StandardFirmata.ino"
    pins = _pins(list(found["capabilities"]))  # type: ignore[call-overload]
    assert len(pins) == 20
    assert pins[0] == {} and pins[1] == {}  # the serial link's RX and TX
    assert pins[5][0x03] == 8 and 0x03 not in pins[4]  # PWM, 8 bits, on D5 and not on D4
    assert pins[14][0x02] == 10  # A0: a 10-bit analog input
    assert found["analog_map"] == [127] * 14 + [0, 1, 2, 3, 4, 5]
    assert found["a0"] in found["a0_sent"]  # type: ignore[operator]
