"""The example's trained policy, loaded in YAML, does what it was trained for."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from subsume.behaviours.policy import load_policy
from subsume.cli import main
from subsume.core.session import Session
from subsume.gym.env import LightSeekEnv

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "06_learned_layer"


def test_the_example_robot_files_check() -> None:
    assert main(["check", str(EXAMPLE / "robot.yaml")]) == 0
    assert main(["check", str(EXAMPLE / "robot_bare.yaml")]) == 0


def test_the_trained_policy_observes_what_the_environment_gives() -> None:
    policy = load_policy(EXAMPLE / "policy.npz")
    layout = LightSeekEnv().layout()
    assert policy.input_size == 7 and policy.output_size == 2
    assert list(getattr(policy, "inputs", ())) == ["light", "range", "encoder"]
    assert np.array_equal(getattr(policy, "counters", None), layout["counters"])


def test_the_trained_policy_in_yaml_reaches_a_bulb_in_the_default_arena() -> None:
    result = Session(EXAMPLE / "robot.yaml", seed=1, duration_s=120.0).run_sync()
    assert result.metrics["bulbs_reached"] >= 1
    assert result.metrics["bucket_contacts"] == 0
    assert result.wins["learned"] > result.wins["bucket_avoidance"]
