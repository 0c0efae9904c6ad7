"""The serial backend passes the backend conformance suite, against the emulated firmware.

One emulator serves the whole module: the suite opens one backend after another on the same
port, so each check also exercises a fresh handshake with a board that is already configured.
The checks run in real time, so ``seconds`` is kept short.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from conftest import REPO

from subsume.backends.base import Backend
from subsume.backends.conformance import CHECKS, run_check
from subsume.config.files import load_arena, load_robot

pytest.importorskip("serial_asyncio_fast")

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")


@pytest.fixture(scope="module")
def port() -> Iterator[str]:
    from subsume.backends.serial.emulator import Emulator

    with Emulator(ROBOT4, load_arena(REPO / "sims" / "arena.yaml"), seed=3) as emu:
        yield emu.port
        assert emu.error is None, f"the emulator thread failed: {emu.error!r}"


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_serial_backend_conforms(port: str, check: str) -> None:
    from subsume.backends.serial.backend import SerialBackend

    def make() -> Backend:
        return SerialBackend.from_config(ROBOT4, port=port, baud=None)

    run_check(check, make, ROBOT4, seconds=1.0)
