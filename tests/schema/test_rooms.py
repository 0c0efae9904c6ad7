"""Room classes: every class makes valid, solvable rooms of its own shape, the same per seed,
and what it calls a passage the robot's body fits through in the simulator."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from conftest import REPO

from subsume.backends.sim.arena import ArenaSpace
from subsume.cli import main
from subsume.core.files import load_arena, load_robot
from subsume.errors import UsageError
from subsume.schema.arena import ArenaConfig
from subsume.schema.generate import (
    CLOSED_MARGIN_M,
    PASS_MARGIN_M,
    ROBOT_RADIUS_M,
    arena_problems,
    generate_arena,
)
from subsume.schema.rooms import ROOM_CLASSES, generate_room

SEEDS = range(6)
PASSABLE = 2 * ROBOT_RADIUS_M + PASS_MARGIN_M
ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")


@pytest.mark.parametrize("room_class", sorted(ROOM_CLASSES))
def test_every_class_makes_rooms_that_obey_the_rules_and_repeat_per_seed(room_class: str) -> None:
    rooms = [generate_room(room_class, seed) for seed in SEEDS]
    for seed, arena in zip(SEEDS, rooms, strict=True):
        assert arena_problems(arena) == [], (room_class, seed)
        assert generate_room(room_class, seed) == arena
    # Different seeds, different rooms.
    assert len({r.model_dump_json(exclude={"name", "description"}) for r in rooms}) == len(rooms)


def test_open_rooms_are_the_open_generator_itself() -> None:
    assert generate_room("open", 12) == generate_arena(12)


def test_an_unknown_class_names_the_classes() -> None:
    with pytest.raises(UsageError, match=r"no room class 'cave' \(classes: open, rooms, "):
        generate_room("cave", 1)


def fits(arena: ArenaConfig, xy: tuple[float, float]) -> bool:
    """The robot4 body, put down at ``xy`` in the simulator's arena, touches nothing."""
    space = ArenaSpace(arena, ROBOT4.body, seed=0)
    space.robot.position = xy
    space.space.reindex_shapes_for_body(space.robot)
    return not [h for h in space.space.shape_query(space.robot_shape) if h.shape is not None]


def doorways(arena: ArenaConfig) -> list[tuple[float, float, float]]:
    """The gaps of the dividing walls: (x, y of the gap's middle, width)."""
    out = []
    for a, b in itertools.pairwise(sorted(arena.walls, key=lambda w: (w.from_m[0], w.from_m[1]))):
        if a.from_m[0] == b.from_m[0]:
            low, high = a.to_m[1], b.from_m[1]
            width = high - low - 0.5 * (a.thickness_m + b.thickness_m)
            out.append((a.from_m[0], 0.5 * (low + high), width))
    return out


@pytest.mark.parametrize("seed", SEEDS)
def test_rooms_are_joined_by_one_doorway_in_each_wall_that_the_body_fits_through(seed: int) -> None:
    arena = generate_room("rooms", seed)
    doors = doorways(arena)
    assert doors, "a house of rooms has a doorway in each dividing wall"
    assert len(doors) == len(arena.walls) // 2
    for x, y, width in doors:
        assert width >= PASSABLE
        assert fits(arena, (x, y))
    # The start is in the first room; a lamp is in the last.
    first_wall = min(x for x, _, _ in doors)
    last_wall = max(x for x, _, _ in doors)
    assert arena.start.x_m < first_wall
    assert any(lamp.position_m[0] > last_wall for lamp in arena.lamps)


@pytest.mark.parametrize(("room_class", "turns"), [("corridor_l", 1), ("corridor_u", 2)])
@pytest.mark.parametrize("seed", SEEDS)
def test_a_corridor_is_wide_enough_for_the_body_and_leads_from_the_start_to_a_lamp(
    room_class: str, turns: int, seed: int
) -> None:
    arena = generate_room(room_class, seed)
    assert len(arena.walls) == 1 + turns
    bottom = arena.walls[0]
    width = bottom.from_m[1] - 0.5 * bottom.thickness_m  # from the south wall
    assert width >= PASSABLE
    assert arena.start.y_m < bottom.from_m[1]  # the start is in the first leg
    far_leg = arena.walls[-1]
    if turns == 1:  # the lamps are in the second leg, east of its wall
        assert all(lamp.position_m[0] > far_leg.from_m[0] for lamp in arena.lamps)
    else:  # a lamp at the end of the third leg, north of its wall
        assert any(lamp.position_m[1] > far_leg.from_m[1] for lamp in arena.lamps)
    # The body fits anywhere across the first leg's middle.
    assert fits(arena, (arena.size_m[0] / 2, width / 2))


