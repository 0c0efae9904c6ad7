"""Many robots in one arena: mutual sensing, determinism, placement, failure isolation,
and the per-robot views of a team trace."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from subsume.cli import main
from subsume.core.trace import read_trace
from subsume.errors import ConfigError
from subsume.observe.team_trace import robot_lines
from subsume.team import TeamRun
from subsume.team.placement import PlacementError, place_discs

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"

FACING = f"""
name: facing
size_m: [3.0, 3.0]
lamps: [{{position_m: [2.8, 0.2]}}]
robots:
  - {{file: {ROBOT4}, name: west, pose: {{x_m: 0.8, y_m: 1.5, heading_deg: 0}}}}
  - {{file: {ROBOT4}, name: east, pose: {{x_m: 2.2, y_m: 1.5, heading_deg: 180}}}}
"""

CRASHY = f"""
robot: crashy
sensors: {{}}
motor:
  moves: {{forward: [0.5, 0.5]}}
behaviours:
  - name: cruise
    type: t_scripted
    priority: 1
    params: {{script: [[0.0, forward]], fail_at: 1.0}}
backend: {{type: sim, arena: {REPO / "sims" / "arena.yaml"}}}
"""


def _arena(tmp_path: Path, text: str, name: str = "team.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _lines(path: Path, robot: str) -> list[dict[str, object]]:
    return [json.loads(line) for line in robot_lines(path, robot)]


def test_two_robots_facing_each_other_see_each_other_and_avoid_a_collision(
    tmp_path: Path,
) -> None:
    arena = _arena(tmp_path, FACING)
    trace = tmp_path / "facing.jsonl"
    result = TeamRun(arena, seed=0, duration_s=6.0, trace=trace).run_sync()
    assert result.team["robot_contacts"] == 0
    # No bucket, no wall at their height: what the rangefinders see is the other robot.
    seen = {
        robot: [
            r
            for r in _lines(trace, robot)
            if r["type"] == "it" and min(r["sensors"]["range"]) < 0.4  # type: ignore[index]
        ]
        for robot in ("west", "east")
    }
    assert any(seen.values())
    assert all(r["winner"] == "bucket_avoidance" for rs in seen.values() for r in rs[1:])


def test_robots_lower_than_the_rangefinders_are_not_seen_and_collide(tmp_path: Path) -> None:
    arena = _arena(tmp_path, FACING + "placement: {robot_height_m: 0.2}\n")
    result = TeamRun(arena, seed=0, duration_s=6.0).run_sync()
    assert result.team["robot_contacts"] >= 1
    for robot in result.robots.values():
        assert robot.event_counts.get("robot_contact", 0) >= 1
        assert robot.metrics["bucket_contacts"] == 0  # a robot is not a bucket


def test_a_team_of_five_is_deterministic_per_seed(tmp_path: Path) -> None:
    arena = _arena(
        tmp_path,
        f"name: five\nsize_m: [3.0, 3.0]\nlamps: [{{position_m: [1.5, 1.5]}}]\n"
        f"buckets: [{{position_m: [0.7, 0.7]}}]\nrobots: [{{file: {ROBOT4}, count: 5}}]\n",
    )
    digests = []
    for seed, name in ((3, "a"), (3, "b"), (4, "c")):
        trace = tmp_path / f"{name}.jsonl"
        result = TeamRun(arena, seed=seed, duration_s=4.0, trace=trace).run_sync()
        assert list(result.robots) == [f"robot4_{i}" for i in range(1, 6)]
        digests.append(trace.read_bytes())
    assert digests[0] == digests[1]
    assert digests[0] != digests[2]


def test_each_robot_s_lines_are_its_own_one_robot_trace(tmp_path: Path) -> None:
    arena = _arena(tmp_path, FACING)
    trace = tmp_path / "t.jsonl"
    result = TeamRun(arena, seed=1, duration_s=1.0, trace=trace).run_sync()
    import hashlib

    for name, robot in result.robots.items():
        own = tmp_path / f"{name}.jsonl"
        own.write_bytes(b"".join(robot_lines(trace, name)))
        header, records = read_trace(own)
        assert header["team"]["robot"] == name
        assert records[-1]["type"] == "end"
        assert hashlib.sha256(own.read_bytes()).hexdigest() == robot.trace_sha256


def test_placement_never_overlaps_robots_obstacles_or_walls() -> None:
    obstacles = [(1.0, 1.0, 0.15), (2.0, 2.0, 0.3)]
    walls = [((0.5, 2.5), (2.5, 2.5), 0.025)]
    radii = [0.12] * 12 + [0.2] * 3
    for seed in range(20):
        poses = place_discs(
            (3.0, 3.0),
            obstacles,
            walls,
            [None] * len(radii),
            radii,
            0.05,
            500,
            np.random.default_rng(seed),
            [f"r{i}" for i in range(len(radii))],
        )
        for (a, ra), (b, rb) in itertools.combinations(zip(poses, radii, strict=True), 2):
            assert math.dist(a[:2], b[:2]) >= ra + rb + 0.05
        for (x, y, _), r in zip(poses, radii, strict=True):
            assert r <= x <= 3.0 - r and r <= y <= 3.0 - r
            for ox, oy, orad in obstacles:
                assert math.dist((x, y), (ox, oy)) >= r + orad + 0.05
            assert abs(y - 2.5) >= r + 0.025 + 0.05 or not 0.5 <= x <= 2.5


def test_placement_is_seeded() -> None:
    def place(seed: int) -> list[tuple[float, float, float]]:
        return place_discs(
            (3.0, 3.0), [], [], [None] * 4, [0.1] * 4, 0.05, 50, np.random.default_rng(seed), "abcd"
        )

    assert place(1) == place(1)
    assert place(1) != place(2)


def test_robots_that_cannot_fit_fail_with_one_clear_sentence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = _arena(
        tmp_path,
        f"name: tiny\nsize_m: [1.0, 1.0]\nlamps: [{{position_m: [0.5, 0.5]}}]\n"
        f"robots: [{{file: {ROBOT4}, count: 30}}]\n",
    )
    with pytest.raises(ConfigError, match=r"the robots do not fit: [0-9]+ of 30 placed"):
        TeamRun(arena, seed=0, duration_s=1.0)
    assert main(["run", "--arena", str(arena), "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "bigger arena" in err


def test_a_pose_on_another_robot_is_refused_naming_both() -> None:
    with pytest.raises(PlacementError, match=r"robot b at \(1, 1\.1\) overlaps robot a"):
        place_discs(
            (3.0, 3.0),
            [],
            [],
            [(1.0, 1.0, 0.0), (1.0, 1.1, 0.0)],
            [0.1, 0.1],
            0.05,
            10,
            np.random.default_rng(0),
            ["a", "b"],
        )


def test_a_crashing_behaviour_stops_its_robot_only_and_the_run_says_which(
    tmp_path: Path,
) -> None:
    (tmp_path / "crashy.yaml").write_text(CRASHY)
    arena = _arena(
        tmp_path,
        "name: mixed\nsize_m: [3.0, 3.0]\nlamps: [{position_m: [1.5, 1.5]}]\n"
        f"robots: [{{file: crashy.yaml}}, {{file: {ROBOT4}, count: 2}}]\n",
    )
    result = TeamRun(arena, seed=2, duration_s=5.0).run_sync()
    assert result.team["stopped"] == {"crashy": "cruise: RuntimeError: scripted failure"}
    crashy = result.robots["crashy"]
    assert crashy.stopped_by == "behaviour_failed"
    assert crashy.sim_time_s == pytest.approx(1.0, abs=0.1)
    for name in ("robot4_1", "robot4_2"):
        assert result.robots[name].stopped_by == "duration"
        assert result.robots[name].iterations == 100
        assert result.robots[name].failures == {}


def test_explain_robot_names_that_robot_s_winner(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "crashy.yaml").write_text(CRASHY.replace("fail_at: 1.0", "fail_at: null"))
    arena = _arena(
        tmp_path,
        "name: mixed\nsize_m: [3.0, 3.0]\nlamps: [{position_m: [1.5, 1.5]}]\n"
        f"robots: [{{file: {ROBOT4}}}, {{file: crashy.yaml}}]\n",
    )
    trace = tmp_path / "t.jsonl"
    TeamRun(arena, seed=0, duration_s=2.0, trace=trace).run_sync()
    winners = {}
    for robot in ("robot4", "crashy"):
        assert main(["explain", str(trace), "--robot", robot, "--at", "1.0", "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["robot"] == robot
        winners[robot] = out["winner"]
        [own] = [r for r in _lines(trace, robot) if r["type"] == "it" and r["t"] == 1.0]
        assert out["winner"] == own["winner"]
    assert winners["crashy"] == "cruise"
    assert winners["robot4"] != "cruise"
    assert main(["explain", str(trace), "--robot", "nobody"]) == 2
    assert "no robot named nobody" in capsys.readouterr().err


def test_run_arena_json_has_each_robot_s_figures_and_the_team_s(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = _arena(tmp_path, FACING)
    assert main(["run", "--arena", str(arena), "--duration", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["robots"]) == {"west", "east"}
    assert out["robots"]["west"]["iterations"] == 40
    assert "bulbs_reached" in out["robots"]["west"]["metrics"]
    for key in ("size", "robot_contacts", "all_bulbs_reached", "every_robot_reached_bulb_s"):
        assert key in out["team"]
    assert out["team"]["size"] == 2


def test_an_arena_without_robots_asks_for_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", "--arena", str(REPO / "sims" / "arena.yaml"), "--duration", "1"]) == 2
    assert "places no robots" in capsys.readouterr().err


def test_animate_draws_every_robot_of_a_team_trace_and_one_with_robot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = _arena(tmp_path, FACING)
    trace = tmp_path / "t.jsonl"
    TeamRun(arena, seed=0, duration_s=2.0, trace=trace).run_sync()
    gif = tmp_path / "team.gif"
    assert main(["animate", str(trace), "-o", str(gif), "--speed", "2", "--fps", "2"]) == 0
    assert "2 frames" in capsys.readouterr().out
    assert gif.read_bytes()[:6] == b"GIF89a"
    assert main(["animate", str(trace), "--robot", "east", "--speed", "2", "--fps", "2"]) == 0
    assert (tmp_path / "t.east.gif").is_file()


def test_check_loads_an_arena_s_robots_and_tries_its_placement(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check", str(_arena(tmp_path, FACING))]) == 0
    assert "places 2 robots" in capsys.readouterr().out
    missing = _arena(tmp_path, FACING.replace(str(ROBOT4), "nowhere.yaml"), "bad.yaml")
    assert main(["check", str(missing)]) == 2
    assert "no robot file" in capsys.readouterr().err


def test_diff_robot_compares_one_robot_of_two_team_traces(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = _arena(tmp_path, FACING)
    traces = {}
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        traces[name] = tmp_path / f"{name}.jsonl"
        TeamRun(arena, seed=seed, duration_s=2.0, trace=traces[name]).run_sync()
    a, b, c = (str(traces[n]) for n in "abc")
    assert main(["diff", a, b, "--robot", "west"]) == 0
    assert main(["diff", a, c, "--robot", "west"]) == 1
    capsys.readouterr()
    assert main(["diff", a, b]) == 2
    assert "name the robot with --robot" in capsys.readouterr().err
    assert main(["whatif", a]) == 2
    assert "a team trace" in capsys.readouterr().err


SENSING = f"""
robot: prober
sensors:
  sonar: {{kind: sonar, count: 1, angles_deg: [0], mount_height_m: 0.10, rate_hz: 10}}
  bumper: {{kind: bump, rate_hz: 20}}
