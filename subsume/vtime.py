"""Virtual time: an asyncio event loop whose clock jumps instead of waiting.

When every task is waiting, the loop moves its clock to the next instant something is due
(a timer, or the next event a *stepper* such as the simulator announces) and lets the
stepper advance its world inline up to that instant. Behaviours only ever use
``asyncio.sleep`` and timeouts, so the same code runs here and on the ordinary loop.

>>> loop = VirtualTimeLoop()
>>> loop.run_until_complete(asyncio.sleep(3600.0))
>>> loop.time()
3600.0
>>> loop.close()
"""

from __future__ import annotations

import asyncio
import math
import selectors
import time
from typing import Any, Protocol

__all__ = ["Stepper", "VirtualTimeLoop", "run_virtual"]


class Stepper(Protocol):
    """Something that advances a world as virtual time moves (the simulator backend)."""

    def next_event_time(self) -> float:
        """The next instant at which the stepper has something to publish (``inf``: never)."""
        ...

    def advance_to(self, t: float) -> None:
        """Advance the world up to ``t`` and publish what is due at ``t``."""
        ...


class DeadlockError(RuntimeError):
    """Every task waits on something that can never happen in virtual time."""


class StepperError(RuntimeError):
    """A stepper did not move its own schedule forward, which would stall virtual time."""


class _VirtualSelector(selectors.BaseSelector):
    """A selector that polls real file descriptors without blocking and advances time."""

    def __init__(self) -> None:
        self._real = selectors.DefaultSelector()
        self.loop: VirtualTimeLoop | None = None

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def get_map(self) -> Any:
        return self._real.get_map()

    def close(self) -> None:
        self._real.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        events = self._real.select(0)
        if events or timeout == 0 or self.loop is None:
            return events
        return self.loop._jump(timeout, self._real)


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """An event loop on virtual time, optionally paced to the wall clock.

    ``pace``: None runs as fast as possible; ``1.0`` keeps virtual time in step with the wall
    clock (for watching a simulation); ``k`` runs k times faster than real time.
    """

    def __init__(self, *, pace: float | None = None) -> None:
        selector = _VirtualSelector()
        super().__init__(selector)
        selector.loop = self
        self._now = 0.0
        self._stepper: Stepper | None = None
        self._pace = pace
        self._wall0 = time.monotonic()

    def time(self) -> float:
        return self._now

    def set_stepper(self, stepper: Stepper | None) -> None:
        """Let ``stepper`` advance its world inline whenever the clock moves."""
        self._stepper = stepper

    def _jump(
        self, timeout: float | None, real: selectors.BaseSelector
    ) -> list[tuple[selectors.SelectorKey, int]]:
        if timeout is None:
            target = math.inf
        elif self._scheduled:  # type: ignore[attr-defined]
            # Jump to the timer's own deadline rather than now + (deadline - now), which
            # can land a rounding error short of it.
            target = max(self._now, self._scheduled[0].when())  # type: ignore[attr-defined]
        else:
            target = self._now + timeout
        if self._stepper is not None:
            target = min(target, self._stepper.next_event_time())
        if math.isinf(target):
            raise DeadlockError(
                "virtual time cannot advance: every task waits and nothing is scheduled"
            )
        if self._pace is not None:
            # Wait on the real descriptors until the wall clock catches up with ``target``,
            # so a signal (Ctrl-C) or I/O still wakes the loop promptly.
            wall_due = self._wall0 + target / self._pace
            delay = wall_due - time.monotonic()
            if delay > 0:
                events = real.select(delay)
                if events:
                    return events
        self._now = target
        if self._stepper is not None:
            self._stepper.advance_to(target)
            if self._stepper.next_event_time() <= target:
                raise StepperError(
                    f"{type(self._stepper).__name__}.advance_to({target}) left its next event"
                    " due at or before that time; a stepper must move its schedule forward"
                )
        return []


def run_virtual(coro: Any, *, pace: float | None = None) -> Any:
    """Run ``coro`` to completion on a fresh :class:`VirtualTimeLoop` and close it."""
    loop = VirtualTimeLoop(pace=pace)
    try:
        asyncio.set_event_loop(loop)
        return loop.run_until_complete(coro)
    finally:
        try:
            _cancel_all(loop)
        finally:
            asyncio.set_event_loop(None)
            loop.close()


def _cancel_all(loop: asyncio.AbstractEventLoop) -> None:
    tasks = [t for t in asyncio.all_tasks(loop) if not t.done()]
    for t in tasks:
        t.cancel()
    if tasks:
        loop.run_until_complete(asyncio.gather(*tasks, return_exceptions=True))
    loop.run_until_complete(loop.shutdown_asyncgens())
