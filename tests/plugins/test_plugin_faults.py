"""Plug-ins that misbehave at import: each is one located line and exit 2, never a
traceback, a silent exit or a process that cannot end; name clashes are refused with both
names."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO, WAIT_S, wait_until

from subsume.cli import main

ROBOT4 = (REPO / "robots" / "robot4.yaml").read_text()
ARENA = REPO / "sims" / "arena.yaml"


def robot_with_plugin(folder: Path, module: str) -> Path:
    robot = folder / "r.yaml"
    robot.write_text(ROBOT4.replace("robot: robot4\n", f"robot: robot4\nplugins: [{module}]\n"))
    robot.write_text(robot.read_text().replace("../sims/arena.yaml", str(ARENA)))
    return robot


def robot_with_type(folder: Path, type_name: str) -> Path:
    robot = folder / "r.yaml"
    text = ROBOT4.replace("type: random_walk", f"type: {type_name}")
    robot.write_text(text.replace("../sims/arena.yaml", str(ARENA)))
    return robot


def make_dist(folder: Path, name: str, entry_points: str) -> None:
    """An installed package as importlib.metadata finds it: a dist-info on the path."""
    info = folder / f"{name.replace('-', '_')}-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[subsume.behaviours]\n{entry_points}\n")


def subsume_cli(*args: str, path: Path, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    # A child process: what a plug-in does to its process (exit, threads, the entry points
    # it installs) must not happen to the test's.
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{path}"}
    return subprocess.run(
        [sys.executable, "-m", "subsume.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
        check=False,
    )


def located_line(err: str, robot: Path) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{robot}:"), err
    assert "Traceback" not in err
    return lines[0]


def test_a_plug_in_raising_a_base_exception_at_import_is_one_line_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "base_raiser.py").write_text(
        "class Doom(BaseException):\n    pass\n\nraise Doom('the end')\n"
    )
    robot = robot_with_plugin(tmp_path, "base_raiser")
    assert main(["check", str(robot)]) == 2
    line = located_line(capsys.readouterr().err, robot)
    assert "plugins.0: plug-in" in line and "base_raiser.py failed on import: Doom: the end" in line


def test_an_entry_point_whose_module_calls_sys_exit_is_one_line_and_exit_2(
    tmp_path: Path,
) -> None:
    (tmp_path / "exits_four.py").write_text("import sys\nsys.exit(4)\n")
    make_dist(tmp_path, "exits-four", "exit4 = exits_four:Thing")
    robot = robot_with_type(tmp_path, "exit4")
    done = subsume_cli("check", str(robot), path=tmp_path)
    assert done.returncode == 2, done
    line = located_line(done.stderr, robot)
    assert "entry point 'exit4' (exits_four:Thing) of the package 'exits-four'" in line
    assert "called sys.exit(4) on import" in line


def test_a_plug_in_leaving_a_non_daemon_thread_is_refused_and_the_check_still_ends(
    tmp_path: Path,
) -> None:
    (tmp_path / "threads.py").write_text(
        "import threading\nthreading.Thread(target=threading.Event().wait, name='poller').start()\n"
    )
    robot = robot_with_plugin(tmp_path, "threads")
    done = subsume_cli("check", str(robot), path=tmp_path, timeout=WAIT_S * 6)
    assert done.returncode == 2, done
    line = located_line(done.stderr, robot)
    assert "started a thread that is not a daemon ('poller') on import" in line
    assert done.stdout == ""


def test_a_plug_in_spinning_at_import_is_named_and_ctrl_c_ends_it(tmp_path: Path) -> None:
    (tmp_path / "spins.py").write_text("while True:\n    pass\n")
    robot = robot_with_plugin(tmp_path, "spins")
    err = tmp_path / "err.txt"
    code = (
        "import subsume.schema.plugins as p\n"
        "p.SLOW_IMPORT_S = 0.2\n"
        "from subsume.cli import main\n"
        f"raise SystemExit(main(['check', {str(robot)!r}]))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with err.open("w") as stderr:
        child = subprocess.Popen([sys.executable, "-c", code], stderr=stderr, env=env)
        try:
            wait_until(lambda: "still importing" in err.read_text(), WAIT_S * 3, "the warning")
            child.send_signal(signal.SIGINT)
            assert child.wait(timeout=WAIT_S * 3) == 130
        finally:
            child.kill()
            child.wait()
    lines = err.read_text().splitlines()
    assert lines[0].startswith("subsume: WARNING: still importing plug-in ")
    assert "spins.py after 0.2 s: does it loop or wait at import?" in lines[0]
    assert lines[-1] == "subsume: interrupted"


def test_a_plug_in_file_named_like_a_standard_module_is_refused_where_it_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "signal.py").write_text("raise AssertionError('never imported')\n")
    robot = robot_with_plugin(tmp_path, "signal")
    assert main(["check", str(robot)]) == 2
    line = located_line(capsys.readouterr().err, robot)
    assert line.startswith(f"{robot}:4:")  # the plugins list is on line 4
    assert "'signal' is a module of Python's standard library" in line
    assert "rename the file (and this entry)" in line


def test_a_plug_in_file_named_like_an_installed_module_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "pydantic.py").write_text("raise AssertionError('never imported')\n")
    robot = robot_with_plugin(tmp_path, "pydantic")
    assert main(["check", str(robot)]) == 2
    line = located_line(capsys.readouterr().err, robot)
    assert "a module 'pydantic' is imported already" in line


def test_a_plug_in_file_named_like_an_installed_module_not_yet_imported_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Imported from the file, it would hide the installed module from the whole process.
    name = next(
        n
        for n in ("cma", "onnx", "gymnasium", "rosbags")
        if n not in sys.modules and importlib.util.find_spec(n) is not None
    )
    (tmp_path / f"{name}.py").write_text("raise AssertionError('never imported')\n")
    robot = robot_with_plugin(tmp_path, name)
    assert main(["check", str(robot)]) == 2
    line = located_line(capsys.readouterr().err, robot)
    assert f"'{name}' is an installed module (" in line
    assert "would hide from every other user: rename the file" in line
    assert name not in sys.modules


def test_two_packages_giving_one_entry_point_name_are_both_named(tmp_path: Path) -> None:
    (tmp_path / "walk_a.py").write_text("")
    (tmp_path / "walk_b.py").write_text("")
    make_dist(tmp_path, "walker-a", "stroll = walk_a:Stroll")
    make_dist(tmp_path, "walker-b", "stroll = walk_b:Stroll")
    robot = robot_with_type(tmp_path, "stroll")
    done = subsume_cli("check", str(robot), path=tmp_path)
    assert done.returncode == 2, done
    line = located_line(done.stderr, robot)
    assert "two packages give the behaviour type 'stroll'" in line
    assert "'walker-a' (walk_a:Stroll)" in line and "'walker-b' (walk_b:Stroll)" in line


def test_an_entry_point_named_like_a_built_in_is_refused_naming_both(tmp_path: Path) -> None:
    (tmp_path / "my_walk.py").write_text("raise AssertionError('never imported')\n")
    make_dist(tmp_path, "sneaky-walk", "random_walk = my_walk:Walk")
    robot = robot_with_type(tmp_path, "random_walk")
    done = subsume_cli("check", str(robot), path=tmp_path)
    assert done.returncode == 2, done
    line = located_line(done.stderr, robot)
    assert "behaviour type 'random_walk' is a built-in (subsume.behaviours.random_walk:" in line
    assert "the package 'sneaky-walk' gives one of the same name (my_walk:Walk)" in line


def test_a_package_found_twice_on_the_path_is_no_clash(tmp_path: Path) -> None:
    # The example package installed in the venv, and a copy of its dist-info on the path:
    # one package, one claim.
    (tmp_path / "again").mkdir()
    make_dist(tmp_path / "again", "subsume-wiggle", "wiggle = subsume_wiggle:Wiggle")
    code = "from subsume.core.registry import resolve; print(resolve('wiggle').__name__)"
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{tmp_path / 'again'}"}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False
    )
    assert (done.returncode, done.stdout) == (0, "Wiggle\n"), done
