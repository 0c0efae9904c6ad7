from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from subsume.backends.sim.world import World
from subsume.schema.arena import ArenaConfig, Rock
from subsume.schema.robot import BodyConfig

SIMS = Path(__file__).resolve().parents[2] / "sims"
ARENA_FILES = ["arena.yaml", "cluttered.yaml", "open.yaml"]
BODY = BodyConfig()


def load(name: str) -> ArenaConfig:
    return ArenaConfig.model_validate(yaml.safe_load((SIMS / name).read_text()))


def errors(data: dict[str, Any]) -> list[tuple[tuple[str | int, ...], str]]:
    with pytest.raises(ValidationError) as caught:
        ArenaConfig.model_validate(data)
    return [(tuple(e["loc"]), e["msg"]) for e in caught.value.errors()]


MINIMAL: dict[str, Any] = {"name": "t", "lamps": [{"position_m": [1.0, 1.0]}]}


@pytest.mark.parametrize("name", ARENA_FILES)
def test_every_arena_file_loads_and_validates(name: str) -> None:
    cfg = load(name)
    assert cfg.lamps and cfg.buckets and cfg.rocks


@pytest.mark.parametrize("name", ARENA_FILES)
def test_every_arena_file_spells_out_every_field(name: str) -> None:
    keys = yaml.safe_load((SIMS / name).read_text()).keys()
    assert list(keys) == list(ArenaConfig.model_fields)


def test_the_default_arena_resembles_the_seeds() -> None:
    cfg = load("arena.yaml")
    assert cfg.size_m == (3.0, 3.0)
    assert len(cfg.lamps) >= 4
    assert len(cfg.buckets) >= 5
    assert len(cfg.rocks) >= 3
    assert all(b.height_m > 0.30 for b in cfg.buckets)
    assert all(r.height_m < 0.30 for r in cfg.rocks)
    assert cfg.wall_height_m < 0.30


def test_the_cluttered_arena_has_more_buckets_and_rocks_and_the_open_one_more_room() -> None:
    default, cluttered, open_ = load("arena.yaml"), load("cluttered.yaml"), load("open.yaml")
    assert len(cluttered.buckets) > len(default.buckets)
    assert len(cluttered.rocks) > len(default.rocks)
    assert open_.size_m[0] * open_.size_m[1] > 2 * default.size_m[0] * default.size_m[1]
    assert len(open_.buckets) < len(default.buckets)


def _placed(name: str, seed: int) -> dict[str, Any]:
    return World(load(name), BODY, {}, seed=seed).snapshot()


Grid = np.ndarray[Any, np.dtype[Any]]


def _reachable(snap: dict[str, Any], bucket_margin_m: float) -> tuple[Grid, Grid, Grid]:
    """Cell centres, and which of them the robot's centre reaches from the start without
    touching anything (keeping ``bucket_margin_m`` more from buckets)."""
    width, height = snap["size_m"]
    res = 0.02
    xs, ys = np.meshgrid(
        np.arange(res / 2, width, res), np.arange(res / 2, height, res), indexing="ij"
    )
    r = BODY.radius_m
    free = (xs > r) & (xs < width - r) & (ys > r) & (ys < height - r)
    discs = [(b["position_m"], b["radius_m"] + bucket_margin_m) for b in snap["buckets"]]
    discs += [(lamp["position_m"], lamp["base_radius_m"]) for lamp in snap["lamps"]]
    for rock in snap["rocks"]:
        size = rock.get("size_m")
        discs.append((rock["position_m"], 0.5 * math.hypot(*size) if size else rock["radius_m"]))
    for (x, y), radius in discs:
        free &= np.hypot(xs - x, ys - y) > radius + r
    reached = np.zeros_like(free)
    reached[int(snap["start"]["x_m"] / res), int(snap["start"]["y_m"] / res)] = True
    while True:
        grown = reached.copy()
        grown[1:, :] |= reached[:-1, :]
        grown[:-1, :] |= reached[1:, :]
        grown[:, 1:] |= reached[:, :-1]
        grown[:, :-1] |= reached[:, 1:]
        grown &= free
        if np.array_equal(grown, reached):
            return xs, ys, reached
        reached = grown


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", ARENA_FILES)
def test_every_lamp_can_be_reached_keeping_clear_of_the_buckets(name: str, seed: int) -> None:
    snap = _placed(name, seed)
    xs, ys, reached = _reachable(snap, bucket_margin_m=0.10)
    for lamp in snap["lamps"]:
        x, y = lamp["position_m"]
        near = np.hypot(xs - x, ys - y) < snap["reach_radius_m"] - 0.02
        assert (near & reached).any(), f"lamp at ({x}, {y}) cannot be reached"


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", ARENA_FILES)
def test_the_gaps_between_buckets_are_wider_than_0_6_m(name: str, seed: int) -> None:
    buckets = _placed(name, seed)["buckets"]
    for a, b in itertools.combinations(buckets, 2):
        gap = math.dist(a["position_m"], b["position_m"]) - a["radius_m"] - b["radius_m"]
        assert gap > 0.6


