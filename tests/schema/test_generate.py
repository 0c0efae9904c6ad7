"""Generated arenas: valid and solvable by construction, the same for the same seed."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from conftest import REPO

from subsume.backends.sim.world import World
from subsume.batch.commands import build_plan
from subsume.cli import main
from subsume.core.files import load_arena, load_robot
from subsume.errors import UsageError
from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose, Rock, Wall
from subsume.schema.generate import (
    HOLDOUT_FIRST_SEED,
    arena_problems,
    arena_yaml,
    family_seeds,
    generate_arena,
)

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")
SEEDS = [*range(25), *range(HOLDOUT_FIRST_SEED, HOLDOUT_FIRST_SEED + 5)]


@pytest.mark.parametrize("seed", SEEDS)
def test_every_generated_arena_validates_and_is_solvable(seed: int, tmp_path: Path) -> None:
    arena = generate_arena(seed)
    width, height = arena.size_m
    assert 3.0 <= width <= 5.0 and 3.0 <= height <= 5.0
    assert 3 <= len(arena.lamps) <= 5
    assert 4 <= len(arena.buckets) <= 7
    assert 3 <= len(arena.rocks) <= 6
    assert 0 <= len(arena.walls) <= 2
    assert 0.08 <= arena.ambient <= 0.26
    assert arena_problems(arena) == []
    path = tmp_path / "a.yaml"
    path.write_text(arena_yaml(arena, "test"))
    assert load_arena(path) == arena  # the file says exactly what was generated
    World(arena, ROBOT4.body, ROBOT4.sensors, seed=0)  # the robot fits at the start


def test_the_same_seed_gives_the_same_arena_and_another_seed_another() -> None:
    assert generate_arena(3) == generate_arena(3)
    assert generate_arena(3) != generate_arena(4)


def test_what_is_asked_for_is_what_is_generated() -> None:
    arena = generate_arena(5, size_m=(4.0, 3.5), lamps=4, buckets=5, rocks=3, walls=1, ambient=0.1)
    assert arena.size_m == (4.0, 3.5)
    assert (len(arena.lamps), len(arena.buckets), len(arena.rocks), len(arena.walls)) == (
        4,
        5,
        3,
        1,
    )
    assert arena.ambient == 0.1
    assert arena_problems(arena) == []


def test_too_much_for_the_room_is_a_usage_error() -> None:
    with pytest.raises(UsageError, match="fewer obstacles or a larger room"):
        generate_arena(1, size_m=(3.0, 3.0), buckets=60)


def room(**kw: object) -> ArenaConfig:
    base: dict[str, object] = {
        "name": "t",
        "size_m": (4.0, 4.0),
        "lamps": [Lamp(position_m=(3.0, 3.0))],
        "start": Pose(x_m=1.0, y_m=1.0),
    }
    return ArenaConfig.model_validate({**base, **kw})


def test_the_rules_accept_an_open_room() -> None:
    assert arena_problems(room()) == []


def test_a_gap_the_robot_could_only_just_enter_is_a_problem() -> None:
    # 0.30 m between two rocks: wider than the robot (0.24 m), narrower than passable.
    rocks = [Rock(position_m=(2.0, 1.0), radius_m=0.1), Rock(position_m=(2.5, 1.0), radius_m=0.1)]
    assert arena_problems(room(rocks=rocks)) == ["the gap between rocks.0 and rocks.1 is 0.300 m"]


def test_a_lamp_ringed_by_buckets_is_enclosed() -> None:
    # Eight buckets round the lamp, 0.7 m out, with 0.3-m gaps: closed to a robot that keeps
    # its margin from buckets, open (just) to a bare disc.
    ring = [
        Bucket(
            position_m=(
                2.0 + 0.7 * math.cos(k * math.pi / 4),
                2.0 + 0.7 * math.sin(k * math.pi / 4),
            ),
            radius_m=0.12,
        )
        for k in range(8)
    ]
    problems = arena_problems(room(lamps=[Lamp(position_m=(2.0, 2.0))], buckets=ring))
    assert "lamps.0 is enclosed by buckets" in problems


def test_a_lamp_behind_a_closed_wall_cannot_be_reached() -> None:
    walls = [Wall(from_m=(2.0, 0.0), to_m=(2.0, 4.0))]
    problems = arena_problems(room(walls=walls))
    assert "lamps.0 cannot be reached from the start" in problems


def test_family_seeds_and_their_errors() -> None:
    assert family_seeds("3") == [0, 1, 2]
    assert family_seeds("2@10000") == [10000, 10001]
    for bad in ("0", "x", "3@-1", "2@y"):
        with pytest.raises(UsageError, match="generated:N or generated:N@FIRST"):
            family_seeds(bad)


def test_arena_generate_writes_a_file_that_checks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "room.yaml"
    assert main(["arena", "generate", "--seed", "8", "--lamps", "3", "-o", str(out)]) == 0
    assert out.read_text().startswith("# subsume arena generate --seed 8 --lamps 3\n")
    assert load_arena(out) == generate_arena(8, lamps=3)
    capsys.readouterr()
    assert main(["check", str(out)]) == 0
    assert "ok: arena 'generated-8'" in capsys.readouterr().out


def test_arena_generate_that_cannot_fit_says_so_in_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = main(["arena", "generate", "--seed", "1", "--size-m", "3", "3", "--buckets", "60"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fewer obstacles or a larger room" in err


def test_batch_runs_a_generated_family_as_one_combination() -> None:
    plan = build_plan(
        REPO / "robots" / "robot4.yaml",
        episodes=4,
        duration_s=5.0,
        arenas=[Path("generated:3@20")],
    )
    assert [c.arena for c in plan.combinations] == ["generated:3@20"]
    assert [s.arena for s in plan.specs] == [
        "generated:1@20",
        "generated:1@21",
        "generated:1@22",
        "generated:1@20",
    ]
    assert [s.seed for s in plan.specs] == [0, 1, 2, 3]
    assert ArenaConfig.model_validate(plan.specs[1].arena_data) == generate_arena(21)


def test_batch_rejects_a_malformed_family(capsys: pytest.CaptureFixture[str]) -> None:
    robot = str(REPO / "robots" / "robot4.yaml")
    assert main(["batch", robot, "--episodes", "1", "--arena", "generated:many"]) == 2
    assert "generated:N or generated:N@FIRST" in capsys.readouterr().err
