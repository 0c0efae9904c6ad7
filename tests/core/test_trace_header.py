"""A trace's header: what ran, with which seed, at which control period, on which backend."""

from __future__ import annotations

from pathlib import Path

from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.core.session import Session
from subsume.core.trace import TRACE_FORMAT, TraceWriter, config_digest, read_trace
from subsume.core.vtime import run_virtual


def test_the_header_says_what_ran_and_at_which_control_period(tmp_path: Path) -> None:
    config = make_config(
        [
            {"name": "low", "type": "t_scripted", "priority": 10, "params": {"script": []}},
            {"name": "high", "type": "t_scripted", "priority": 20, "params": {"script": []}},
        ],
        rate_hz=40.0,
    )
    path = tmp_path / "run.jsonl"
    session = Session(
        config, backend=FakeBackend(), seed=7, duration_s=0.5, trace=TraceWriter(path)
    )
    run_virtual(session.run())
    header, records = read_trace(path)
    assert (header["type"], header["format"], header["seed"], header["robot"]) == (
        "header",
        TRACE_FORMAT,
        7,
        "testbot",
    )
    assert header["control_period_s"] == 0.025
    assert header["duration_s"] == 0.5
    assert header["config_sha256"] == config_digest(header["config"])
    assert header["config"]["motor"]["rate_hz"] == 40.0
    assert header["behaviours"] == [
        {"name": "high", "priority": 20, "type": "Scripted"},
        {"name": "low", "priority": 10, "type": "Scripted"},
    ]
    assert header["backend"]["type"] == "fake"
    assert sum(r["type"] == "it" for r in records) == 20
