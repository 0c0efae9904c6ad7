"""Every new sensor kind passes the backend conformance suite on the simulator."""

from __future__ import annotations

from typing import Any

import pytest

from subsume.backends.base import Backend
from subsume.backends.conformance import CHECKS, run_check
from subsume.backends.sim.backend import SimBackend
from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose, Tape
from subsume.schema.robot import RobotConfig

SENSORS: dict[str, dict[str, Any]] = {
    "sonar": {"kind": "sonar", "count": 2, "angles_deg": [20, -20]},
    "line": {"kind": "line", "count": 5},
    "heading": {"kind": "heading", "bias_deg_per_s": 0.5},
    "odometry": {"kind": "odometry"},
}
ARENA = ArenaConfig(
    name="kinds",
    lamps=[Lamp(position_m=(2.7, 2.7))],
    buckets=[Bucket(position_m=(1.2, 0.5))],
    # Under the robot's path, so the line sensors see tape and floor.
    tape=[Tape(points_m=[(0.4, 0.2), (0.4, 0.8), (1.5, 0.5)])],
    start=Pose(x_m=0.4, y_m=0.5, heading_deg=0.0),
)


def robot(kind: str) -> RobotConfig:
    return RobotConfig.model_validate(
        {
            "robot": f"{kind}_only",
            "sensors": {kind: SENSORS[kind]},
            "motor": {
                "rate_hz": 20,
                "moves": {
                    "forward": [0.5, 0.5],
                    "spin_left": [-0.5, 0.5],
                    "spin_right": [0.5, -0.5],
                },
            },
            "behaviours": [{"name": "wander", "type": "random_walk", "priority": 1}],
        }
    )


@pytest.mark.parametrize("check", sorted(CHECKS))
@pytest.mark.parametrize("kind", sorted(SENSORS))
def test_the_sim_backend_conforms_with_each_new_kind(kind: str, check: str) -> None:
    config = robot(kind)

    def make() -> Backend:
        return SimBackend(config, ARENA, seed=3)

    run_check(check, make, config)
