"""The backend interface: what a backend must implement, and what it gets for free."""

from __future__ import annotations

import asyncio
import dataclasses
from typing import Any

import pytest

from subsume.core.backend import Backend, BackendEvent, SteppedBackend


class Minimal(Backend):
    kind = "minimal"

    def __init__(self) -> None:
        super().__init__()
        self.applied: list[tuple[float, float]] = []

    async def open(self) -> None:
        pass

    def set_motors(self, left: float, right: float) -> None:
        self.applied.append((left, right))

    async def close(self) -> None:
        pass


class World(Minimal, SteppedBackend):
    kind = "world"

    def next_event_time(self) -> float:
        return 1.0

    def advance_to(self, t: float) -> None:
        pass


def test_an_event_cannot_be_changed_once_made() -> None:
    event = BackendEvent(1.5, "bulb", {"bulb": 2})
    with pytest.raises(dataclasses.FrozenInstanceError):
        event.kind = "contact"  # type: ignore[misc]
    with pytest.raises((AttributeError, TypeError)):
        event.extra = 1  # type: ignore[attr-defined]
    assert (event.time_s, event.kind, event.data) == (1.5, "bulb", {"bulb": 2})
    assert BackendEvent(0.0, "x").data == {}


@pytest.mark.parametrize("missing", ["open", "set_motors", "close"])
def test_a_backend_without_open_set_motors_or_close_cannot_be_made(missing: str) -> None:
    body: dict[str, Any] = {
        name: getattr(Minimal, name) for name in ("open", "set_motors", "close") if name != missing
    }
    partial = type("Partial", (Backend,), {"kind": "partial", **body})
    with pytest.raises(TypeError, match=missing):
        partial()


@pytest.mark.parametrize("missing", ["next_event_time", "advance_to"])
def test_a_stepped_backend_must_say_when_its_world_next_changes_and_advance_it(
    missing: str,
) -> None:
    body = {
        name: getattr(World, name) for name in ("next_event_time", "advance_to") if name != missing
    }
    partial = type("Partial", (Minimal, SteppedBackend), body)
    with pytest.raises(TypeError, match=missing):
        partial()


def test_a_backend_stops_its_motors_by_setting_them_to_zero_and_says_its_kind() -> None:
    backend = World()
    backend.stop_motors()
    assert backend.applied == [(0.0, 0.0)]
    assert backend.header() == {"type": "world"}
    assert (backend.drain_events(), backend.summary(), tuple(backend.observers())) == ([], {}, ())
    assert backend.virtual_time and not Minimal.virtual_time
    assert (backend.pose(), backend.live_pose(), backend.mission(), backend.finished()) == (
        None,
        None,
        None,
        False,
    )


def test_a_backend_opens_and_closes_as_an_async_context_manager() -> None:
    calls: list[str] = []

    class Logged(World):
        async def open(self) -> None:
            calls.append("open")

        async def close(self) -> None:
            calls.append("close")

    async def main() -> None:
        async with Logged() as backend:
            assert isinstance(backend, Logged)
            calls.append("body")
        with pytest.raises(ZeroDivisionError):
            async with Logged():
                raise ZeroDivisionError

    asyncio.run(main())
    assert calls == ["open", "body", "close", "open", "close"]
    assert World().new_loop() is None and World().bus is None
    assert World().last_motors == (0.0, 0.0)
