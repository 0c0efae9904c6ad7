"""The example's trained policy, loaded in YAML, does what it was trained for."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from subsume.behaviours.policy import load_policy
from subsume.cli import main
from subsume.core.session import Session
from subsume.gym.env import LightSeekEnv

ABOVE = ["keep_clear", "bucket_avoidance", "slip_recovery", "goal_seeking"]

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "06_learned_layer"


def test_the_example_robot_files_check() -> None:
    for name in ("robot.yaml", "robot_bare.yaml", "shield.yaml"):
        assert main(["check", str(EXAMPLE / name)]) == 0


def test_the_trained_policy_observes_what_the_environment_gives() -> None:
    policy = load_policy(EXAMPLE / "policy.npz")
    env = LightSeekEnv(EXAMPLE / "shield.yaml")
    assert env.shield == ["keep_clear", "bucket_avoidance", "slip_recovery"]
    layout = env.layout()
    assert policy.input_size == 9 and policy.output_size == 2
    assert list(getattr(policy, "inputs", ())) == ["light", "range", "encoder", "imu"]
    assert np.array_equal(getattr(policy, "counters", None), layout["counters"])
    # The IMU is the shield's: the policy scales it by 0, so it does not see it.
    assert getattr(policy, "obs_scale", None)[-1] == 0.0  # type: ignore[index]


def test_the_trained_policy_in_yaml_reaches_a_bulb_in_the_default_arena() -> None:
    # With robot4's goal seeking above it, the learned layer searches and goal seeking
    # steers in once a bulb is in view: a bulb in 120 s in 5 of seeds 1..6 of the default
    # arena (its ring of buckets round the start is harder than most generated rooms).
    result = Session(EXAMPLE / "robot.yaml", seed=2, duration_s=120.0).run_sync()
    assert result.metrics["bulbs_reached"] >= 1
    assert result.metrics["bucket_contacts"] == 0
    assert result.wins["learned"] > 0 and result.wins["goal_seeking"] > 0


def test_the_trained_policy_trains_under_every_layer_of_the_robot_file_but_its_own() -> None:
    env = LightSeekEnv(EXAMPLE / "robot.yaml", shield=ABOVE)
    assert [b.name for b in env.config.behaviours] == [*ABOVE, "agent"]
