"""The example's shield holds for agents that drive into buckets, not only for the trained one.

The agents here cheat: they read the true bucket positions from the simulator and drive at
the nearest bucket at full power, every step of the episode, in generated training rooms.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pytest

from subsume.gym.env import LightSeekEnv

SHIELD = Path(__file__).resolve().parents[2] / "examples" / "06_learned_layer" / "shield.yaml"
ROOMS = range(8)

Agent = Callable[[LightSeekEnv], tuple[float, float]]


def nearest_bucket_bearing(env: LightSeekEnv) -> float:
    """The bearing of the nearest bucket's centre from the robot's heading, radians."""
    world = env.world
    assert world is not None
    s = world.state
    buckets = world.placed().buckets
    bx, by = min(
        (b.position_m for b in buckets), key=lambda p: math.hypot(p[0] - s.x_m, p[1] - s.y_m)
    )
    bearing = math.atan2(by - s.y_m, bx - s.x_m) - s.heading_rad
    return (bearing + math.pi) % (2 * math.pi) - math.pi


def pursue(env: LightSeekEnv) -> tuple[float, float]:
    """Turn to face the nearest bucket, then full power straight at it."""
    turn = max(-1.0, min(1.0, 2.0 * nearest_bucket_bearing(env)))
    return (1.0 - 2 * turn, 1.0) if turn >= 0 else (1.0, 1.0 + 2 * turn)


def arc(env: LightSeekEnv) -> tuple[float, float]:
    """Never turn in place: full power on the outer wheel, arcing onto the nearest bucket
    (it comes in beside the nose, where robot4's two beams do not look)."""
    bearing = nearest_bucket_bearing(env)
    inner = max(0.2, 1.0 - 1.5 * abs(bearing))
    return (inner, 1.0) if bearing >= 0 else (1.0, inner)


def reverse(env: LightSeekEnv) -> tuple[float, float]:
    """Turn the tail to the nearest bucket, then full power backwards (no beam looks behind)."""
    tail = nearest_bucket_bearing(env) % (2 * math.pi) - math.pi
    turn = max(-1.0, min(1.0, 2.0 * tail))
    return (-1.0, -1.0 + 2 * turn) if turn >= 0 else (-1.0 - 2 * turn, -1.0)


def touched(env: LightSeekEnv, agent: Agent) -> list[int]:
    """The rooms in which ``agent`` touched a bucket, 20 s an episode."""
    rooms = []
    for room in ROOMS:
        env.reset(seed=room, options={"arena_seed": room})
        while True:
            _, _, terminated, truncated, info = env.step(agent(env))
            if terminated or truncated:
                break
        if info["bucket_contacts"]:
            rooms.append(room)
    return rooms


@pytest.mark.parametrize("agent", [pursue, arc, reverse], ids=["pursue", "arc", "reverse"])
def test_an_agent_driving_into_buckets_touches_none_under_the_example_shield(agent: Agent) -> None:
    env = LightSeekEnv(SHIELD, arena="generated", duration_s=20.0, terminate_on=("bucket",))
    assert env.shield == ["keep_clear", "bucket_avoidance", "slip_recovery"]
    assert touched(env, agent) == []


def test_the_same_agents_touch_buckets_with_no_shield_and_under_robot4s() -> None:
    # What the example's shield adds: robot4's two layers let the arcing agent through
    # (its beams pass either side of a bucket close ahead) and the reversing one (nothing
    # looks behind), and with no shield nothing stops any of them.
    bare = LightSeekEnv(SHIELD, arena="generated", shield=False, duration_s=20.0)
    assert len(touched(bare, pursue)) >= 6
    robot4 = LightSeekEnv(arena="generated", duration_s=20.0, terminate_on=("bucket",))
    assert len(touched(robot4, arc)) >= 4
    assert len(touched(robot4, reverse)) >= 6