motor:
  moves: {{forward: [0.5, 0.5]}}
behaviours:
  - name: cruise
    type: t_scripted
    priority: 1
    params: {{script: [[0.0, forward]]}}
backend: {{type: sim, arena: {REPO / "sims" / "arena.yaml"}}}
"""


def test_sonar_and_bumpers_sense_another_robot(tmp_path: Path) -> None:
    (tmp_path / "prober.yaml").write_text(SENSING)
    arena = _arena(
        tmp_path,
        "name: probe\nsize_m: [3.0, 3.0]\nlamps: [{position_m: [2.8, 0.2]}]\nrobots:\n"
        "  - {file: prober.yaml, name: a, pose: {x_m: 1.0, y_m: 1.5, heading_deg: 0}}\n"
        "  - {file: prober.yaml, name: b, pose: {x_m: 2.0, y_m: 1.5, heading_deg: 180}}\n",
    )
    trace = tmp_path / "t.jsonl"
    result = TeamRun(arena, seed=0, duration_s=4.0, trace=trace).run_sync()
    assert result.team["robot_contacts"] == 1
    its = [r for r in _lines(trace, "a") if r["type"] == "it"]
    echoes = [r["sensors"]["sonar"][0] for r in its]  # type: ignore[index]
    assert echoes[0] == pytest.approx(1.0 - 2 * 0.12, abs=0.05)  # b's front, 0.76 m ahead
    assert min(echoes) < 0.1
    assert any(any(r["sensors"]["bumper"]) for r in its)  # type: ignore[arg-type]
    assert not any(its[0]["sensors"]["bumper"])  # type: ignore[arg-type]


def test_plot_draws_every_robot_s_path_of_a_team_trace(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = _arena(tmp_path, FACING)
    trace = tmp_path / "t.jsonl"
    TeamRun(arena, seed=0, duration_s=2.0, trace=trace).run_sync()
    assert main(["plot", str(trace)]) == 0
    assert "2 robots drawn" in capsys.readouterr().out
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["plot", str(trace), "--robot", "west"]) == 0
    assert (tmp_path / "t.west.png").is_file()


def test_a_team_trace_is_the_same_in_another_process_with_another_hash_seed(
    tmp_path: Path,
) -> None:
    import os
    import subprocess
    import sys

    arena = _arena(
        tmp_path,
        f"name: five\nsize_m: [3.0, 3.0]\nlamps: [{{position_m: [1.5, 1.5]}}]\n"
        f"robots: [{{file: {ROBOT4}, count: 5}}]\n",
    )
    digests = []
    for hash_seed in ("1", "2"):
        trace = tmp_path / f"h{hash_seed}.jsonl"
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        cmd = [sys.executable, "-m", "subsume.cli", "run", "--arena", str(arena)]
        done = subprocess.run(
            [*cmd, "--duration", "3", "--seed", "5", "--trace", str(trace)],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert done.returncode == 0, done.stderr
        digests.append(trace.read_bytes())
    assert digests[0] == digests[1]


def test_a_run_that_crashes_ends_alone_and_the_team_says_which(tmp_path: Path) -> None:
    run = TeamRun(_arena(tmp_path, FACING), seed=0, duration_s=3.0)
    west = run.stepper.members[0]
    calls = 0

    def broken(left: float, right: float) -> None:
        nonlocal calls
        calls += 1
        if calls > 20:
            raise RuntimeError("motor driver on fire")
        west.robot.set_wheels(left, right)

    west.set_motors = broken  # type: ignore[method-assign]
    result = run.run_sync()
    assert result.team["crashed"] == {"west": "RuntimeError: motor driver on fire"}
    assert result.robots["west"].stopped_by == "error"
    assert result.robots["east"].stopped_by == "duration"
    assert result.robots["east"].iterations == 60
