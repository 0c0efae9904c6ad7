"""docs/extending.md runs: its files are written, its commands run, its output is printed.

The same rules as the tutorial's (see test_tutorial.py): a block after ``<!-- file: PATH -->``
is written to PATH, other ``python`` blocks run in order, cheap ``subsume`` commands run, and
an ``<!-- output -->`` block is what the block before it printed.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from conftest import REPO
from test_tutorial import page_blocks, run_page

PAGE = REPO / "docs" / "extending.md"
BLOCKS = page_blocks(PAGE)


def test_the_page_shows_a_sensor_kind_a_backend_and_a_mission() -> None:
    files = {b.file for b in BLOCKS if b.file}
    assert {"ext/prox_switch.py", "ext/odometer.py", "ext/laggy.py", "ext/robot.yaml"} <= files


def test_extending_runs_from_top_to_bottom(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    ran, compared = run_page(BLOCKS, "extending.md", tmp_path, env)
    assert ran >= 3 and compared >= 1