@pytest.mark.parametrize("name", ARENA_FILES)
def test_lamps_stand_well_away_from_buckets(name: str) -> None:
    snap = _placed(name, 0)
    for lamp, bucket in itertools.product(snap["lamps"], snap["buckets"]):
        assert math.dist(lamp["position_m"], bucket["position_m"]) - bucket["radius_m"] > 0.45


def test_defaults_fill_in_a_minimal_arena() -> None:
    cfg = ArenaConfig.model_validate(MINIMAL)
    assert cfg.size_m == (3.0, 3.0)
    assert cfg.wall_height_m == 0.15
    assert cfg.next_lamp == "sequential"
    assert cfg.randomise.positions_m == 0.0
    assert cfg.end_after_bulbs is None


def test_buckets_default_tall_and_rocks_low() -> None:
    cfg = ArenaConfig.model_validate(
        {**MINIMAL, "buckets": [{"position_m": [2, 2]}], "rocks": [{"position_m": [2, 1]}]}
    )
    assert cfg.buckets[0].height_m == 0.40
    assert cfg.buckets[0].radius_m == 0.15
    assert cfg.rocks[0].height_m == 0.06


def test_an_arena_needs_at_least_one_lamp() -> None:
    [(loc, _)] = errors({"name": "t", "lamps": []})
    assert loc == ("lamps",)


def test_a_position_outside_the_arena_is_reported_at_its_own_path() -> None:
    data = {**MINIMAL, "buckets": [{"position_m": [1, 1]}, {"position_m": [3.5, 1]}]}
    [(loc, message)] = errors(data)
    assert loc == ("buckets", 1, "position_m")
    assert "outside the 3 m x 3 m arena" in message


def test_a_start_outside_the_arena_is_refused() -> None:
    [(loc, message)] = errors({**MINIMAL, "start": {"x_m": -1, "y_m": 1}})
    assert loc == ("start",)
    assert "outside" in message


def test_first_lamp_must_name_a_lamp() -> None:
    [(loc, message)] = errors({**MINIMAL, "first_lamp": 1})
    assert loc == ("first_lamp",)
    assert message == "first_lamp is 1 but there are 1 lamps (indices 0 to 0)"


def test_every_problem_is_reported_at_once() -> None:
    data = {**MINIMAL, "first_lamp": 3, "rocks": [{"position_m": [9, 9]}]}
    assert {loc for loc, _ in errors(data)} == {("first_lamp",), ("rocks", 0, "position_m")}


def test_a_lamp_base_as_wide_as_the_reach_radius_is_refused() -> None:
    data = {"name": "t", "lamps": [{"position_m": [1, 1], "base_radius_m": 0.3}]}
    [(loc, message)] = errors(data)
    assert loc == ("lamps", 0, "base_radius_m")
    assert "could never be reached" in message


def test_unknown_keys_are_errors() -> None:
    [(loc, _)] = errors({**MINIMAL, "lamp": []})
    assert loc == ("lamp",)


def test_a_box_rock_needs_a_size_and_a_round_one_must_not_have_one() -> None:
    with pytest.raises(ValidationError, match="size_m"):
        Rock(position_m=(1, 1), shape="box")
    with pytest.raises(ValidationError, match="size_m is only for shape: box"):
        Rock(position_m=(1, 1), size_m=(0.2, 0.1))
    box = Rock(position_m=(1, 1), shape="box", size_m=(0.3, 0.4))
    assert box.footprint_radius_m() == pytest.approx(0.25)


def test_next_lamp_accepts_only_the_known_policies() -> None:
    [(loc, _)] = errors({**MINIMAL, "next_lamp": "brightest"})
    assert loc == ("next_lamp",)
