"""docs/tutorial.md runs: every snippet, in order, as a reader would, in a scratch folder.

The page's fenced blocks are taken from the top down. A block after ``<!-- file: PATH -->`` is
written to PATH (a YAML one is then validated as a robot or arena file). Any other ``python``
block is run, any other ``yaml`` block validated. In an ``sh`` block, ``export NAME=VALUE``
sets the environment of the commands after it, and each ``subsume`` command must parse;
the cheap ones (``check``, ``schema``, a short simulated ``run``) are run too, with
``python -m subsume.cli``; ``python FILE`` runs a file the page wrote, and a ``pip`` line
(installing an extra) is the reader's step only: the test environment has every extra. A
``text`` block after ``<!-- output -->`` must be what the block before it printed,
wall-clock figures aside.

When an output block fails after a code change, the assertion shows the new output: paste it
into the page.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from conftest import REPO

from subsume.cli import build_parser
from subsume.core.files import file_kind, validate_arena, validate_robot
from subsume.schema.loader import parse_document

PAGE = REPO / "docs" / "tutorial.md"
#: Commands run for real (the rest only parse): quick, and with no hardware or display.
CHEAP = {"check", "schema", "run"}
#: A shown ``run`` longer than this (simulated seconds) only parses.
CHEAP_RUN_S = 120.0


@dataclass(frozen=True)
class Block:
    line: int
    lang: str
    body: str
    #: The HTML comment on the last non-blank line before the fence, if any.
    marker: str | None

    @property
    def file(self) -> str | None:
        if self.marker is not None and self.marker.startswith("file:"):
            return self.marker.removeprefix("file:").strip()
        return None


def page_blocks(page: Path = PAGE) -> list[Block]:
    lines = page.read_text(encoding="utf-8").splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        if lines[i].startswith("```"):
            start = i
            prev = next((ln.strip() for ln in reversed(lines[:start]) if ln.strip()), "")
            marker = prev[4:-3].strip() if prev.startswith("<!--") else None
            i += 1
            body: list[str] = []
            while not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            out.append(Block(start + 1, lines[start][3:].strip(), "\n".join(body) + "\n", marker))
        i += 1
    return out


BLOCKS = page_blocks()


def commands(block: Block) -> list[list[str]]:
    """Each line of an ``sh`` block as words (comments dropped, blank lines skipped)."""
    return [w for w in (shlex.split(line, comments=True) for line in block.body.splitlines()) if w]


def shown_commands() -> list[tuple[str, list[str]]]:
    return [
        (f"tutorial.md:{b.line}: {' '.join(words)}", words[1:])
        for b in BLOCKS
        if b.lang == "sh"
        for words in commands(b)
        if words[0] == "subsume"
    ]


def is_cheap(args: list[str]) -> bool:
    if args[0] not in CHEAP:
        return False
    if args[0] == "run":
        parsed = build_parser().parse_args(args)
        duration = parsed.duration if parsed.duration is not None else 300.0
        return duration <= CHEAP_RUN_S and not parsed.realtime and parsed.backend != "serial"
    return True


def normalised(text: str) -> str:
    text = re.sub(r"in [\d.]+ s wall \(\d+x real time\)", "in T s wall (Nx real time)", text)
    return text.strip("\n")


def validate_yaml(block: Block, path: Path) -> None:
    if block.marker == "snippet":
        yaml.safe_load(block.body)
        return
    doc = parse_document(block.body, path)
    if file_kind(doc) == "robot":
        validate_robot(doc)
    else:
        validate_arena(doc)


def test_the_tutorial_writes_a_behaviour_and_a_robot_checks_runs_and_reads_the_trace() -> None:
    files = {b.file for b in BLOCKS if b.file}
    assert {"shy/shy.py", "shy/shy.yaml"} <= files
    assert {b.lang for b in BLOCKS} >= {"python", "yaml", "sh", "text"}
    shown = {args[0] for _, args in shown_commands()}
    assert {"check", "run", "plot", "explain"} <= shown
    text = PAGE.read_text(encoding="utf-8")
    assert "observing.md" in text and "subsume plot" in text


@pytest.mark.parametrize(("where", "args"), shown_commands(), ids=[c[0] for c in shown_commands()])
def test_every_command_in_the_tutorial_parses(where: str, args: list[str]) -> None:
    try:
        build_parser().parse_args(args)
    except SystemExit as exc:  # argparse reports a bad command line by exiting
        pytest.fail(f"{where}: does not parse (exit {exc.code})")


def run_page(blocks: list[Block], page: str, root: Path, env: dict[str, str]) -> tuple[int, int]:
    """Run a page's blocks from the top down in ``root`` (see the module docstring).

    Returns how many snippets and commands ran and how many output blocks were compared.
    """
    namespace: dict[str, object] = {"__name__": page.removesuffix(".md")}
    printed: str | None = None
    ran = compared = 0
    for block in blocks:
        where = f"{page}:{block.line}"
        if block.file is not None:
            target = root / block.file
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(block.body, encoding="utf-8")
            importlib.invalidate_caches()
            if block.lang == "python":
                compile(block.body, where, "exec")
            elif block.lang == "yaml":
                validate_yaml(block, Path(block.file))
            printed = None
        elif block.lang == "python":
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                exec(compile(block.body, where, "exec"), namespace)
            printed = out.getvalue()
            ran += 1
        elif block.lang == "yaml":
            validate_yaml(block, Path(f"{where}.yaml"))
        elif block.lang == "sh":
            printed = ""
            for words in commands(block):
                if words[0] == "export":
                    name, _, value = words[1].partition("=")
                    env[name] = value
                    continue
                if words[0] == "pip":
                    continue
                if words[0] == "python":
                    argv = [sys.executable, *words[1:]]
                else:
                    assert words[0] == "subsume", f"{where}: only subsume and python run here"
                    if not is_cheap(words[1:]):
                        continue
                    argv = [sys.executable, "-m", "subsume.cli", *words[1:]]
                done = subprocess.run(
                    argv,
                    capture_output=True,
                    text=True,
                    env=env,
                    timeout=120,
                    check=False,
                )
                assert done.returncode == 0, f"{where}: {' '.join(words)}\n{done.stderr}"
                printed += done.stderr + done.stdout
                ran += 1
        elif block.lang == "text" and block.marker == "output":
            assert printed is not None, f"{where}: an output block after nothing that prints"
            assert normalised(printed) == normalised(block.body), (
                f"{where}: the page shows output that the block above no longer prints;"
                f" it now prints:\n{printed}"
            )
            compared += 1
    return ran, compared


def test_the_tutorial_runs_from_top_to_bottom(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shutil.copytree(REPO / "sims", tmp_path / "sims")
    (tmp_path / "shy").mkdir()
    monkeypatch.chdir(tmp_path)
    # The page exports PYTHONPATH=shy for its subsume commands: the same for in-process snippets.
    monkeypatch.syspath_prepend(str(tmp_path / "shy"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    try:
        ran, compared = run_page(BLOCKS, "tutorial.md", tmp_path, env)
    finally:
        sys.modules.pop("shy", None)
    assert ran >= 3
    assert compared >= 5
    assert (tmp_path / "shy.jsonl").is_file()


def test_the_fake_backend_step_names_its_file_and_the_command_that_runs_it() -> None:
    bench = next(i for i, b in enumerate(BLOCKS) if b.file == "shy/bench.py")
    after = BLOCKS[bench + 1 : bench + 3]
    assert [(b.lang, b.marker) for b in after] == [("sh", None), ("text", "output")]
    assert commands(after[0]) == [["python", "shy/bench.py"]]


def test_the_plot_step_says_how_to_install_the_plot_extra_that_make_demo_leaves_out() -> None:
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert any(d.startswith("matplotlib") for d in project["optional-dependencies"]["plot"])
    demo = (REPO / "Makefile").read_text(encoding="utf-8")
    assert "pip install --quiet -e .\n" in demo  # make demo: the package, no extras
    lines = [words for b in BLOCKS if b.lang == "sh" for words in commands(b)]
    plot = next(i for i, w in enumerate(lines) if w[:2] == ["subsume", "plot"])
    assert ["pip", "install", "-e", ".[plot]"] in lines[:plot]


_CODE_REF = re.compile(r"`(subsume(?:\.\w+)*):(\w+)`")
_PATH_REF = re.compile(r"`((?:subsume|tests|robots|sims|docs|examples)/[\w/.-]*)`")
_LINK = re.compile(r"\]\(([\w.-]+\.md)(?:#[\w-]+)?\)")


def test_every_code_file_and_page_the_tutorial_names_exists() -> None:
    text = PAGE.read_text(encoding="utf-8")
    for module, attr in _CODE_REF.findall(text):
        assert hasattr(importlib.import_module(module), attr), f"{module}:{attr}"
    for path in _PATH_REF.findall(text):
        assert (REPO / path).exists(), path
    for page in _LINK.findall(text):
        assert (PAGE.parent / page).is_file(), page
