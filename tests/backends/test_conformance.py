"""Every backend passes the same conformance suite."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from conftest import REPO

from subsume.backends.base import Backend
from subsume.backends.conformance import CHECKS, ConformanceError, run_check
from subsume.backends.fake import FakeBackend
from subsume.core.files import load_arena, load_robot
from subsume.schema.robot import RobotConfig

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")


def fake() -> Backend:
    return FakeBackend({"encoder": lambda t: int(t * 40)})


def sim() -> Backend:
    from subsume.backends.sim.backend import SimBackend

    return SimBackend(ROBOT4, load_arena(REPO / "sims" / "arena.yaml"), seed=3)


BACKENDS: dict[str, Callable[[], Backend]] = {"fake": fake, "sim": sim}


@pytest.mark.parametrize("check", sorted(CHECKS))
@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_backend_conforms(backend: str, check: str) -> None:
    run_check(check, BACKENDS[backend], ROBOT4)


class _Lazy(FakeBackend):
    """Publishes nothing and never stops its motors: everything a backend must not do."""

    def advance_to(self, t: float) -> None:
        # Keeps its schedule moving (as a stepper must) but never publishes.
        self._soonest = t + 0.05

    def stop_motors(self) -> None:
        pass


def test_the_suite_catches_a_backend_that_breaks_its_promises() -> None:
    config: RobotConfig = ROBOT4
    with pytest.raises(ConformanceError, match="published 0 readings"):
        run_check("publishes_every_sensor_at_its_rate", _Lazy, config)
    with pytest.raises(ConformanceError, match="after close"):
        run_check("close_stops_the_motors_and_is_idempotent", _Lazy, config)
