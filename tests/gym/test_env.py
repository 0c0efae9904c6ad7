"""The Gymnasium environment: the API contract, determinism, vector envs and the shield."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import subsume.gym
from subsume.errors import UsageError
from subsume.gym.env import LightSeekEnv

REPO = Path(__file__).resolve().parents[2]
FORWARD = np.array([0.8, 0.8], dtype=np.float32)


def episode(env: gymnasium.Env, seed: int, steps: int) -> list[tuple[bytes, float, str, int]]:
    """``steps`` steps of seeded random actions: each observation's bytes, reward, winner."""
    actions = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = [(obs.tobytes(), 0.0, "", 0)]
    for _ in range(steps):
        action = actions.uniform(-1, 1, 2).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        out.append((obs.tobytes(), float(reward), info["winner"], info["bucket_contacts"]))
        if terminated or truncated:
            break
    return out


def test_make_gives_robot4_in_its_default_arena_with_the_shield_on() -> None:
    env = gymnasium.make(subsume.gym.ENV_ID)
    inner = env.unwrapped
    assert isinstance(inner, LightSeekEnv)
    assert inner.robot_file.name == "robot4.yaml"
    assert inner._arena is not None and inner._arena.name == "seed"
    assert inner.shield == ["bucket_avoidance", "slip_recovery"]
    assert [b.name for b in inner.config.behaviours] == [
        "bucket_avoidance",
        "slip_recovery",
        "agent",
    ]
    assert env.observation_space.shape == (7,)
    env.close()


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"actions": "moves", "shield": False},
        {"arena": "generated", "shield": ["slip_recovery"]},
        {"robot": str(REPO / "examples" / "06_learned_layer" / "shield.yaml")},
    ],
)
def test_the_env_checker_finds_nothing_to_warn_about(kwargs: dict[str, object]) -> None:
    env = gymnasium.make(subsume.gym.ENV_ID, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("robot", [None, REPO / "examples" / "06_learned_layer" / "shield.yaml"])
def test_the_same_seed_gives_bit_identical_episodes(robot: Path | None) -> None:
    env = LightSeekEnv(robot)
    first = episode(env, 7, 300)
    again = episode(env, 7, 300)
    other = episode(env, 8, 300)
    env.close()
    assert len(first) > 100
    assert first == again
    assert first != other


def test_an_unseeded_reset_draws_its_run_from_the_env_seed() -> None:
    a, b = LightSeekEnv(), LightSeekEnv()
    a.reset(seed=5)
    b.reset(seed=5)
    obs_a, _ = a.reset()
    obs_b, _ = b.reset()
    runs = [[x.step(FORWARD)[0].tobytes() for _ in range(40)] for x in (a, b)]
    assert obs_a.tobytes() == obs_b.tobytes() and runs[0] == runs[1]
    a.close()
    b.close()


def test_the_shield_overrides_an_agent_that_drives_at_a_bucket() -> None:
    # From the default start, straight ahead (north) runs into a bucket within 4 s.
    shielded = LightSeekEnv(terminate_on=("bucket",))
    shielded.reset(seed=3)
    winners = []
    sent = set()
    for _ in range(200):
        _, _, terminated, _, info = shielded.step(FORWARD)
        winners.append((info["winner"], info["shielded"]))
        assert not terminated and info["bucket_contacts"] == 0
        assert shielded._backend is not None
        sent.add((info["winner"], shielded._backend.last_motors))
    shielded.close()
    assert ("bucket_avoidance", True) in winners
    assert winners[0] == ("agent", False)
    # What reached the motors was the shield's spin, not the agent's drive forward.
    overridden = {powers for winner, powers in sent if winner == "bucket_avoidance"}
    assert overridden and overridden <= {(-0.6, 0.6), (0.6, -0.6)}
    assert {powers for winner, powers in sent if winner == "agent"} == {(float(FORWARD[0]),) * 2}

    bare = LightSeekEnv(shield=False, terminate_on=("bucket",))
    bare.reset(seed=3)
    for _ in range(200):
        _, reward, terminated, _, info = bare.step(FORWARD)
        assert info["winner"] == "agent"
        if terminated:
            break
    bare.close()
    assert terminated and info["bucket_contacts"] == 1 and float(reward) < 0


def test_a_shield_names_layers_of_the_robot_file() -> None:
    env = LightSeekEnv(shield=["slip_recovery"])
    assert [b.name for b in env.config.behaviours] == ["slip_recovery", "agent"]
    with pytest.raises(UsageError, match="no layer 'bucket_avoidence'"):
        LightSeekEnv(shield=["bucket_avoidence"])


def test_a_discrete_action_drives_the_named_move() -> None:
    env = LightSeekEnv(actions="moves", shield=False)
    env.reset(seed=1)
    spin = env.moves.index("spin_left")
    for _ in range(10):
        _, _, _, _, info = env.step(spin)
    backend = env._backend
    assert backend is not None and backend.last_motors == (-0.6, 0.6)
    assert info["winner"] == "agent"
    env.close()


def test_generated_rooms_come_from_the_training_seeds_unless_one_is_given() -> None:
    env = LightSeekEnv(arena="generated")
    _, info = env.reset(seed=2)
    assert 0 <= info["arena_seed"] < 10_000
    _, info = env.reset(seed=2, options={"arena_seed": 10_003})
    assert info["arena_seed"] == 10_003
    env.close()


def test_an_episode_is_truncated_at_its_duration() -> None:
    env = LightSeekEnv(duration_s=1.0, terminate_on=())
    env.reset(seed=1)
    ends = [env.step(np.zeros(2, dtype=np.float32))[3] for _ in range(20)]
    assert ends == [False] * 19 + [True]
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(np.zeros(2, dtype=np.float32))
    env.close()


VECTORS = [gymnasium.vector.SyncVectorEnv, gymnasium.vector.AsyncVectorEnv]


@pytest.mark.parametrize("vector", VECTORS)
def test_a_vector_env_runs_the_same_episodes_as_single_envs(vector: type) -> None:
    envs = vector([lambda: LightSeekEnv() for _ in range(2)])
    obs, _ = envs.reset(seed=[11, 12])
    seen = [obs]
    for _ in range(30):
        obs, _, _, _, info = envs.step(np.stack([FORWARD, -FORWARD]))
        seen.append(obs)
    envs.close()
    for i, (seed, action) in enumerate(((11, FORWARD), (12, -FORWARD))):
        single = LightSeekEnv()
        alone = [single.reset(seed=seed)[0]] + [single.step(action)[0] for _ in range(30)]
        single.close()
        assert all(np.array_equal(a, s[i]) for a, s in zip(alone, seen, strict=True))
    assert set(info["winner"]) <= {"agent", "bucket_avoidance", "slip_recovery"}


def test_the_startup_hook_makes_the_plain_id_work_without_importing_subsume_gym() -> None:
    # What site.py does with the installed .pth file at start-up.
    code = (
        "import site, sys; site.addsitedir(sys.argv[1]);"
        "assert 'subsume.gym' not in sys.modules;"
        "import gymnasium; env = gymnasium.make('subsume/LightSeek-v0');"
        "print(type(env.unwrapped).__name__)"
    )
    site_dir = REPO / "subsume" / "gym" / "_site"
    done = subprocess.run(
        [sys.executable, "-W", "error", "-c", code, str(site_dir)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "LightSeekEnv"


def test_the_wheel_installs_the_startup_hook_in_site_packages_itself() -> None:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    forced = project["tool"]["hatch"]["build"]["targets"]["wheel"]["force-include"]
    assert forced == {
        "subsume/gym/_site/subsume-gym.pth": "subsume-gym.pth",
        "subsume/gym/_site/_subsume_gym_hook.py": "_subsume_gym_hook.py",
    }
    pth = (REPO / "subsume/gym/_site/subsume-gym.pth").read_text()
    assert pth == "import _subsume_gym_hook\n"
