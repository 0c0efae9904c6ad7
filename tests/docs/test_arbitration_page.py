"""docs/arbitration.md stays true: its snippets are in the files it names, the wired robot
runs as the page says, and its timeline pictures are made by the commands it shows."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from conftest import REPO

from subsume.cli import main
from subsume.core.files import load_robot
from subsume.observe.explain import find_chatter
from subsume.observe.lint import lint
from subsume.observe.trace_data import load_trace
from subsume.schema.loader import read_document

PAGE = REPO / "docs" / "arbitration.md"
WIRED = REPO / "docs" / "arbitration" / "robot4-wired.yaml"
_SNIPPET = re.compile(r"<!-- from: (\S+) -->\n```yaml\n(.*?)```", re.S)


def test_every_snippet_is_a_run_of_lines_of_the_file_it_names() -> None:
    snippets = _SNIPPET.findall(PAGE.read_text(encoding="utf-8"))
    assert len(snippets) >= 5
    for where, body in snippets:
        text = (REPO / where).read_text(encoding="utf-8")
        assert body in text, f"{where}: the snippet is not in the file:\n{body}"


def test_the_wired_robot_is_valid_lints_clean_and_uses_every_feature() -> None:
    doc = read_document(WIRED)
    cfg = load_robot(WIRED)
    assert lint(cfg, doc) == []
    assert not cfg.strict_priority and cfg.motor.trigger == "on_change"
    assert {w.kind for w in cfg.wires} == {"suppress", "inhibit"}


def _page_commands() -> list[list[str]]:
    text = PAGE.read_text(encoding="utf-8")
    blocks = re.findall(r"```sh\n(.*?)```", text, re.S)
    lines = [ln for b in blocks for ln in b.splitlines() if ln.startswith("subsume ")]
    return [shlex.split(ln)[1:] for ln in lines]


def test_the_pages_commands_make_its_pictures_and_the_wired_robot_chatters_less(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    commands = _page_commands()
    runs = [c for c in commands if c[0] == "run" and "--watch" not in c]
    timelines = [c for c in commands if c[0] == "timeline"]
    assert len(runs) == 2 and len(timelines) == 3
    traces: dict[str, Path] = {}
    for args in runs:
        shown = args[args.index("--trace") + 1]
        traces[shown] = tmp_path / Path(shown).name
        args = [str(traces[shown]) if a == shown else a for a in args]
        assert main([*args, "--json"]) == 0
    for args in timelines:
        out = args[args.index("-o") + 1]
        assert (REPO / out).is_file(), f"{out}: the page shows a picture that is not there"
        made = tmp_path / Path(out).name
        args = [str(traces.get(a, a)) if a in traces else a for a in args]
        args[args.index(out)] = str(made)
        assert main(args) == 0
        assert made.stat().st_size > 1000
    capsys.readouterr()
    plain = find_chatter(load_trace(traces["/tmp/plain.jsonl"]))
    wired = find_chatter(load_trace(traces["/tmp/wired.jsonl"]))
    assert plain is not None and wired is not None
    assert plain.switches > 4 and wired.switches < plain.switches
    records = load_trace(traces["/tmp/wired.jsonl"]).records
    notes = [r["arb"] for r in records if r.get("arb")]
    assert any(n.get("held") for n in notes)
    assert any(n.get("committed") for n in notes)
    assert any(n.get("inhibited") for n in notes)
