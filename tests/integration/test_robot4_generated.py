"""robot4, one unchanged robot file, in rooms it was not tuned for: a few generated arenas.

The full measure is ``bench/bench_robot4_arenas.py`` (50 tuning and 50 holdout arenas, with
Wilson intervals, in docs/robot4.md); the suite runs a handful of holdout rooms, so that a
change that breaks robot4 outside its own arena fails here.
"""

from __future__ import annotations

import pytest
from conftest import REPO

from subsume.backends.sim.backend import SimBackend
from subsume.core.files import load_robot
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.schema.generate import HOLDOUT_FIRST_SEED, generate_arena

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")
ROOMS = range(HOLDOUT_FIRST_SEED, HOLDOUT_FIRST_SEED + 6)


@pytest.fixture(scope="module")
def episodes() -> list[RunResult]:
    out = []
    for k, seed in enumerate(ROOMS):
        arena = generate_arena(seed)
        backend = SimBackend(ROBOT4, arena, seed=k)
        out.append(run_virtual(Session(ROBOT4, backend=backend, seed=k, duration_s=300.0).run()))
    return out


def test_robot4_reaches_a_bulb_in_most_generated_rooms(episodes: list[RunResult]) -> None:
    reached = [r.metrics["bulbs_reached"] >= 1 for r in episodes]
    assert sum(reached) >= 5, [r.metrics for r in episodes]


def test_robot4_is_not_trapped_and_keeps_off_the_buckets_in_generated_rooms(
    episodes: list[RunResult],
) -> None:
    assert sum(r.metrics["trapped"] for r in episodes) <= 1, [r.metrics for r in episodes]
    assert sum(r.metrics["bucket_contacts"] > 0 for r in episodes) <= 1
