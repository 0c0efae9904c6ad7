"""``run --trace FILE`` never destroys FILE: not before the run starts, not on a failure.

The trace is written beside its path and renamed into place when the run starts recording;
a file that is not a trace is refused without ``--force``, a special file always.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from subsume.cli import main
from subsume.core.trace import TRACE_FORMAT, TraceWriter, read_trace

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"
ARENA = REPO / "sims" / "arena.yaml"


def run(*argv: str) -> int:
    return main(["run", str(ROBOT4), "--duration", "0.3", *argv])


@pytest.fixture
def good_trace(tmp_path: Path) -> Path:
    trace = tmp_path / "good.jsonl"
    assert run("--trace", str(trace)) == 0
    return trace


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


@pytest.mark.parametrize("source", [ARENA, ROBOT4], ids=["arena", "robot"])
def test_a_file_that_is_not_a_trace_is_refused_and_left_as_it_was(
    source: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / source.name
    shutil.copy(source, target)
    before = target.read_bytes()
    assert run("--trace", str(target)) == 2
    err = capsys.readouterr().err
    assert err == (
        f"subsume: {target}: exists and is not a subsume trace; refusing to overwrite it"
        " (choose another path, or add --force)\n"
    )
    assert target.read_bytes() == before
    assert leftovers(tmp_path) == []


def test_force_lets_a_run_replace_a_file_that_is_not_a_trace(tmp_path: Path) -> None:
    target = tmp_path / "arena.yaml"
    shutil.copy(ARENA, target)
    assert run("--trace", str(target), "--force") == 0
    header, records = read_trace(target)
    assert header["format"] == TRACE_FORMAT
    assert records[-1]["type"] == "end"


def test_a_missing_arena_leaves_an_existing_trace_untouched(
    good_trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = good_trace.read_bytes()
    code = run("--trace", str(good_trace), "--arena", str(tmp_path / "missing.yaml"))
    assert code == 2
    assert "file not found" in capsys.readouterr().err
    assert good_trace.read_bytes() == before
    assert leftovers(tmp_path) == []


def test_a_wrong_port_leaves_an_existing_trace_untouched(
    good_trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = good_trace.read_bytes()
    missing = tmp_path / "ttyACM9"
    code = run("--trace", str(good_trace), "--backend", "serial", "--port", str(missing))
    assert code == 1
    assert "does not exist" in capsys.readouterr().err
    assert good_trace.read_bytes() == before
    assert leftovers(tmp_path) == []


def test_a_new_run_replaces_an_earlier_trace(good_trace: Path, tmp_path: Path) -> None:
    assert run("--trace", str(good_trace), "--seed", "7") == 0
    header, _ = read_trace(good_trace)
    assert header["seed"] == 7
    assert leftovers(tmp_path) == []


def test_an_empty_file_may_be_replaced(tmp_path: Path) -> None:
    target = tmp_path / "empty.jsonl"
    target.touch()
    assert run("--trace", str(target)) == 0
    assert read_trace(target)[1][-1]["type"] == "end"


@pytest.mark.timeout(30)
def test_a_fifo_as_trace_is_refused_without_blocking(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    assert run("--trace", str(fifo), "--force") == 2
    assert "not a regular file" in capsys.readouterr().err
    assert fifo.is_fifo()


def test_a_trace_in_a_missing_folder_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run("--trace", str(tmp_path / "nope" / "t.jsonl")) == 2
    assert capsys.readouterr().err.startswith(f"subsume: {tmp_path / 'nope' / 't.jsonl'}: ")


def test_the_trace_is_beside_its_path_until_published(tmp_path: Path) -> None:
    target = tmp_path / "t.jsonl"
    writer = TraceWriter(target)
    writer.write({"type": "header", "format": TRACE_FORMAT})
    assert not target.exists()
    writer.publish()
    writer.write({"type": "end"})
    writer.close()
    lines = [json.loads(line) for line in target.read_text().splitlines()]
    assert [r["type"] for r in lines] == ["header", "end"]
    assert leftovers(tmp_path) == []


def test_a_discarded_trace_leaves_nothing_behind(tmp_path: Path) -> None:
    target = tmp_path / "t.jsonl"
    target.write_text("precious\n")
    writer = TraceWriter(target, force=True)
    writer.write({"type": "header"})
    writer.discard()
    assert target.read_text() == "precious\n"
    assert leftovers(tmp_path) == []
