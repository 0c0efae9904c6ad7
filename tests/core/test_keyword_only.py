"""The core's flags and options are named at the call, never passed by position: a bare
``True`` in a call says nothing of what it sets."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import make_config

from subsume.backends.fake import FakeBackend
from subsume.core.failures import FailureReport
from subsume.core.files import check_named_files, named_file_problems
from subsume.core.runtime import Runtime
from subsume.core.signals import Signal
from subsume.core.trace import TraceWriter, check_trace_target
from subsume.core.vtime import run_virtual
from subsume.core.watchdog import BehaviourHang, default_hang_after_s

CONFIG = make_config([{"name": "low", "type": "t_scripted", "priority": 10}])
POSITIONAL = "positional argument"


def test_flags_and_options_passed_by_position_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    with pytest.raises(TypeError, match=POSITIONAL):
        FailureReport("s", None, "").message(True)  # type: ignore[misc]
    with pytest.raises(TypeError, match=POSITIONAL):
        named_file_problems(CONFIG, None, ())  # type: ignore[arg-type, misc]
    with pytest.raises(TypeError, match=POSITIONAL):
        check_named_files(CONFIG, path, ())  # type: ignore[misc]
    with pytest.raises(TypeError, match=POSITIONAL):
        Runtime(CONFIG, FakeBackend(), 1)  # type: ignore[misc]
    with pytest.raises(TypeError, match=POSITIONAL):
        Signal("s", 0.0, 0.1)  # type: ignore[misc]
    with pytest.raises(TypeError, match=POSITIONAL):
        TraceWriter(path, True)  # type: ignore[misc]
    with pytest.raises(TypeError, match=POSITIONAL):
        check_trace_target(path, True)  # type: ignore[misc]
    with pytest.raises(TypeError, match=POSITIONAL):
        run_virtual(None, 1.0)  # type: ignore[misc]
    with pytest.raises(TypeError, match=POSITIONAL):
        BehaviourHang("b", 1.0, 1.0, True)  # type: ignore[misc]
    with pytest.raises(TypeError, match=POSITIONAL):
        default_hang_after_s(20.0, 2.0, True)  # type: ignore[misc]
    writer = TraceWriter(path)
    try:
        with pytest.raises(TypeError, match=POSITIONAL):
            writer.write({}, True)  # type: ignore[misc]
    finally:
        writer.discard()
    assert list(tmp_path.iterdir()) == []
