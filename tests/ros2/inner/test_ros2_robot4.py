"""robot4 over ROS 2 against the simulated ROS 2 robot: two processes, one namespace."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, Any

REPO = Path(__file__).resolve().parents[3]
ROBOT4 = REPO / "robots" / "robot4.yaml"
#: The simulator runs this many times faster than real time; robot4 follows its /clock.
SPEED = 3.0


def _lines(stream: IO[str], into: queue.Queue[dict[str, Any]]) -> None:
    for line in stream:
        if line.startswith("{"):
            into.put(json.loads(line))


def test_robot4_reaches_a_bulb_against_the_simulated_ros2_robot_within_300_s_of_its_time(
    tmp_path: Path,
) -> None:
    # About 10-30 s of wall time: robot4 usually reaches the first bulb after 15-40 s of its
    # time, at SPEED times real time (the simulator sets the pace; see docs/ros2.md).
    cli = [sys.executable, "-m", "subsume.cli"]
    sim_err = (tmp_path / "sim.err").open("w")
    sim = subprocess.Popen(
        [*cli, "ros2-sim", str(ROBOT4), "--speed", str(SPEED), "--seed", "1", "--duration", "400"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=sim_err,
        text=True,
    )
    robot = subprocess.Popen(
        [
            *cli,
            "run",
            str(ROBOT4),
            "--backend",
            "ros2",
            "--duration",
            "300",
            "--json",
            "--set",
            "backends=[{type: ros2, use_sim_time: true}]",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    events: queue.Queue[dict[str, Any]] = queue.Queue()
    assert sim.stdout is not None
    reader = threading.Thread(target=_lines, args=(sim.stdout, events), daemon=True)
    reader.start()
    reached: dict[str, Any] | None = None
    try:
        while reached is None:
            event = events.get(timeout=400 / SPEED + 30)
            assert event["kind"] != "end", "the simulation ended without a bulb reached"
            if event["kind"] == "bulb_reached":
                reached = event
    finally:
        robot.terminate()
        out, err = robot.communicate(timeout=30)
        sim.terminate()
        sim.wait(timeout=30)
        reader.join(timeout=10)
        sim.stdout.close()
        sim_err.close()
    assert reached is not None, (tmp_path / "sim.err").read_text()
    assert reached["time_s"] <= 300.0
    assert robot.returncode == 0, err
    result = json.loads(out)
    assert result["stopped_by"] == "sigterm"
    assert result["sim_time_s"] <= 300.0  # robot4's clock is the simulator's /clock
    assert result["wall_time_s"] < result["sim_time_s"]  # faster than real time
