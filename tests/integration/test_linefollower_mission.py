"""The line follower's mission on the taped course, measured over 20 seeds of 150 s.

The mission: from the start on the bottom straight, go round the 8.85 m course (about 54 s a
lap), leave the line round the bucket that stands on it and come back onto it, and touch
nothing. In 150 s that is two whole laps; the robot's centre is within 5 cm of the tape's
centre line most of the time (the detours are the rest). Without its detour layer the same
robot drives into the bucket.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import pytest
from conftest import REPO

from subsume.backends.sim.backend import SimBackend
from subsume.cli import main
from subsume.core.files import load_arena, load_robot
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.vtime import run_virtual
from subsume.schema.robot import RobotConfig

ROBOT = load_robot(REPO / "robots" / "linefollower.yaml")
COURSE = load_arena(REPO / "sims" / "course.yaml")
SEEDS = range(20)
DURATION_S = 150.0


def episode(seed: int, robot: RobotConfig = ROBOT, duration: float = DURATION_S) -> RunResult:
    backend = SimBackend(robot, COURSE, seed=seed)
    return run_virtual(Session(robot, backend=backend, seed=seed, duration_s=duration).run())


@pytest.fixture(scope="module")
def episodes() -> list[RunResult]:
    return [episode(seed) for seed in SEEDS]


def test_the_line_follower_completes_two_laps_in_at_least_90_percent_of_episodes(
    episodes: list[RunResult],
) -> None:
    laps = [r.metrics["laps"] for r in episodes]
    assert sum(n >= 2 for n in laps) / len(laps) >= 0.9, laps
    assert min(laps) >= 1, laps


def test_it_goes_round_the_way_it_started(episodes: list[RunResult]) -> None:
    # The tape's points run counter-clockwise, as the robot sets off: progress is positive.
    assert all(r.metrics["progress_m"] > 0 for r in episodes)  # type: ignore[operator]


def test_it_is_on_the_line_most_of_the_time(episodes: list[RunResult]) -> None:
    on_line = [r.metrics["on_line"] for r in episodes]
    assert statistics.fmean(on_line) >= 0.78, on_line  # type: ignore[arg-type]
    assert min(on_line) >= 0.7, on_line  # type: ignore[type-var]


def test_it_touches_something_in_at_most_5_percent_of_episodes(
    episodes: list[RunResult],
) -> None:
    collided = [r.metrics["collided"] for r in episodes]
    assert sum(bool(c) for c in collided) / len(collided) <= 0.05, collided


def test_every_lap_takes_a_detour_round_the_bucket(episodes: list[RunResult]) -> None:
    for r in episodes:
        assert r.event_counts.get("obstacle", 0) >= r.metrics["laps"], r.event_counts  # type: ignore[operator]
        assert r.wins["detour"] > 0 and r.wins["follow_line"] > r.wins["detour"]


def test_without_the_detour_layer_it_drives_into_the_bucket() -> None:
    data = ROBOT.model_dump(mode="python")
    data["behaviours"] = [b for b in data["behaviours"] if b["name"] != "detour"]
    blind = RobotConfig.model_validate(data)
    for seed in range(3):
        assert episode(seed, blind, 60.0).metrics["collided"] is True


def run_traced(tmp_path: Path, seed: int, name: str) -> bytes:
    path = tmp_path / name
    backend = SimBackend(ROBOT, COURSE, seed=seed)
    run_virtual(Session(ROBOT, backend=backend, seed=seed, duration_s=30.0, trace=path).run())
    return path.read_bytes()


def test_the_same_seed_gives_a_byte_identical_trace(tmp_path: Path) -> None:
    assert run_traced(tmp_path, 7, "a.jsonl") == run_traced(tmp_path, 7, "b.jsonl")
    assert run_traced(tmp_path, 7, "a.jsonl") != run_traced(tmp_path, 8, "c.jsonl")


def test_run_json_reports_the_course_metrics(capsys: pytest.CaptureFixture[str]) -> None:
    robot = str(REPO / "robots" / "linefollower.yaml")
    assert main(["run", robot, "--seed", "2", "--duration", "60", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    metrics = out["metrics"]
    assert metrics["laps"] == 1
    assert 0.0 < metrics["on_line"] <= 1.0
    assert metrics["collisions"] == 0
