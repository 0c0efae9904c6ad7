"""Strict priority arbitration: the highest-priority behaviour with a proposal wins."""

from __future__ import annotations

from collections.abc import Iterable

from subsume.behaviour import Behaviour

__all__ = ["PriorityArbiter"]


class PriorityArbiter:
    """Evaluates the behaviours from high to low and returns the first one proposing.

    Priorities must be unique (the configuration enforces it), so the outcome never depends
    on declaration order.
    """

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

    def winner(self) -> Behaviour | None:
        """The highest-priority behaviour that currently has a proposal, or None."""
        for b in self._ordered:
            if b.proposal is not None:
                return b
        return None

    def remove(self, behaviour: Behaviour) -> None:
        """Take a failed or finished behaviour out of arbitration."""
        if behaviour in self._ordered:
            self._ordered.remove(behaviour)
