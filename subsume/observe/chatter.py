"""Chatter: the winner switching back and forth, found in a run's stretches of control.

Shared by ``subsume explain`` (a note in the summary) and ``subsume check --trace`` (a
warning located in the robot file, :func:`subsume.observe.lint.lint_trace`).

>>> from subsume.observe.trace_data import Stretch
>>> runs = [Stretch("a" if i % 2 else "b", i, i + 1, i * 0.1, i * 0.1 + 0.1) for i in range(8)]
>>> find_chatter(_Runs(runs))
Chatter(switches=7, at_s=0.1, pair=('a', 'b'))
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from subsume.observe.trace_data import Stretch

__all__ = ["CHATTER_SWITCHES_PER_S", "Chatter", "chatter_note", "find_chatter"]

#: More winner switches than this within one second of a run is chatter.
CHATTER_SWITCHES_PER_S = 4
#: The key of "nobody proposed" (as :data:`subsume.observe.trace_data.NONE`).
NONE = "none"


class HasStretches(Protocol):
    """What chatter is found in: a loaded trace, or a run's statistics."""

    def stretches(self) -> Sequence[Stretch]: ...


class _Runs:
    """Stretches as given (for the example above)."""

    def __init__(self, runs: Sequence[Stretch]) -> None:
        self._runs = runs

    def stretches(self) -> Sequence[Stretch]:
        return self._runs


@dataclass(frozen=True)
class Chatter:
    """The second of a run in which the winner switched most often."""

    #: Winner switches within that second.
    switches: int
    #: When the second begins (the time of its first switch).
    at_s: float
    #: The two layers that traded control most often in it (``none``: nobody).
    pair: tuple[str, str]


def find_chatter(data: HasStretches, window_s: float = 1.0) -> Chatter | None:
    """The ``window_s`` of the run with the most winner switches, or None without any."""
    stretches = data.stretches()
    switches = [
        (b.t_start, (a.winner or NONE, b.winner or NONE)) for a, b in itertools.pairwise(stretches)
    ]
    best: tuple[int, int] | None = None  # (count, index of the window's first switch)
    lo = 0
    for hi, (t, _) in enumerate(switches):
        while t - switches[lo][0] >= window_s - 1e-9:
            lo += 1
        if best is None or hi - lo + 1 > best[0]:
            best = (hi - lo + 1, lo)
    if best is None:
        return None
    count, first = best
    pairs = Counter(tuple(sorted(pair)) for _, pair in switches[first : first + count]).most_common(
        1
    )
    a, b = pairs[0][0]
    return Chatter(count, switches[first][0], (a, b))


def chatter_note(chatter: Chatter | None) -> str | None:
    """A sentence about chatter above the linter's threshold, or None."""
    if chatter is None or chatter.switches <= CHATTER_SWITCHES_PER_S:
        return None
    a, b = chatter.pair
    return (
        f"chatter: the winner switched {chatter.switches} times in one second from"
        f" {chatter.at_s:.2f} s, mostly between '{a}' and '{b}'; a min_hold_s on one of them"
        " keeps it in control (see docs/arbitration.md)"
    )
