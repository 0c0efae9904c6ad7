"""Reconnecting after an unplug: exponential backoff between attempts, until one succeeds.

>>> backoff = Backoff(0.1, 0.5)
>>> [round(next(backoff), 2) for _ in range(5)]
[0.1, 0.2, 0.4, 0.5, 0.5]
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Iterator

__all__ = ["Backoff", "retry"]


class Backoff(Iterator[float]):
    """Waits that start at ``first`` seconds and double up to ``longest``."""

    __slots__ = ("_delay", "longest")

    def __init__(self, first: float, longest: float) -> None:
        self._delay = max(first, 0.0)
        self.longest = max(longest, first)

    def __next__(self) -> float:
        delay = self._delay
        self._delay = min(max(delay * 2.0, 0.01), self.longest)
        return delay


async def retry(
    attempt: Callable[[], Awaitable[bool]],
    backoff: Iterator[float],
    *,
    wanted: Callable[[], bool],
) -> bool:
    """Wait, then ``attempt()``, until it returns True (then True) or ``wanted()`` turns
    False (then False); each wait is the backoff's next."""
    while wanted():
        await asyncio.sleep(next(backoff))
        if await attempt():
            return True
    return False
