"""The robot's sensors as a SENSORS frame feeds them: each published at its own rate, tick
counts kept continuous across device resets."""

from __future__ import annotations

import math
from typing import Any

from subsume.core.signals import Signal
from subsume.schema.sensor import Converter

__all__ = ["Channel", "rebased"]


class Channel:
    """One robot sensor fed from a SENSORS frame, published at the sensor's own rate.

    ``counter`` channels (tick counts) are rebased across device resets so the published
    count stays continuous; ``offset`` and ``last`` hold that per element.
    """

    __slots__ = ("convert", "counter", "due", "index", "last", "offset", "period_s", "signal")

    def __init__(
        self,
        index: int,
        signal: Signal[Any],
        period_s: float,
        convert: Converter,
        *,
        counter: bool,
    ) -> None:
        self.index = index
        self.signal = signal
        self.period_s = period_s
        self.convert = convert
        self.counter = counter
        self.offset: tuple[int, ...] | None = None
        self.last: tuple[int, ...] | None = None
        self.due = -math.inf


def rebased(ch: Channel, raw: tuple[int, ...], rebase: bool) -> tuple[int, ...]:
    """A tick count kept continuous across reconnects (a device reset restarts it at 0)."""
    if rebase:
        last = ch.last
        ch.offset = None if last is None else tuple(a - b for a, b in zip(last, raw, strict=True))
    offset = ch.offset
    if offset is not None:
        raw = tuple(a + b for a, b in zip(raw, offset, strict=True))
    ch.last = raw
    return raw
