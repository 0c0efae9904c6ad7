"""Chatter: found in a trace, noted by ``explain``, warned about by ``check --trace``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from conftest import make_config, run_fake

from subsume.cli import main
from subsume.core.trace import TraceWriter
from subsume.observe.explain import find_chatter, format_summary, summarize
from subsume.observe.trace_data import load_trace
from subsume.schema.robot import RobotConfig

#: 'flicker' wants control for 0.1 s out of every 0.2 s: without commitment, control chatters.
FLICKER = [(round(0.2 * k, 1), "spin_left") for k in range(25)] + [
    (round(0.2 * k + 0.1, 1), None) for k in range(25)
]


def flicker_robot(**steady: Any) -> RobotConfig:
    return make_config(
        [
            {
                "name": "steady",
                "type": "t_scripted",
                "priority": 10,
                "params": {"script": [(0.0, "forward")]},
                **steady,
            },
            {
                "name": "flicker",
                "type": "t_scripted",
                "priority": 20,
                "params": {"script": FLICKER},
            },
        ]
    )


def run_traced(cfg: RobotConfig, path: Path) -> Path:
    run_fake(cfg, 5.0, trace=TraceWriter(path))
    return path


def test_a_layer_that_flickers_makes_control_chatter_and_explain_says_so(tmp_path: Path) -> None:
    data = load_trace(run_traced(flicker_robot(), tmp_path / "t.jsonl"))
    chatter = find_chatter(data)
    assert chatter is not None
    assert chatter.switches == 10 and chatter.pair == ("flicker", "steady")
    [note] = summarize(data).notes
    assert note.startswith("chatter: the winner switched 10 times in one second")
    assert "note: chatter:" in format_summary(summarize(data))


def test_min_hold_on_the_steady_layer_calms_the_chatter(tmp_path: Path) -> None:
    data = load_trace(run_traced(flicker_robot(min_hold_s=0.5), tmp_path / "t.jsonl"))
    chatter = find_chatter(data)
    assert chatter is not None and chatter.switches <= 4
    assert summarize(data).notes == []


def test_check_with_a_trace_warns_about_chatter_at_the_layers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import yaml

    cfg = flicker_robot()
    robot = tmp_path / "flicker.yaml"
    robot.write_text(yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False))
    trace = run_traced(cfg, tmp_path / "t.jsonl")
    assert main(["check", str(robot), "--trace", str(trace)]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "chatters" in line]
    assert len(err) == 2
    assert all(": warning: behaviours." in line for line in err)
    assert main(["check", "--strict", str(robot), "--trace", str(trace)]) == 2
