"""examples/07_swarm: the arena places 30 swarmers, each layer of theirs takes control, and
the robot file still runs alone."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from subsume.cli import main
from subsume.team import TeamRun

SWARM = Path(__file__).resolve().parents[2] / "examples" / "07_swarm"


def test_the_swarm_places_thirty_robots_and_every_layer_drives_some_of_the_time() -> None:
    result = TeamRun(SWARM / "swarm.yaml", seed=1, duration_s=15.0).run_sync()
    assert result.team["size"] == 30
    wins: Counter[str] = Counter()
    for robot in result.robots.values():
        wins.update(robot.wins)
    for layer in ("avoidance", "dispersion", "homing", "aggregation", "wander"):
        assert wins[layer] > 0, layer
    assert result.team["crashed"] == {} and result.team["stopped"] == {}


def test_the_swarm_robot_runs_alone_and_sees_no_neighbours(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["run", str(SWARM / "swarm_robot.yaml"), "--duration", "5", "--json"]) == 0
    out = capsys.readouterr().out
    assert '"dispersion": 0.0' in out and '"aggregation": 0.0' in out


def test_the_swarm_script_prints_its_team_figures() -> None:
    done = subprocess.run(
        [sys.executable, str(SWARM / "swarm.py"), "--seeds", "2", "--duration", "5"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    header, row, shares = done.stdout.splitlines()
    assert header.split()[:3] == ["seed", "robots", "reached"]
    assert row.split()[:2] == ["2", "30"]
    assert shares.strip().startswith("control share:")
