"""Every ``subsume ...`` command shown in any page (README and docs/) parses."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from conftest import REPO

from subsume.cli import build_parser

PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
_FENCE = re.compile(r"^```(\w*)\s*$")
_STOP = {">", ">>", "|", "&&", "||", ";", "2>", "&"}


def commands(page: Path) -> list[list[str]]:
    out: list[list[str]] = []
    lang: str | None = None
    # A shell line ending in a backslash continues on the next.
    text = re.sub(r"\\\n\s*", " ", page.read_text())
    for line in text.splitlines():
        m = _FENCE.match(line.strip())
        if m:
            lang = None if lang is not None else m.group(1)
            continue
        if lang not in ("sh", "bash", "console") or not line.strip():
            continue
        text = line.strip().removeprefix("$ ")
        words = shlex.split(text, comments=True)
        if not words or Path(words[0]).name != "subsume":
            continue
        args = []
        for word in words[1:]:
            if word in _STOP:
                break
            args.append(word)
        out.append(args)
    return out


SHOWN = [(f"{p.name}: {' '.join(a)}", a) for p in PAGES for a in commands(p)]


def test_the_pages_show_every_command() -> None:
    shown = {args[0] for _, args in SHOWN if args}
    assert {"check", "run", "plot", "animate", "explain", "view", "batch", "emulate"} <= shown


@pytest.mark.parametrize(("where", "args"), SHOWN, ids=[s[0] for s in SHOWN])
def test_every_command_shown_parses(where: str, args: list[str]) -> None:
    try:
        build_parser().parse_args(args)
    except SystemExit as exc:
        pytest.fail(f"{where}: does not parse (exit {exc.code})")
