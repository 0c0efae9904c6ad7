"""The arena file's ``mission:`` section: the base model every mission's settings extend,
and what a mission's rule may use of a simulated world."""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

from subsume.schema.base import StrictModel

if TYPE_CHECKING:
    from subsume.core.mission import Mission
    from subsume.schema.arena import ArenaConfig
    from subsume.schema.robot import RobotConfig

__all__ = ["MissionConfig", "SimulatedWorld", "WorldRule", "WorldState"]

#: What a simulated world calls after every physics step, with the robot's centre ``(x, y)``.
WorldRule = Callable[[float, float], None]


class WorldState(Protocol):
    """The body's state as a world rule sees it: where it is, and which lamp is lit."""

    x_m: float
    y_m: float
    lit_lamp: int | None


class SimulatedWorld(Protocol):
    """What a mission's world rule may use of a simulated world
    (:class:`subsume.backends.sim.world.World`)."""

    @property
    def state(self) -> WorldState: ...
    @property
    def lamp_positions_m(self) -> Sequence[tuple[float, float]]:
        """Each lamp's centre as placed for this seed."""
        ...

    def rng(self, name: str) -> Any:
        """A seeded ``numpy.random.Generator`` for ``name``."""
        ...

    def record(self, kind: Any, data: dict[str, Any]) -> None:
        """Record an event of the world's at the current simulated time."""
        ...


class MissionConfig(StrictModel):
    """Base of every mission's arena-file model (``mission: {type: ..., ...}``)."""

    type: str

    @abc.abstractmethod
    def create(self, arena: ArenaConfig, robot: RobotConfig) -> Mission:
        """The mission object for one run of ``robot`` in ``arena``."""

    def world_rule(self, arena: ArenaConfig, world: SimulatedWorld) -> WorldRule | None:
        """What a simulated ``world`` of ``arena`` does after every physics step for this
        mission, once its contacts are resolved; None (the default): nothing.

        Asked once per world, as it is built (every world of the arena asks, with or without
        a run around it: the serial emulator's and the firmware backend's too). Called at the
        physics rate, so it must be cheap; what it records is drained with the contacts.
        """
        return None
