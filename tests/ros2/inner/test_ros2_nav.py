"""Beside a planner: its velocity command as a sensor, passed on by a low layer that the
layers above override; real rclpy in the loopback-only namespace."""

from __future__ import annotations

import threading
from typing import Any

import pytest
from ros2_peer import Peer

from subsume.core.session import Session
from subsume.schema.robot import RobotConfig

PLAN = (0.1, 0.5)  # the planner's linear m/s and angular rad/s
CLEAR, NEAR = (0.75, 0.75), (0.15, 0.15)


def planner_robot() -> RobotConfig:
    return RobotConfig.model_validate(
        {
            "robot": "navbot",
            "body": {"wheel_base_m": 0.2, "max_speed_m_s": 0.25},
            "sensors": {
                "range": {"kind": "rangefinder", "count": 2, "angles_deg": [20, -20]},
                "plan": {"kind": "velocity_command", "rate_hz": 50},
            },
            "motor": {
                "rate_hz": 50,
                "moves": {"spin_left": [-0.6, 0.6], "spin_right": [0.6, -0.6]},
            },
            "behaviours": [
                {
                    "name": "avoid",
                    "type": "proximity_avoid",
                    "priority": 2,
                    "inputs": {"range": "range"},
                },
                {
                    "name": "planner",
                    "type": "follow_velocity",
                    "priority": 1,
                    "inputs": {"command": "plan"},
                    "params": {
                        "wheel_base_m": 0.2,
                        "max_speed_m_s": 0.25,
                    },
                },
            ],
            "backend": {"type": "ros2"},
        }
    )


def test_a_planners_velocity_command_is_passed_on_until_a_higher_layer_overrides_it() -> None:
    config = planner_robot()
    with Peer(config, {"range": CLEAR, "plan": PLAN}) as peer:
        assert {s.name: s.mapping.message for s in peer.topics.sensors}["plan"] == (
            "geometry_msgs/msg/Twist"
        )
        moved: list[int] = []

        def put_a_bucket_ahead_once_it_follows_the_plan() -> None:
            peer.wait_for(lambda: peer.moving() >= 10, "following the plan")
            moved.append(len(peer.commands))
            peer.values["range"] = NEAR

        threading.Thread(target=put_a_bucket_ahead_once_it_follows_the_plan, daemon=True).start()
        Session(config, backend="ros2", duration_s=2.0).run_sync()
        peer.wait_for(lambda: any(w["winner"] == "avoid" for w in peer.winners), "avoid")
    assert moved, "the robot never followed the plan"
    following = [(v, w) for _, v, w in peer.commands[: moved[0]] if (v, w) != (0.0, 0.0)]
    assert following and all(c == pytest.approx(PLAN, abs=1e-9) for c in following)
    spins = [(v, w) for _, v, w in peer.commands[moved[0] :] if (v, w) != (0.0, 0.0)]
    assert spins and all(v == pytest.approx(0.0, abs=1e-9) and w != 0.0 for v, w in spins[-5:])
    # Nobody proposes before the first plan arrives; then the planner, then avoid.
    winners = [w["winner"] for w in peer.winners if w["winner"] is not None]
    assert winners[:2] == ["planner", "avoid"]


def test_the_velocity_command_may_come_stamped() -> None:
    data: Any = planner_robot().model_dump(mode="json")
    data["backend"]["sensors"] = {"plan": {"message": "geometry_msgs/msg/TwistStamped"}}
    config = RobotConfig.model_validate(data)
    with Peer(config, {"range": CLEAR, "plan": PLAN}, settings=config.backend) as peer:  # type: ignore[arg-type]
        Session(config, backend="ros2", duration_s=0.5).run_sync()
        peer.wait_for(lambda: peer.moving() > 0, "a command")
    following = {(v, w) for _, v, w in peer.commands if (v, w) != (0.0, 0.0)}
    assert following and all(c == pytest.approx(PLAN, abs=1e-9) for c in following)
