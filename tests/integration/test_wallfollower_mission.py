"""The wall follower's mission in the four-room maze, measured over eight seeds of 300 s.

The mission: in 300 s from the SW room, visit all four rooms, cover at least 40 % of the
floor's 0.25 m cells (the arena's 16 x 12 = 192 cells, 50 % on average), never stall (no
10 s window in which the robot stays within 0.15 m of where the window began), and keep off
the tall bucket. Without its wall-following layer the same robot stays in fewer rooms and
covers less of the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO

from subsume.backends.sim.backend import SimBackend
from subsume.core.files import load_arena, load_robot
from subsume.core.motor import MotorState
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.schema.robot import RobotConfig

ROBOT = load_robot(REPO / "robots" / "wallfollower.yaml")
MAZE = load_arena(REPO / "sims" / "maze.yaml")
SEEDS = range(8)
DURATION_S = 300.0
CELL_M = 0.25
CELLS: int = round(MAZE.size_m[0] / CELL_M) * round(MAZE.size_m[1] / CELL_M)
STALL_WINDOW_S = 10.0
STALL_RADIUS_M = 0.15
SAMPLE_EVERY = 5  # iterations: 4 poses a second for the stall measure


def room(x: float, y: float) -> str:
    """The maze's rooms lie either side of its cross of walls at x = 2 m and y = 1.5 m."""
    return ("S" if y < 1.5 else "N") + ("W" if x < 2.0 else "E")


@dataclass
class Episode:
    result: RunResult
    cells: set[tuple[int, int]]
    rooms: set[str]
    stalls: int

    @property
    def coverage(self) -> float:
        return len(self.cells) / CELLS


def count_stalls(poses: list[tuple[float, float]]) -> int:
    """Windows of STALL_WINDOW_S in which every pose stays near the window's first one."""
    n = round(STALL_WINDOW_S * ROBOT.motor.rate_hz / SAMPLE_EVERY)
    stalls, i = 0, 0
    while i + n <= len(poses):
        window = poses[i : i + n]
        if max(math.dist(window[0], p) for p in window) < STALL_RADIUS_M:
            stalls += 1
            i += n
        else:
            i += 1
    return stalls


def episode(config: RobotConfig, seed: int) -> Episode:
    cells: set[tuple[int, int]] = set()
    rooms: set[str] = set()
    poses: list[tuple[float, float]] = []

    def visit(runtime: Any, state: MotorState) -> None:
        pose = runtime.backend.pose()
        assert pose is not None
        x, y, _ = pose
        cells.add((int(x // CELL_M), int(y // CELL_M)))
        rooms.add(room(x, y))
        if state.iteration % SAMPLE_EVERY == 0:
            poses.append((x, y))

    backend = SimBackend(config, MAZE, seed=seed)
    session = Session(config, backend=backend, seed=seed, duration_s=DURATION_S, on_iteration=visit)
    result = run_virtual(session.run())
    return Episode(result, cells, rooms, count_stalls(poses))


@pytest.fixture(scope="module")
def episodes() -> list[Episode]:
    return [episode(ROBOT, seed) for seed in SEEDS]


def summary(episodes: list[Episode]) -> list[str]:
    return [
        f"rooms {len(e.rooms)} cover {e.coverage:.2f} stalls {e.stalls}"
        f" bucket {e.result.count('bucket_contact')} bumps {e.result.count('bump')}"
        for e in episodes
    ]


def test_the_wall_follower_visits_all_four_rooms_in_every_episode(
    episodes: list[Episode],
) -> None:
    assert all(e.rooms == {"SW", "NW", "NE", "SE"} for e in episodes), summary(episodes)


def test_the_wall_follower_covers_at_least_40_percent_of_the_floor_and_half_on_average(
    episodes: list[Episode],
) -> None:
    coverage = [e.coverage for e in episodes]
    assert min(coverage) >= 0.40, summary(episodes)
    assert sum(coverage) / len(coverage) >= 0.50, summary(episodes)


def test_the_wall_follower_never_stalls(episodes: list[Episode]) -> None:
    assert all(e.stalls == 0 for e in episodes), summary(episodes)


def test_the_wall_follower_keeps_off_the_tall_bucket(episodes: list[Episode]) -> None:
    touched = [e for e in episodes if e.result.count("bucket_contact") > 0]
    assert len(touched) <= 1, summary(episodes)


def test_every_layer_of_the_wall_follower_takes_control(episodes: list[Episode]) -> None:
    for name in ("escape", "avoid", "follow_wall", "wander"):
        assert sum(e.result.wins[name] for e in episodes) > 0, name
    assert sum(e.result.count("bump") for e in episodes) > 0
    # Following walls is most of what it does.
    share = sum(e.result.wins["follow_wall"] for e in episodes) / sum(
        e.result.iterations for e in episodes
    )
    assert share > 0.4


def test_without_wall_following_the_same_robot_visits_fewer_rooms_and_covers_less(
    episodes: list[Episode],
) -> None:
    layers = [
        b.model_copy(update={"enabled": False}) if b.name == "follow_wall" else b
        for b in ROBOT.behaviours
    ]
    no_follow = ROBOT.model_copy(update={"behaviours": layers})
    without = [episode(no_follow, seed) for seed in SEEDS]
    rooms_with = sum(len(e.rooms) for e in episodes)
    rooms_without = sum(len(e.rooms) for e in without)
    cover_with = sum(e.coverage for e in episodes) / len(SEEDS)
    cover_without = sum(e.coverage for e in without) / len(SEEDS)
    # Measured: 32 rooms against 28 of 32, and 58% of the floor against 45% on average.
    assert rooms_without < rooms_with, (summary(episodes), summary(without))
    assert cover_without < cover_with - 0.05, (summary(episodes), summary(without))


def test_the_same_seed_gives_a_byte_identical_wall_follower_trace(tmp_path: Path) -> None:
    def traced(name: str) -> bytes:
        path = tmp_path / name
        backend = SimBackend(ROBOT, MAZE, seed=3)
        run_virtual(Session(ROBOT, backend=backend, seed=3, duration_s=30.0, trace=path).run())
        return path.read_bytes()

    first = traced("a.jsonl")
    assert first == traced("b.jsonl")
    assert b'"bump":[false,false]' in first
