"""robot4 over ROS 2 against the simulated ROS 2 robot: two processes, one namespace."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, Any

import pytest

REPO = Path(__file__).resolve().parents[3]
ROBOT4 = REPO / "robots" / "robot4.yaml"
#: The simulator runs this many times faster than real time; robot4 follows its /clock.
SPEED = 3.0
#: Wall seconds ros2-sim may take to say it is ready (imports and DDS on a loaded machine).
READY_S = 60.0


def _lines(stream: IO[str], into: queue.Queue[dict[str, Any]]) -> None:
    for line in stream:
        if line.startswith("{"):
            into.put(json.loads(line))
    into.put({"kind": "closed"})


@pytest.mark.parametrize(
    ("arena", "seed"),
    # On the pymunk backend robot4 reaches its first bulb after 12 s (arena, seed 1) and 29 s
    # (open, seed 4) of its time: two rooms, two seeds, well inside the 300 s.
    [("arena", 1), ("open", 4)],
)
def test_robot4_reaches_a_bulb_against_the_simulated_ros2_robot_within_300_s_of_its_time(
    tmp_path: Path, arena: str, seed: int
) -> None:
    # About 10-30 s of wall time each: robot4 usually reaches the first bulb after 12-45 s of
    # its time, at SPEED times real time (the simulator sets the pace; see docs/ros2.md).
    cli = [sys.executable, "-m", "subsume.cli"]
    namespace = f"reach_{arena}_{seed}"
    sim_err = (tmp_path / "sim.err").open("w")
    sim = subprocess.Popen(
        [
            *cli,
            *("ros2-sim", str(ROBOT4), "--arena", str(REPO / "sims" / f"{arena}.yaml")),
            *("--speed", str(SPEED), "--seed", str(seed), "--duration", "400"),
            *("--namespace", namespace),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=sim_err,
        text=True,
    )
    events: queue.Queue[dict[str, Any]] = queue.Queue()
    assert sim.stdout is not None
    reader = threading.Thread(target=_lines, args=(sim.stdout, events), daemon=True)
    reader.start()
    robot: subprocess.Popen[str] | None = None
    reached: dict[str, Any] | None = None
    out = err = ""
    try:
        # robot4 is started once the simulated robot is up: it waits only start_timeout_s
        # (10 s) for its first readings, which a loaded machine took to start ros2-sim.
        assert events.get(timeout=READY_S)["kind"] == "ready", "ros2-sim did not start"
        robot = subprocess.Popen(
            [
                *cli,
                *("run", str(ROBOT4), "--backend", "ros2", "--namespace", namespace),
                *("--duration", "300", "--json"),
                *("--set", "backends=[{type: ros2, use_sim_time: true}]"),
            ],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 400 / SPEED + READY_S
        while reached is None and robot.poll() is None and time.monotonic() < deadline:
            try:
                event = events.get(timeout=1.0)
            except queue.Empty:
                continue
            assert event["kind"] not in ("end", "closed"), "the simulation ended, no bulb reached"
            if event["kind"] == "bulb_reached":
                reached = event
    finally:
        if robot is not None:
            robot.terminate()
            out, err = robot.communicate(timeout=30)
        sim.terminate()
        sim.wait(timeout=30)
        reader.join(timeout=10)
        sim.stdout.close()
        sim_err.close()
    assert reached is not None, (tmp_path / "sim.err").read_text() + err
    assert reached["time_s"] <= 300.0
    assert robot is not None and robot.returncode == 0, err
    result = json.loads(out)
    assert result["stopped_by"] == "sigterm"
    assert result["namespace"] == f"/{namespace}"
    assert result["sim_time_s"] <= 300.0  # robot4's clock is the simulator's /clock
    assert result["wall_time_s"] < result["sim_time_s"]  # faster than real time
