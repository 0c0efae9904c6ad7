"""Motor control: turns the arbitration winner into (left, right) powers.

Named moves map to powers per robot; duty rules gate the motors while a given behaviour
wins (robot4 switches them off on every third iteration while goal seeking dominates).
Motor control publishes its own output as the ``motor`` signal, so a behaviour can bind to
"are the powered wheels driving", as the seed's slip recovery reads its global variable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

from subsume.core.behaviour import Command
from subsume.schema.robot import MotorConfig

__all__ = ["Drive", "MotorControl", "MotorState"]

STOP = (0.0, 0.0)
#: A NamedTuple's generated ``__new__`` is a Python function; motor control builds its state
#: with the tuple constructor itself (a tenth of a control iteration's own cost).
_new = tuple.__new__


class Drive(Protocol):
    """What arbitration hands motor control: who drives, with which command and powers.

    A behaviour is one (strict priority); a wired arbiter hands the command on a layer's
    output wire, which may be a suppressor's.
    """

    @property
    def name(self) -> str: ...

    @property
    def proposal(self) -> Command | None: ...

    #: The command's (left, right) powers (read directly: a property costs a call).
    @property
    def _powers(self) -> tuple[float, float]: ...


class MotorState(NamedTuple):
    """What motor control sent in one iteration (the value of the ``motor`` signal)."""

    #: Control iteration number, from 1.
    iteration: int
    left: float
    right: float
    #: The move name, ``"powers"`` for a raw (left, right) proposal, ``"stop"`` for none.
    move: str
    #: The behaviour in control, or None when nobody proposed.
    winner: str | None
    #: True when a duty rule switched the motors off this iteration.
    gated: bool
    #: True when the powered wheels are being driven forward (a duty-gated iteration of a
    #: forward move still counts: the wheels are driving, only pulsed).
    driving: bool
    #: Since when the wheels have been driving forward without a break (``inf`` if not).
    driving_since: float = math.inf


class MotorControl:
    """Maps the winner's proposal to powers, applying duty rules."""

    def __init__(
        self,
        config: MotorConfig,
        on_bad_powers: Callable[[Drive, tuple[float, float]], None] | None = None,
    ) -> None:
        #: Called with a winner whose powers are not finite numbers in [-1, 1] (a behaviour
        #: that set them without :meth:`~subsume.core.behaviour.Behaviour.propose`); the motors
        #: get a stop instead.
        self.on_bad_powers = on_bad_powers
        self.moves: dict[str, tuple[float, float]] = {"stop": STOP, **config.moves}
        self._off_every = {rule.behaviour: rule.off_every for rule in config.duty}
        self._owner: Drive | None = None
        self._streak = 0
        self._driving_since = math.inf
        self.iteration = 0
        # The owner's name and duty rule, and the last proposal checked with what it gave
        # (most iterations repeat the last one: then nothing is looked up or checked again).
        self._name = ""
        self._duty: int | None = None
        self._checked: tuple[float, float] | None = None
        self._checked_proposal: object = None
        self._move = "stop"
        self._driving = False

    def command(self, winner: Drive | None, now: float = 0.0) -> MotorState:
        """The motor output of one control iteration at time ``now`` for ``winner``."""
        self.iteration = k = self.iteration + 1
        if winner is None:
            self._owner, self._streak = None, 0
            self._driving_since = math.inf
            return _new(MotorState, (k, 0.0, 0.0, "stop", None, False, False, math.inf))
        if winner is self._owner:
            self._streak = streak = self._streak + 1
        else:
            self._owner, self._streak, streak = winner, 1, 1
            self._name = winner.name
            self._duty = self._off_every.get(self._name)
        powers = winner._powers  # the property costs a call
        proposal = winner.proposal
        if powers is not self._checked or proposal is not self._checked_proposal:
            # A new proposal (most iterations keep the last one: then nothing is redone).
            left, right = powers
            if not (-1.0 <= left <= 1.0 and -1.0 <= right <= 1.0):  # NaN fails both too
                self._checked = None
                if self.on_bad_powers is not None:
                    self.on_bad_powers(winner, (left, right))
                self._owner, self._streak = None, 0
                self._driving_since = math.inf
                return MotorState(k, 0.0, 0.0, "stop", None, False, False)
            self._checked, self._checked_proposal = powers, proposal
            self._move = proposal if isinstance(proposal, str) else "powers"
            self._driving = left > 0.0 and right > 0.0
        driving = self._driving
        if not driving:
            self._driving_since = since = math.inf
        else:
            since = self._driving_since
            if since == math.inf:
                self._driving_since = since = now
        n = self._duty
        if n is not None and streak % n == 0:
            return _new(MotorState, (k, 0.0, 0.0, self._move, self._name, True, driving, since))
        left, right = powers
        return _new(MotorState, (k, left, right, self._move, self._name, False, driving, since))
