"""Plots draw the arena's tape, so a line follower's course shows under its path."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from conftest import REPO

from subsume.cli import main
from subsume.core.files import load_arena
from subsume.observe.plot import draw_arena
from subsume.observe.trace_data import load_trace


def test_the_course_tape_is_drawn_through_its_points(tmp_path: Path) -> None:
    trace = tmp_path / "lf.jsonl"
    robot = str(REPO / "robots" / "linefollower.yaml")
    assert main(["run", robot, "--duration", "1", "--trace", str(trace)]) == 0
    fig, ax = plt.subplots()
    try:
        draw_arena(ax, load_trace(trace).arena)
        [line] = [a for a in ax.get_lines() if a.get_gid() == "tape"]
        tape = load_arena(REPO / "sims" / "course.yaml").tape[0]
        assert list(zip(line.get_xdata(), line.get_ydata(), strict=True)) == tape.points_m
    finally:
        plt.close(fig)


def test_an_arena_without_tape_draws_none(tmp_path: Path) -> None:
    trace = tmp_path / "r4.jsonl"
    assert (
        main(
            ["run", str(REPO / "robots" / "robot4.yaml"), "--duration", "1", "--trace", str(trace)]
        )
        == 0
    )
    fig, ax = plt.subplots()
    try:
        draw_arena(ax, load_trace(trace).arena)
        assert not [a for a in ax.get_lines() if a.get_gid() == "tape"]
    finally:
        plt.close(fig)
