"""The robot file's ``backend:`` section: the base model every backend's settings extend,
and what a backend is given besides the robot file to be built for one run."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from subsume.schema.base import StrictModel

if TYPE_CHECKING:
    from subsume.core.backend import Backend
    from subsume.schema.robot import RobotConfig

__all__ = ["BackendConfig", "PinRow", "RunContext"]


@dataclass(frozen=True)
class RunContext:
    """What a backend may need besides the robot file to be built for one run.

    ``options`` holds the command line's backend options by name (``arena``, ``port``,
    ``baud``), None where not given; a backend reads the ones it knows.
    """

    seed: int = 0
    robot_file: Path | None = None
    options: Mapping[str, Any] = field(default_factory=dict)

    def option(self, name: str) -> Any:
        return self.options.get(name)


@dataclass(frozen=True)
class PinRow:
    """One line of ``subsume check ROBOT --pins``: a pin the robot file asks for, what for,
    and what the board offers on it."""

    pin: str  #: as the board names it ("GPIO17", "D5", "A0")
    wanted: str  #: what the robot file uses it for ("left motor forward, PWM")
    offered: str  #: the pin's modes on the board ("digital in/out, PWM"), or "absent"
    ok: bool  #: the board can do what is wanted


class BackendConfig(StrictModel):
    """Base of every backend's robot-file model (``backend: {type: ..., ...}``)."""

    type: str

    #: True when the backend advances a world of its own as virtual time moves.
    virtual_time: ClassVar[bool] = False
    #: Fields that name a file, relative to the robot file: ``check`` and ``run`` refuse a
    #: file that is not there on the line that names it (``subsume.core.files``).
    FILE_FIELDS: ClassVar[tuple[str, ...]] = ()

    def signals(self) -> tuple[str, ...]:
        """Signals this backend adds to the bus (the serial link's state); bindable."""
        return ()

    def create(self, robot: RobotConfig, context: RunContext) -> Backend:
        """The backend for one run of ``robot``.

        Raises :class:`~subsume.errors.SubsumeError` subclasses for the user's mistakes (a
        missing port, an arena that does not fit the robot).
        """
        raise NotImplementedError(f"backend '{self.type}' cannot be created")

    def problems(self, robot: RobotConfig) -> list[tuple[tuple[str | int, ...], str]]:
        """What in these settings does not fit ``robot`` (a sensor it lacks, say), each with
        its field path from the robot file's top; ``check`` reports them on their lines."""
        return []

    def pin_report(self, robot: RobotConfig, context: RunContext) -> list[PinRow]:
        """The pins ``robot`` asks of this backend's board, against what the board offers
        (``check --pins``); a backend without pins of its own says so."""
        from subsume.errors import UsageError

        raise UsageError(f"backend '{self.type}' has no pins to show (check --pins)")
