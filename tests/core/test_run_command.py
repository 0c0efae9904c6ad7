"""``subsume run``: ``--set`` with batch's grammar and checks, and ``--duration inf``."""

from __future__ import annotations

import contextlib
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO, params_line

from subsume.cli import build_parser, main

ROBOT4 = str(REPO / "robots" / "robot4.yaml")


def run_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, object]:
    assert main(["run", ROBOT4, "--duration", "5", "--json", *args]) == 0
    out: dict[str, object] = json.loads(capsys.readouterr().out)
    return out


def test_set_changes_a_field_for_this_run(capsys: pytest.CaptureFixture[str]) -> None:
    plain = run_json(capsys)
    changed = run_json(capsys, "--set", "behaviours.goal_seeking.enabled=false")
    assert plain["control_share"]["goal_seeking"] > 0  # type: ignore[index]
    assert "goal_seeking" not in changed["control_share"]  # type: ignore[operator]


GOAL_PARAMS_LINE = params_line(Path(ROBOT4), "goal_seeking")


@pytest.mark.parametrize(
    ("option", "expected"),
    [
        (
            "behaviours.goal_seeking.params.ambiant=0.2",
            "--set behaviours.goal_seeking.params.ambiant=0.2: "
            f"{ROBOT4}:{GOAL_PARAMS_LINE}:5: behaviours.2.params.ambiant: unknown param for"
            " behaviour type"
            " 'light_seek'; did you mean 'ambient'?",
        ),
        ("body.radius_m", "subsume: --set body.radius_m: expected FIELD.PATH=VALUE"),
    ],
)
def test_a_bad_set_is_a_one_line_error_before_the_run(
    capsys: pytest.CaptureFixture[str], option: str, expected: str
) -> None:
    assert main(["run", ROBOT4, "--set", option]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip() == expected


def test_duration_inf_runs_until_stopped_where_the_clock_paces_the_run(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = build_parser().parse_args(["run", ROBOT4, "--duration", "inf"])
    assert args.duration == math.inf
    # A simulation not paced to the clock would run for ever as fast as it can.
    assert main(["run", ROBOT4, "--duration", "inf"]) == 2
    assert "--duration inf runs until stopped" in capsys.readouterr().err


def test_a_paced_run_with_duration_inf_goes_on_until_ctrl_c(tmp_path: Path) -> None:
    trace = tmp_path / "run.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "run", ROBOT4, "--duration", "inf", "--realtime",
         "--trace", str(trace)],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        # Running: its first iterations reached the trace (which writes 100 lines at a time).
        while _iterations(trace) == 0 and proc.poll() is None and time.monotonic() < deadline:
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=0.05)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "stopped by sigint" in out


def _iterations(trace: Path) -> int:
    try:
        return sum(1 for line in trace.read_text().splitlines() if '"type":"it"' in line)
    except FileNotFoundError:
        return 0


def _every_help() -> dict[str, str]:
    """The --help text of the command and of every subcommand (and theirs)."""
    import argparse

    out: dict[str, str] = {}
    todo = [build_parser()]
    while todo:
        parser = todo.pop()
        out[parser.prog] = parser.format_help()
        for action in parser._actions:  # argparse has no public walk over its subcommands
            if isinstance(action, argparse._SubParsersAction):
                todo.extend(action.choices.values())
    return out


def test_help_texts_are_plain_text_not_markup() -> None:
    helps = _every_help()
    assert {"subsume", "subsume run", "subsume batch", "subsume arena generate"} <= set(helps)
    for prog, text in helps.items():
        for markup in ("``", ":class:", ":func:", ":meth:", ":mod:"):
            assert markup not in text, f"{prog} --help shows {markup!r}"
    top = helps["subsume"]
    assert "subsume run robots/robot4.yaml" in top and "Exit status" in top


def test_run_backend_help_says_what_it_replaces() -> None:
    text = " ".join(_every_help()["subsume run"].split())
    assert "--backend NAME use this backend instead of the robot file's backend: type" in text