@pytest.mark.parametrize("seed", SEEDS)
def test_a_ring_of_buckets_has_one_gap_the_body_fits_through_and_the_rest_closed(
    seed: int,
) -> None:
    arena = generate_room("ring", seed)
    lamp, *others = arena.lamps
    assert len(others) in (1, 2)
    lx, ly = lamp.position_m
    ring = [b for b in arena.buckets if math.dist(b.position_m, lamp.position_m) < 1.0]
    ring.sort(key=lambda b: math.atan2(b.position_m[1] - ly, b.position_m[0] - lx))
    gaps = [
        (math.dist(a.position_m, b.position_m) - a.radius_m - b.radius_m, a, b)
        for a, b in zip(ring, ring[1:] + ring[:1], strict=True)
    ]
    passable = [g for g in gaps if g[0] >= PASSABLE]
    closed = [g for g in gaps if g[0] <= 2 * ROBOT_RADIUS_M - CLOSED_MARGIN_M]
    assert len(passable) == 1 and len(closed) == len(gaps) - 1
    width, a, b = passable[0]
    assert 0.5 <= width <= 0.9 + 1e-3
    middle = ((a.position_m[0] + b.position_m[0]) / 2, (a.position_m[1] + b.position_m[1]) / 2)
    assert fits(arena, middle)
    assert not fits(
        arena,
        (
            middle[0] + 0.6 * (a.position_m[0] - middle[0]),
            middle[1] + 0.6 * (a.position_m[1] - middle[1]),
        ),
    )


@pytest.mark.parametrize("seed", SEEDS)
def test_large_rooms_put_their_lamps_far_from_the_start(seed: int) -> None:
    arena = generate_room("large", seed)
    assert min(arena.size_m) >= 5.0
    start = (arena.start.x_m, arena.start.y_m)
    assert all(math.dist(start, lamp.position_m) > 2.5 for lamp in arena.lamps)
    assert all(0.5 <= lamp.power <= 1.0 for lamp in arena.lamps)


def test_dim_rooms_have_dim_lamps_in_bright_rooms() -> None:
    for seed in SEEDS:
        arena = generate_room("dim", seed)
        assert all(0.35 <= lamp.power <= 0.7 for lamp in arena.lamps)
        assert arena.ambient >= 0.18


@pytest.mark.parametrize("seed", SEEDS)
def test_a_grid_room_has_passable_lanes_between_its_buckets(seed: int) -> None:
    arena = generate_room("grid", seed)
    xs = sorted({b.position_m[0] for b in arena.buckets})
    pitch = xs[1] - xs[0]
    radius = arena.buckets[0].radius_m
    assert pitch - 2 * radius >= PASSABLE
    assert fits(arena, (xs[0] + pitch / 2, arena.buckets[0].position_m[1]))


def test_arena_generate_writes_a_room_of_a_class(tmp_path: Path) -> None:
    out = tmp_path / "ring.yaml"
    assert main(["arena", "generate", "--seed", "4", "--class", "ring", "-o", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# subsume arena generate --seed 4 --class ring\n")
    assert load_arena(out) == generate_room("ring", 4).model_copy(
        update={"name": "generated-ring-4"}
    )


def test_arena_generate_refuses_counts_for_a_class_and_an_unknown_class(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["arena", "generate", "--seed", "1", "--class", "grid", "--lamps", "2"]) == 2
    assert capsys.readouterr().err.strip() == (
        "subsume: --lamps is for open rooms: a --class grid room is drawn whole"
    )
    assert main(["arena", "generate", "--seed", "1", "--class", "cave"]) == 2
    assert "no room class 'cave'" in capsys.readouterr().err


def test_batch_runs_a_family_of_one_class(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.csv"
    args = ["batch", str(REPO / "robots" / "robot4.yaml"), "--arena", "generated:corridor_l:2@50"]
    assert (
        main([*args, "--episodes", "2", "--duration", "5", "--workers", "1", "--out", str(out)])
        == 0
    )
    rows = out.read_text().splitlines()
    assert len(rows) == 3
    assert "generated:corridor_l:1@50" in rows[1] and "generated:corridor_l:1@51" in rows[2]
