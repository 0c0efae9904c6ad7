"""Traces for the observe tests: short seeded runs, made once per test module.

Not a conftest: test modules import what they need (``from conftest_data import ...``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from subsume.cli import main

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"
#: Seed 3 for 30 s: every robot4 behaviour wins at some point, the first bulb is reached at
#: 11.82 s, and slip recovery reports being stuck at 15.0 s and again at 19.5 s.
SIM_ARGS = ("--seed", "3", "--duration", "30")


def make_trace(tmp: Path, name: str, *extra: str) -> Path:
    """Run robot4 with ``extra`` options and return the trace's path."""
    trace = tmp / f"{name}.jsonl"
    code = main(["run", str(ROBOT4), *extra, "--trace", str(trace), "--json"])
    assert code == 0
    return trace


def iterations(trace: Path) -> list[dict[str, Any]]:
    """The trace's ``it`` records."""
    lines = trace.read_text(encoding="utf-8").splitlines()
    return [r for r in map(json.loads, lines) if r["type"] == "it"]


def end_record(trace: Path) -> dict[str, Any]:
    last: dict[str, Any] = json.loads(trace.read_text(encoding="utf-8").splitlines()[-1])
    assert last["type"] == "end"
    return last


def bad_traces(tmp: Path, good: Path) -> dict[str, Path]:
    """A missing file, a trace cut off mid-line, and a file that is not a trace."""
    text = good.read_text(encoding="utf-8")
    truncated = tmp / "truncated.jsonl"
    cut = text.index("\n", len(text) // 2) + 40  # forty characters into a line
    truncated.write_text(text[:cut], encoding="utf-8")
    other = tmp / "notes.jsonl"
    other.write_text('{"hello": "world"}\n{"type": "x"}\n', encoding="utf-8")
    return {"missing": tmp / "missing.jsonl", "truncated": truncated, "not-a-trace": other}
