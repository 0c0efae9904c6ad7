"""subsume batch --arena TEAM: team episodes on the batch's executors, summarised."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from subsume.cli import main

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"


def test_a_batch_of_team_episodes_summarises_the_team_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = tmp_path / "team.yaml"
    arena.write_text(
        "name: team\nsize_m: [2.0, 2.0]\nlamps: [{position_m: [1.0, 1.0]}]\n"
        f"robots: [{{file: {ROBOT4}, count: 3}}]\n"
    )
    out = tmp_path / "episodes.csv"
    argv = ["batch", "--arena", str(arena), "--episodes", "2", "--duration", "3"]
    assert main([*argv, "--workers", "1", "--json", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["done"] == 2 and summary["failed"] == 0
    assert {"robot_contacts", "every_robot_reached_bulb_s", "all_bulbs_reached"} <= set(
        summary["metrics"]
    )
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert [row["seed"] for row in rows] == ["0", "1"]
    assert all(row["error"] == "" for row in rows)


def test_a_team_batch_takes_one_arena(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["batch", "--arena", "a.yaml", "--arena", "b.yaml", "--episodes", "1"]
    assert main(argv) == 2
    assert "one --arena" in capsys.readouterr().err


def test_a_team_sweep_changes_every_robot_file_and_runs_each_value(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = tmp_path / "team.yaml"
    arena.write_text(
        "name: team\nsize_m: [2.0, 2.0]\nlamps: [{position_m: [1.0, 1.0]}]\n"
        f"robots: [{{file: {ROBOT4}, count: 2}}]\n"
    )
    field = "behaviours.random_walk.params.forward_s"
    argv = ["batch", "--arena", str(arena), "--episodes", "1", "--duration", "2"]
    assert main([*argv, "--workers", "1", "--json", "--sweep", f"{field}=[1,2],[3,4]"]) == 0
    combos = json.loads(capsys.readouterr().out)["combinations"]
    assert [c["overrides"][field] for c in combos] == [[1, 2], [3, 4]]
    assert main([*argv, "--set", "behaviours.nobody.params.x=1"]) == 2
    assert "nobody" in capsys.readouterr().err
