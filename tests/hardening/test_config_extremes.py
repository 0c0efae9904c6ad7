"""Extreme numbers in every numeric field of every shipped robot and arena file.

Each number of ``robots/*.yaml`` and ``sims/*.yaml`` is replaced, one at a time, by 0, a
denormal (1e-320), a huge value (1e308), -1, infinity and NaN. The contract: ``subsume
check`` exits 2 with located lines, or it exits 0 and a short ``subsume run`` of the file
succeeds. What ``check`` accepts, ``run`` can run.

The runs go to a child process (``extremes_runner.py``), so that a case that aborts the
interpreter (chipmunk asserts on a non-finite mass) is found and named instead of taking
the test session with it.
"""

from __future__ import annotations

import json
import re
import selectors
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from subsume.cli import main

REPO = Path(__file__).resolve().parents[2]
SHIPPED = sorted((REPO / "robots").glob("*.yaml")) + sorted((REPO / "sims").glob("*.yaml"))
EXTREMES = ["0", "1e-320", "1.0e+308", "-1", ".inf", ".nan"]
LOCATED = re.compile(r"^(?P<file>[^:]+):(?P<line>\d+):(?P<col>\d+): \S+: .+$")
NUMBER_TAGS = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
#: Wall-clock seconds one run may take in the child before it counts as hung.
RUN_LIMIT_S = 60.0


@dataclass(frozen=True)
class Case:
    source: Path
    line: int
    col: int
    original: str
    value: str

    @property
    def label(self) -> str:
        rel = self.source.relative_to(REPO)
        return f"{rel}:{self.line}:{self.col}: {self.original} -> {self.value}"


def numbers(text: str) -> list[tuple[int, int, yaml.ScalarNode]]:
    """Every plain numeric scalar of a YAML text, with its start and end offsets."""
    found: list[tuple[int, int, yaml.ScalarNode]] = []

    def walk(node: yaml.Node) -> None:
        if isinstance(node, yaml.ScalarNode):
            if node.tag in NUMBER_TAGS and node.style is None:
                found.append((node.start_mark.index, node.end_mark.index, node))
        elif isinstance(node, yaml.SequenceNode):
            for item in node.value:
                walk(item)
        elif isinstance(node, yaml.MappingNode):
            for _, value in node.value:
                walk(value)

    root = yaml.compose(text, Loader=yaml.SafeLoader)
    assert root is not None
    walk(root)
    return found


def all_cases() -> list[tuple[Case, str]]:
    cases = []
    for source in SHIPPED:
        text = source.read_text()
        for start, end, node in numbers(text):
            for value in EXTREMES:
                if value == node.value:
                    continue
                mutant = text[:start] + value + text[end:]
                line, col = node.start_mark.line + 1, node.start_mark.column + 1
                cases.append((Case(source, line, col, node.value, value), mutant))
    return cases


def place(case: Case, mutant: str, folder: Path) -> Path:
    """Write the mutant where its relative references (../sims/arena.yaml) still resolve."""
    path = folder / case.source.parent.name / case.source.name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(mutant)
    return path


def run_argv(case: Case, path: Path) -> list[str]:
    if case.source.parent.name == "robots":
        arena = yaml.safe_load(case.source.read_text())["backend"]["arena"]
        arena_path = str((case.source.parent / arena).resolve())
        return ["run", str(path), "--arena", arena_path, "--duration", "2", "--seed", "1"]
    robot = str(REPO / "robots" / "robot4.yaml")
    return ["run", robot, "--arena", str(path), "--duration", "2", "--seed", "1"]


def run_all(argvs: list[list[str]], tmp_path: Path) -> dict[int, tuple[int | None, str]]:
    """Each argv in the child; a case that kills or hangs the child gets (None, why)."""
    cases_file = tmp_path / "cases.json"
    cases_file.write_text(json.dumps(argvs))
    runner = Path(__file__).with_name("extremes_runner.py")
    outcomes: dict[int, tuple[int | None, str]] = {}
    first = 0
    while first < len(argvs):
        proc = subprocess.Popen(
            [sys.executable, str(runner), str(cases_file), str(first)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
        )
        assert proc.stdout is not None
        started = first
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        while True:
            if not sel.select(timeout=RUN_LIMIT_S):
                proc.kill()
                outcomes[started] = (None, f"no outcome within {RUN_LIMIT_S:g} s (hung)")
                break
            line = proc.stdout.readline()
            if not line:
                proc.wait()
                if started < len(argvs) and started not in outcomes:
                    outcomes[started] = (None, f"the process died (status {proc.returncode})")
                break
            rec = json.loads(line)
            if "started" in rec:
                started = rec["case"]
            else:
                outcomes[rec["case"]] = (rec["code"], rec["err"])
        proc.communicate()
        sel.close()
        first = max(outcomes) + 1 if outcomes else len(argvs)
    return outcomes


@pytest.mark.timeout(1800)
def test_check_refuses_an_extreme_number_with_a_location_or_run_runs_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    accepted: list[tuple[Case, Path]] = []
    broken: list[str] = []
    for n, (case, mutant) in enumerate(all_cases()):
        path = place(case, mutant, tmp_path / f"m{n}")
        capsys.readouterr()
        code = main(["check", str(path)])
        err = capsys.readouterr().err
        if code == 0:
            accepted.append((case, path))
        elif code != 2:
            broken.append(f"{case.label}: check exited {code}: {err.strip()[-300:]}")
        else:
            lines = err.splitlines()
            bad = [ln for ln in lines if not (m := LOCATED.match(ln)) or m["file"] != str(path)]
            if not lines or bad:
                broken.append(f"{case.label}: check's message is not located: {err!r}")
    outcomes = run_all([run_argv(case, path) for case, path in accepted], tmp_path)
    for i, (case, _) in enumerate(accepted):
        code, err = outcomes.get(i, (None, "never ran"))
        if code != 0:
            broken.append(f"{case.label}: check accepted it, run gave {code}: {err.strip()[-300:]}")
    assert broken == [], "\n".join(broken)


def test_every_shipped_file_has_numbers_to_mutate() -> None:
    for source in SHIPPED:
        assert numbers(source.read_text()), source


def test_a_case_that_kills_the_child_is_named_and_the_rest_still_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    robot = REPO / "robots" / "robot4.yaml"
    ok = ["check", str(robot)]
    # A behaviour module that ends the process on import, as chipmunk's abort() would.
    (tmp_path / "killer.py").write_text("import os\nos._exit(134)\n")
    killer = tmp_path / "robot.yaml"
    killer.write_text(robot.read_text().replace("type: random_walk", "type: 'killer:X'"))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    outcomes = run_all([ok, ["check", str(killer)], ok], tmp_path)
    assert outcomes[0][0] == 0
    assert outcomes[1] == (None, "the process died (status 134)")
    assert outcomes[2][0] == 0
