"""Signals: the named, timestamped values that flow from backends to behaviours.

Every sensor and actuator value is a :class:`Signal` holding the latest value and the
time it was published. Readers can look at it (``signal.value``) or wait for the next one
(``await signal.next()``); a signal that has not been updated for ``stale_after_s`` is
*stale*, and readers can see that (``signal.is_stale()``).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Iterator, Mapping
from typing import Any, Generic, TypeVar

T = TypeVar("T")
_Future = asyncio.Future

__all__ = ["Signal", "SignalBus"]


class Signal(Generic[T]):
    """The latest value of one named quantity, its timestamp, and a way to await the next."""

    __slots__ = (
        "_clock",
        "_next",
        "name",
        "period_s",
        "stale_after_s",
        "stamp",
        "updates",
        "value",
    )

    def __init__(
        self,
        name: str,
        initial: T,
        *,
        period_s: float = math.inf,
        stale_after_periods: float = 3.0,
        clock: asyncio.AbstractEventLoop | None = None,
    ) -> None:
        self.name = name
        self.value: T = initial
        #: Time of the last publish, in the loop's clock; ``-inf`` before the first.
        self.stamp = -math.inf
        self.period_s = period_s
        self.stale_after_s = period_s * stale_after_periods
        #: How many values have been published so far.
        self.updates = 0
        self._next: asyncio.Future[T] | None = None
        self._clock = clock

    def publish(self, value: T, stamp: float) -> None:
        """Set a new value observed at ``stamp``, waking everyone awaiting :meth:`next`."""
        self.value = value
        self.stamp = stamp
        self.updates += 1
        waiter = self._next
        if waiter is not None:
            self._next = None
            # Asking done() first would cost a method call on every reading awaited (and
            # contextlib.suppress a context manager); only a future cancelled with its waiter
            # (a timeout) refuses the result.
            try:  # noqa: SIM105
                waiter.set_result(value)
            except asyncio.InvalidStateError:
                pass

    def next(self) -> asyncio.Future[T]:
        """A future for the next published value (shared by every waiter)."""
        waiter = self._next
        if waiter is None or waiter.done():
            # asyncio.Future itself, not loop.create_future(): one Python call less per
            # reading awaited, and the loops subsume runs on make exactly this future.
            waiter = self._next = _Future(loop=self._clock or asyncio.get_running_loop())
        return waiter

    def age(self, now: float) -> float:
        """Seconds since the last update (``inf`` before the first)."""
        return now - self.stamp

    def is_stale(self, now: float | None = None) -> bool:
        """True when no update arrived within ``stale_after_s`` (or none ever did)."""
        if now is None:
            now = (self._clock or asyncio.get_running_loop()).time()
        return now - self.stamp > self.stale_after_s

    def bind(self, clock: asyncio.AbstractEventLoop) -> None:
        """Attach the signal to the loop whose clock stamps it."""
        self._clock = clock

    def __repr__(self) -> str:
        return f"Signal({self.name!r}, value={self.value!r}, stamp={self.stamp})"


class SignalBus(Mapping[str, Signal[Any]]):
    """All the signals of one run, by name."""

    def __init__(self) -> None:
        self._signals: dict[str, Signal[Any]] = {}

    def add(self, signal: Signal[Any]) -> Signal[Any]:
        if signal.name in self._signals:
            raise ValueError(f"signal '{signal.name}' is declared twice")
        self._signals[signal.name] = signal
        return signal

    def bind(self, clock: asyncio.AbstractEventLoop) -> None:
        for s in self._signals.values():
            s.bind(clock)

    def __getitem__(self, name: str) -> Signal[Any]:
        return self._signals[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._signals)

    def __len__(self) -> int:
        return len(self._signals)
