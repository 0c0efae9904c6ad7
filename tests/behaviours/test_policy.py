"""``type: policy``: a trained policy as a layer, checked against the robot at load."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from subsume.behaviours.policy import MlpPolicy, load_policy, save_mlp
from subsume.cli import main
from subsume.core.files import load_robot
from subsume.core.motor import MotorState
from subsume.core.observer import Observer, RunView
from subsume.core.session import Session
from subsume.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]


def robot_with_policy(tmp_path: Path, policy_file: str, *, shield: bool = True) -> Path:
    """robot4's file with its two lower layers replaced by a policy layer."""
    doc: dict[str, Any] = yaml.safe_load((REPO / "robots/robot4.yaml").read_text())
    layers = [b for b in doc["behaviours"] if shield and b["priority"] >= 30]
    layers.append(
        {
            "name": "learned",
            "type": "policy",
            "priority": 29,
            "inputs": {"light": "light", "range": "range", "encoder": "encoder"},
            "params": {"file": policy_file},
        }
    )
    doc["behaviours"] = layers
    doc["motor"]["duty"] = []
    doc["backend"]["arena"] = str(REPO / "sims/arena.yaml")
    doc.pop("hardware")
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def random_mlp(size: int, seed: int = 0, **layout: Any) -> MlpPolicy:
    rng = np.random.default_rng(seed)
    return MlpPolicy(
        [rng.normal(0, 1, (8, size)), rng.normal(0, 1, (2, 8))],
        [rng.normal(0, 0.5, 8), np.array([0.6, 0.6])],
        **layout,
    )


def test_an_npz_policy_round_trips(tmp_path: Path) -> None:
    mlp = random_mlp(7, inputs=["light", "range", "encoder"])
    save_mlp(mlp, tmp_path / "p.npz")
    again = load_policy(tmp_path / "p.npz")
    obs = np.linspace(0, 1, 7, dtype=np.float32)
    assert again.input_size == 7 and again.output_size == 2
    assert np.array_equal(again.act(obs), mlp.act(obs))


def test_a_policy_file_with_the_wrong_input_size_is_refused_where_it_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    save_mlp(random_mlp(5, inputs=["light", "range"]), tmp_path / "small.npz")
    robot = robot_with_policy(tmp_path, "small.npz")
    with pytest.raises(ConfigError) as caught:
        load_robot(robot)
    (problem,) = caught.value.problems
    line = next(i for i, t in enumerate(robot.read_text().splitlines(), 1) if "small.npz" in t)
    assert problem.startswith(f"{robot}:{line}:")
    assert "behaviours.2.params.file: small.npz takes 5 inputs but the bound sensors give 7" in (
        problem
    )
    assert main(["check", str(robot)]) == 2
    err = capsys.readouterr().err
    assert "small.npz takes 5 inputs" in err and "Traceback" not in err


def test_a_missing_policy_file_is_refused_at_load(tmp_path: Path) -> None:
    robot = robot_with_policy(tmp_path, "nowhere.npz")
    with pytest.raises(ConfigError, match=r"params\.file: no such file"):
        load_robot(robot)


class Poses(Observer):
    def __init__(self) -> None:
        self.rows: list[tuple[str, tuple[float, float]]] = []

    def start(self, run: RunView) -> None:
        self.world = run.backend.world  # type: ignore[attr-defined]

    def iteration(self, now: float, state: MotorState) -> None:
        s = self.world.state
        self.rows.append((state.winner or "none", (s.x_m, s.y_m)))


def test_the_policy_in_yaml_drives_as_the_same_policy_does_as_the_envs_agent(
    tmp_path: Path,
) -> None:
    from subsume.gym.env import LightSeekEnv

    env = LightSeekEnv(terminate_on=())
    mlp = random_mlp(7, seed=3, **env.layout())
    save_mlp(mlp, tmp_path / "p.npz")
    robot = robot_with_policy(tmp_path, "p.npz")
    poses = Poses()
    Session(robot, seed=4, duration_s=20.0, observers=[poses]).run_sync()

    obs, _ = env.reset(seed=4)
    stepped = []
    for _ in range(len(poses.rows) - 1):
        # float64 powers, as the layer proposes them (a float32 action would round them)
        obs, _, _, _, info = env.step(mlp.act(obs))
        s = env._backend.world.state  # type: ignore[union-attr]
        stepped.append((info["winner"], (s.x_m, s.y_m)))
    env.close()
    # Step k was iteration k; its pose is the next iteration's (taken before it moves).
    yaml_run = [
        ("agent" if winner == "learned" else winner, poses.rows[k + 1][1])
        for k, (winner, _) in enumerate(poses.rows[:-1])
    ]
    assert {w for w, _ in stepped} >= {"agent", "bucket_avoidance"}
    assert stepped == yaml_run


def test_an_onnx_policy_gives_what_the_same_network_gives_in_numpy(tmp_path: Path) -> None:
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    mlp = random_mlp(7, seed=5)
    nodes, inits, last = [], [], "obs"
    for k, (w, b) in enumerate(zip(mlp.weights, mlp.biases, strict=True)):
        inits += [
            numpy_helper.from_array(w.T.astype(np.float32), f"W{k}"),
            numpy_helper.from_array(b.astype(np.float32), f"b{k}"),
        ]
        nodes += [
            helper.make_node("MatMul", [last, f"W{k}"], [f"m{k}"]),
            helper.make_node("Add", [f"m{k}", f"b{k}"], [f"a{k}"]),
            helper.make_node("Tanh", [f"a{k}"], [f"h{k}"]),
        ]
        last = f"h{k}"
    graph = helper.make_graph(
        nodes,
        "policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, 7])],
        [helper.make_tensor_value_info(last, TensorProto.FLOAT, [1, 2])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    onnx.save(model, str(tmp_path / "p.onnx"))
    loaded = load_policy(tmp_path / "p.onnx")
    obs = np.linspace(-1, 1, 7, dtype=np.float32)
    assert loaded.input_size == 7 and loaded.output_size == 2
    assert np.allclose(loaded.act(obs), mlp.act(obs), atol=1e-5)
    robot = robot_with_policy(tmp_path, "p.onnx")
    result = Session(robot, seed=1, duration_s=5.0).run_sync()
    assert result.wins["learned"] > 0 and not result.failures
