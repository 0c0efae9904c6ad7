"""Arbitration: who drives the motors this control iteration.

Every arbiter has one shape, :class:`Arbiter`: :meth:`~Arbiter.pick` at time ``now`` hands
motor control a :class:`~subsume.core.motor.Drive` (a name, a command and its powers) or None.
:class:`PriorityArbiter` is strict priority, the highest-priority behaviour with a proposal
wins; :class:`~subsume.core.wires.WiredArbiter` adds Brooks' suppressor and inhibitor wires and
commitment.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, Protocol

from subsume.core.behaviour import Behaviour
from subsume.core.motor import Drive

if TYPE_CHECKING:
    from subsume.core.wires import WireTimer

__all__ = ["Arbiter", "PriorityArbiter"]


class Arbiter(Protocol):
    """What the control loop asks of arbitration."""

    #: True when :attr:`note` says how each pick was made (the trace's ``arb`` field).
    notes: bool
    #: What the latest pick did, for the trace (None: nothing to say).
    note: dict[str, Any] | None

    @property
    def layers(self) -> tuple[Behaviour, ...]:
        """The behaviours still in arbitration, highest priority first."""
        ...

    def pick(self, now: float) -> Drive | None:
        """What drives the motors at ``now``, or None when nobody wants control."""
        ...

    def source_of(self, drive: Drive) -> Behaviour:
        """The behaviour whose command ``drive`` carries."""
        ...

    def remove(self, behaviour: Behaviour) -> None:
        """Take a failed or finished behaviour out of arbitration."""
        ...

    def changed(self, behaviour: Behaviour, now: float) -> None:
        """``behaviour``'s proposal changed at ``now``."""
        ...

    def next_deadline(self, now: float) -> float:
        """The next instant after ``now`` when the pick changes by itself (``inf``: never)."""
        ...

    def wire_timers(self, now: float) -> tuple[WireTimer, ...]:
        """Each wire at ``now``: acting or not, and its hold's time left (none: no wires)."""
        ...


class PriorityArbiter:
    """Evaluates the behaviours from high to low and returns the first one proposing.

    Priorities must be unique (the configuration enforces it), so the outcome never depends
    on declaration order.
    """

    notes = False
    note: dict[str, Any] | None = None

    def __init__(self, behaviours: Iterable[Behaviour]) -> None:
        ordered = sorted(behaviours, key=lambda b: b.priority, reverse=True)
        prios = [b.priority for b in ordered]
        if len(set(prios)) != len(prios):
            raise ValueError("behaviour priorities must be unique")
        self._ordered = ordered

    @property
    def layers(self) -> tuple[Behaviour, ...]:
        """The behaviours still in arbitration, highest priority first."""
        return tuple(self._ordered)

    def pick(self, now: float) -> Behaviour | None:
        """The highest-priority behaviour that currently has a proposal, or None."""
        for b in self._ordered:
            if b.proposal is not None:
                return b
        return None

    def source_of(self, drive: Drive) -> Behaviour:
        """The behaviour itself: a strict-priority winner drives with its own command."""
        assert isinstance(drive, Behaviour)
        return drive

    def remove(self, behaviour: Behaviour) -> None:
        """Take a failed or finished behaviour out of arbitration."""
        if behaviour in self._ordered:
            self._ordered.remove(behaviour)

    def changed(self, behaviour: Behaviour, now: float) -> None:
        """Nothing to keep: the next pick reads the standing proposals."""

    def next_deadline(self, now: float) -> float:
        """Never: a strict-priority pick changes only when a proposal does."""
        return math.inf

    def wire_timers(self, now: float) -> tuple[WireTimer, ...]:
        """None: strict priority has no wires."""
        return ()
