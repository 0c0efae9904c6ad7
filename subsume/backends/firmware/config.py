"""The firmware backend's robot-file model: ``backend: {type: firmware, elf: ..., arena: ...}``.

The robot's own compiled firmware runs on an emulated microcontroller (simavr) inside the
simulated arena, and the host drives it over serial protocol v2 as it would a real board. See
``docs/hardware.md`` (firmware in the loop).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field

from subsume.backends.base import Backend, BackendConfig, RunContext
from subsume.backends.firmware.settings import BoardSettings

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = ["FirmwareBackendConfig"]


class FirmwareBackendConfig(BoardSettings, BackendConfig):
    """Run the robot's compiled firmware on an emulated board in the simulated arena."""

    type: Literal["firmware"] = "firmware"
    elf: str | None = Field(
        None,
        description=(
            "the compiled firmware, relative to the robot file; null: the one"
            " `make -C firmware` builds for this robot"
        ),
    )
    arena: str | None = Field(None, description="arena file, relative to the robot file")

    virtual_time: ClassVar[bool] = True
    # A missing default firmware (elf: null) is built on first use; a named one must exist.
    FILE_FIELDS: ClassVar[tuple[str, ...]] = ("arena", "elf")

    def signals(self) -> tuple[str, ...]:
        return ("link",)

    def elf_path(self, robot: RobotConfig, context: RunContext) -> Path:
        """The firmware for a run: ``--elf``, else the file's own (relative to it), else what
        ``make -C firmware`` builds for the robot (built first when missing or stale)."""
        from subsume.backends.firmware.backend import default_elf
        from subsume.backends.firmware.build import ensure_built

        given = context.option("elf")
        if given is not None:
            return Path(given)
        if self.elf:
            ref = Path(self.elf)
            if ref.is_absolute() or context.robot_file is None:
                return ref
            return context.robot_file.parent / ref
        elf = default_elf(robot)
        return ensure_built(elf.parents[1], elf)  # firmware/ROBOT/build-BOARD/ROBOT.elf

    def create(self, robot: RobotConfig, context: RunContext) -> Backend:
        from subsume.backends.firmware.backend import FirmwareBackend
        from subsume.backends.sim.config import SimBackendConfig, sim_settings
        from subsume.backends.sim.world import World
        from subsume.core.files import validate_arena
        from subsume.errors import ConfigError
        from subsume.schema.loader import read_document

        # The arena is found as the sim backend finds it: --arena, this section's, the file's
        # simulator arena (a robot file that names the sim backend), the default.
        arena = self.arena if self.arena is not None else sim_settings(robot).arena
        arena_path = SimBackendConfig(arena=arena).arena_path(context)
        arena_doc = read_document(arena_path)
        arena_model = validate_arena(arena_doc)
        try:
            World(
                arena_model,
                robot.body,
                robot.sensors,
                seed=context.seed,
                physics_dt_s=self.physics_dt_s,
            )
        except ValueError as exc:
            raise ConfigError([arena_doc.problem(("start",), str(exc))]) from None
        backend = FirmwareBackend(
            robot, arena_model, self.elf_path(robot, context), settings=self, seed=context.seed
        )
        backend.arena_file = str(arena_path)
        return backend
