"""The simulator's robot-file model: ``backend: {type: sim, arena: ..., physics_dt_s: ...}``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field

from subsume.backends.base import Backend, BackendConfig, RunContext

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = ["DEFAULT_ARENA", "SimBackendConfig"]

#: The arena of a robot file that names none: the seed's arena, shipped with subsume's files.
DEFAULT_ARENA = Path("sims/arena.yaml")


class SimBackendConfig(BackendConfig):
    """Run against the pymunk simulator."""

    type: Literal["sim"] = "sim"
    arena: str | None = Field(None, description="arena file, relative to the robot file")
    physics_dt_s: float = Field(0.01, ge=0.0001, le=0.05, description="physics step, seconds")

    virtual_time: ClassVar[bool] = True
    FILE_FIELDS: ClassVar[tuple[str, ...]] = ("arena",)

    def arena_path(self, context: RunContext) -> Path:
        """The arena file for a run: ``--arena``, else the file's own (relative to it)."""
        given = context.option("arena")
        if given is not None:
            return Path(given)
        if self.arena:
            ref = Path(self.arena)
            if ref.is_absolute() or context.robot_file is None:
                return ref
            return context.robot_file.parent / ref
        return DEFAULT_ARENA

    def create(self, robot: RobotConfig, context: RunContext) -> Backend:
        from subsume.backends.sim.backend import SimBackend
        from subsume.core.files import validate_arena
        from subsume.errors import ConfigError
        from subsume.schema.loader import read_document

        arena_path = self.arena_path(context)
        arena_doc = read_document(arena_path)
        arena = validate_arena(arena_doc)
        backend = SimBackend(robot, arena, seed=context.seed, physics_dt_s=self.physics_dt_s)
        backend.arena_file = str(arena_path)
        try:
            backend.check()
        except ValueError as exc:
            # The arena and this robot do not fit together (say, the start overlaps a bucket
            # for this body's radius): point at the arena's start.
            raise ConfigError([arena_doc.problem(("start",), str(exc))]) from None
        return backend


def sim_settings(robot: RobotConfig) -> SimBackendConfig:
    """The robot file's simulator settings, or the defaults when its backend is another."""
    backend = robot.backend
    return backend if isinstance(backend, SimBackendConfig) else SimBackendConfig()
