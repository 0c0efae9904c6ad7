"""A behaviour that raises: the user sees their own file, line and source line, and with
``-v`` (before or after the subcommand) and in the trace, the whole traceback."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest
from conftest import REPO

from subsume.core.failures import describe_failure

SEEK = """\
from __future__ import annotations

from subsume.behaviours.random_walk import RandomWalk


class Seek(RandomWalk):
    async def run(self) -> None:
        self.propose("forward")
        gain = 0.0
        turn = 1.0 / gain
        self.propose("spin_left" if turn else "forward")
"""


@pytest.fixture
def robot(tmp_path: Path) -> Path:
    (tmp_path / "seek_mod.py").write_text(SEEK)
    text = (REPO / "robots" / "robot4.yaml").read_text()
    assert "type: random_walk" in text
    path = tmp_path / "robot.yaml"
    text = text.replace("type: random_walk", "type: seek_mod:Seek")
    path.write_text(text.replace("../sims/", f"{REPO / 'sims'}/"))
    return path


def subsume(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(cwd), str(REPO)])}
    return subprocess.run(
        [sys.executable, "-m", "subsume.cli", *(str(a) for a in args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_a_failing_behaviour_shows_the_users_file_line_and_source(
    robot: Path, tmp_path: Path
) -> None:
    proc = subsume("run", robot, "--duration", "1", cwd=tmp_path)
    lines = proc.stderr.splitlines()
    i = lines.index(
        "subsume: ERROR: behaviour 'random_walk' failed: ZeroDivisionError: float division by zero"
    )
    assert lines[i + 1] == "  at seek_mod.py:10: turn = 1.0 / gain"
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("where", ["before", "after"])
def test_verbose_shows_the_whole_traceback_before_or_after_the_subcommand(
    robot: Path, tmp_path: Path, where: str
) -> None:
    trace = tmp_path / "run.jsonl"
    args = ["run", robot, "--duration", "1", "--trace", trace]
    proc = subsume(*(["-v", *args] if where == "before" else [*args, "-v"]), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback (most recent call last):" in proc.stderr
    assert 'seek_mod.py", line 10, in run' in proc.stderr
    events = [
        r
        for r in map(json.loads, trace.read_text().splitlines())
        if r.get("kind") == "behaviour_failed"
    ]
    assert len(events) == 1
    assert events[0]["error"] == "ZeroDivisionError: float division by zero"
    assert events[0]["where"].endswith("seek_mod.py:10: turn = 1.0 / gain")
    assert 'seek_mod.py", line 10, in run' in events[0]["traceback"]
    assert events[0]["traceback"].rstrip().endswith("ZeroDivisionError: float division by zero")


def test_the_place_shown_is_the_behaviours_own_line_not_the_frameworks() -> None:
    from subsume.core.behaviour import Behaviour

    class Bad(Behaviour):
        async def run(self) -> None:
            self.propose("no_such_move")

    # The error is raised inside subsume (propose checks the move); the line shown is the
    # behaviour's call.
    try:
        Bad.propose(object.__new__(Bad), "no_such_move")  # type: ignore[arg-type]
    except Exception as exc:
        report = describe_failure(exc, Bad)
    else:
        pytest.fail("propose accepted an unknown move")
    assert report.where is not None
    assert report.where.endswith(
        'Bad.propose(object.__new__(Bad), "no_such_move")  # type: ignore[arg-type]'
    )
    assert "test_failure_reports.py" in report.where


HELPER = """\
def ratio(a: float, b: float) -> float:
    return a / b
"""


def load_helper(tmp_path: Path) -> ModuleType:
    path = tmp_path / "helper_mod.py"
    path.write_text(HELPER)
    spec = importlib.util.spec_from_file_location("helper_mod", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_failure_in_a_helper_is_shown_where_the_behaviour_called_it(tmp_path: Path) -> None:
    helper = load_helper(tmp_path)

    class Steer:
        def turn(self) -> float:
            return helper.ratio(1.0, 0.0)  # the behaviour's line

    try:
        Steer().turn()
    except ZeroDivisionError as exc:
        own, unknown = describe_failure(exc, Steer), describe_failure(exc)
    else:
        pytest.fail("no ZeroDivisionError")
    assert own.where is not None and own.where.endswith(
        "return helper.ratio(1.0, 0.0)  # the behaviour's line"
    )
    # Without the behaviour's type: the deepest line outside subsume and the standard library.
    assert unknown.where is not None and unknown.where.endswith("helper_mod.py:2: return a / b")
    assert unknown.summary == "ZeroDivisionError: float division by zero"


def test_a_failure_inside_the_standard_library_is_shown_at_the_user_s_call() -> None:
    try:
        json.loads("{")  # the user's line
    except ValueError as exc:
        report = describe_failure(exc)
    assert report.where is not None and report.where.endswith('json.loads("{")  # the user\'s line')
    assert report.message() == f"{report.summary}\n  at {report.where}"
    assert report.message(verbose=True).startswith(f"{report.summary}\nTraceback (most recent")
