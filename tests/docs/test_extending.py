"""docs/extending.md runs: its files are written, its commands run, its output is printed.

The same rules as the tutorial's (see test_tutorial.py): a block after ``<!-- file: PATH -->``
is written to PATH, other ``python`` blocks run in order, cheap ``subsume`` commands run, and
an ``<!-- output -->`` block is what the block before it printed.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO
from test_tutorial import commands, is_cheap, normalised, page_blocks

PAGE = REPO / "docs" / "extending.md"
BLOCKS = page_blocks(PAGE)


def test_the_page_shows_a_sensor_kind_a_backend_and_a_mission() -> None:
    files = {b.file for b in BLOCKS if b.file}
    assert {"ext/prox_switch.py", "ext/odometer.py", "ext/laggy.py", "ext/robot.yaml"} <= files


def test_extending_runs_from_top_to_bottom(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    namespace: dict[str, object] = {"__name__": "extending"}
    printed: str | None = None
    ran = compared = 0
    for block in BLOCKS:
        where = f"extending.md:{block.line}"
        if block.file is not None:
            target = tmp_path / block.file
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(block.body, encoding="utf-8")
            importlib.invalidate_caches()
            if block.lang == "python":
                compile(block.body, where, "exec")
            printed = None
        elif block.lang == "python":
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                exec(compile(block.body, where, "exec"), namespace)
            printed = out.getvalue()
            ran += 1
        elif block.lang == "sh":
            printed = ""
            for words in commands(block):
                assert words[0] == "subsume", f"{where}: only subsume commands run here"
                if not is_cheap(words[1:]):
                    continue
                done = subprocess.run(
                    [sys.executable, "-m", "subsume.cli", *words[1:]],
                    capture_output=True,
                    text=True,
                    env=env,
                    timeout=120,
                    check=False,
                )
                assert done.returncode == 0, f"{where}: {' '.join(words)}\n{done.stderr}"
                printed += done.stderr + done.stdout
                ran += 1
        elif block.lang == "text" and block.marker == "output":
            assert printed is not None, f"{where}: an output block after nothing that prints"
            assert normalised(printed) == normalised(block.body), (
                f"{where}: the page shows output that the block above no longer prints;"
                f" it now prints:\n{printed}"
            )
            compared += 1
    assert ran >= 3 and compared >= 1
