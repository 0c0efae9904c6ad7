"""``subsume timeline`` draws a stretch of a run, PNG or SVG, and refuses an empty stretch."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import make_config, run_fake

from subsume.cli import main
from subsume.core.trace import TraceWriter


@pytest.fixture
def trace(tmp_path: Path) -> Path:
    cfg = make_config(
        [
            {
                "name": "low",
                "type": "t_scripted",
                "priority": 10,
                "params": {"script": [(0.0, "forward")]},
            },
            {
                "name": "high",
                "type": "t_scripted",
                "priority": 20,
                "params": {"script": [(1.0, "spin_left"), (2.0, None)]},
            },
        ]
    )
    path = tmp_path / "t.jsonl"
    run_fake(cfg, 3.0, trace=TraceWriter(path))
    return path


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_timeline_draws_the_iterations_of_the_stretch(
    trace: Path, suffix: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = trace.with_suffix(suffix)
    assert main(["timeline", str(trace), "--start", "0.5", "--end", "2.5", "-o", str(out)]) == 0
    assert capsys.readouterr().out == f"{out}: 40 control iterations drawn\n"
    head = out.read_bytes()[:200]
    assert head.startswith(b"\x89PNG") if suffix == ".png" else b"<svg" in head or b"<?xml" in head


def test_timeline_of_an_empty_stretch_is_a_usage_error(
    trace: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["timeline", str(trace), "--start", "50", "--end", "60"]) == 2
    assert "no control iterations between 50 s and 60 s" in capsys.readouterr().err
