"""``subsume check`` on mutated robot and arena files: a located message, never a traceback.

Each mutant starts from ``robots/robot4.yaml`` or a file of ``sims/`` and breaks it in one
way: a value of the wrong type, a key deleted, an unknown key, a duplicated priority, an
input bound to a missing signal, the file cut at some byte, or invalid YAML inserted. For
every mutant ``subsume check`` exits 0 or 2, prints no traceback, and on 2 each line of
stderr is ``FILE:LINE:COL: ...`` with the mutant's path and a line inside the file.

The examples are derandomized (the same mutants every run) and bounded in number.
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import find as find_example
from hypothesis import strategies as st

from subsume.cli import main

REPO = Path(__file__).resolve().parents[2]
SOURCES = [REPO / "robots" / "robot4.yaml", *sorted((REPO / "sims").glob("*.yaml"))]
ROBOT = SOURCES[0]

FUZZ = settings(
    derandomize=True,
    database=None,
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

Draw = Callable[[st.SearchStrategy[Any]], Any]

#: Values of the wrong type (or out of range) for any field, as YAML flow text.
WRONG_VALUES = [
    "null",
    "~",
    "oops",
    "'3'",
    '"0x10"',
    "7",
    "-3",
    "0",
    "2.5",
    "-1e9",
    "1.0e+300",
    ".nan",
    ".inf",
    "-.inf",
    "true",
    "[]",
    "{}",
    "[1, x]",
    "[[0.1, 0.2]]",
    "{k: 1}",
    "2000-01-01",
    "!!binary aGVsbG8=",
    "!!set {a, b}",
    "0o17",
    "1_000",
]

#: Fragments of invalid (or hostile) YAML, inserted at some byte of the file.
BAD_FRAGMENTS = [
    b"\t",
    b":",
    b": :",
    b"- ",
    b"[",
    b"]",
    b"{",
    b"}",
    b"'",
    b'"',
    b"*undefined_alias",
    b"&a &b ",
    b"!!python/object/apply:os.system ['true'] ",
    b"!custom_tag ",
    b"%YAML 1.1\n",
    b"\n---\n",
    b"\n---\nmore: 1\n",
    b"\n...\n",
    b"\x00",
    b"\x07",
    b"\xef\xbb\xbf",
    b"\xff\xfe",
    b"\xc3",
    b"\xe2\x80\xa8",
    b"? ",
    b"|",
    b">-",
    b"@",
    b"`",
    b"\n  badly: indented\n",
    b"\nrobot: again\n",
    b"\n<<: *nowhere\n",
    b"\n<<: [1, 2]\n",
    b"\r",
    b"\r\n\r\n",
    b"#",
    b"\\",
]


@dataclass(frozen=True)
class Node:
    """A node of the parsed file: its path, and where its text starts and ends."""

    path: tuple[Any, ...]
    node: yaml.Node
    #: For a mapping's value: the key's node (for deleting the pair).
    key: yaml.Node | None = None


def nodes(text: str) -> list[Node]:
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    out: list[Node] = []

    def walk(node: yaml.Node, path: tuple[Any, ...], key: yaml.Node | None) -> None:
        out.append(Node(path, node, key))
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                walk(v, (*path, k.value), k)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                walk(item, (*path, i), None)

    assert root is not None
    walk(root, (), None)
    return out


def splice(text: str, start: int, end: int, new: str) -> bytes:
    return (text[:start] + new + text[end:]).encode()


def find(text: str, *path: Any) -> Node | None:
    return next((n for n in nodes(text) if n.path == path), None)


# Mutations ----------------------------------------------------------------------------------
# Each takes the source text and a draw function and returns the mutant's bytes. Text is
# spliced at the nodes' own positions, so the rest of the file (comments, layout) is kept.


def wrong_type(text: str, draw: Draw) -> bytes:
    target = draw(st.sampled_from([n for n in nodes(text) if n.path]))
    value = draw(st.sampled_from(WRONG_VALUES))
    node = target.node
    return splice(text, node.start_mark.index, node.end_mark.index, value)


def delete_key(text: str, draw: Draw) -> bytes:
    pairs = [n for n in nodes(text) if n.key is not None]
    target = draw(st.sampled_from(pairs))
    if draw(st.booleans()):
        # As data: the file is written again without that key (and without comments).
        data = yaml.safe_load(text)
        parent = data
        for part in target.path[:-1]:
            parent = parent[part]
        del parent[target.path[-1]]
        return yaml.safe_dump(data, sort_keys=False).encode()
    assert target.key is not None
    start, end = target.key.start_mark.index, target.node.end_mark.index
    return splice(text, start, end, "")


def unknown_key(text: str, draw: Draw) -> bytes:
    maps = [n for n in nodes(text) if isinstance(n.node, yaml.MappingNode) and n.node.value]
    target = draw(st.sampled_from(maps))
    name = draw(st.sampled_from(["zz_unknown", "Robot", "priority ", "rate_Hz", "1", "null"]))
    first_key = target.node.value[0][0]
    at = first_key.start_mark.index
    if target.node.flow_style:
        return splice(text, at, at, f"{name}: 1, ")
    indent = " " * first_key.start_mark.column
    return splice(text, at, at, f"{name}: 1\n{indent}")


def duplicate_priority(text: str, draw: Draw) -> bytes:
    behaviours = find(text, "behaviours")
    assert behaviours is not None and isinstance(behaviours.node, yaml.SequenceNode)
    count = len(behaviours.node.value)
    i = draw(st.integers(0, count - 1))
    j = draw(st.integers(0, count - 2))
    j = j + 1 if j >= i else j
    src, dst = find(text, "behaviours", i, "priority"), find(text, "behaviours", j, "priority")
    assert src is not None and dst is not None
    value = str(src.node.value)
    return splice(text, dst.node.start_mark.index, dst.node.end_mark.index, value)


def missing_signal(text: str, draw: Draw) -> bytes:
    bound = [n for n in nodes(text) if len(n.path) == 4 and n.path[2] == "inputs"]
    duty = [
        n for n in nodes(text) if n.path[:2] == ("motor", "duty") and n.path[-1:] == ("behaviour",)
    ]
    target = draw(st.sampled_from(bound + duty))
    name = draw(st.sampled_from(["no_such_signal", "lights", "motors", "link", "Range"]))
    return splice(text, target.node.start_mark.index, target.node.end_mark.index, name)


def truncate(text: str, draw: Draw) -> bytes:
    data = text.encode()
    return data[: draw(st.integers(0, len(data)))]


def invalid_yaml(text: str, draw: Draw) -> bytes:
    data = text.encode()
    at = draw(st.integers(0, len(data)))
    fragment: bytes = draw(st.sampled_from(BAD_FRAGMENTS))
    return data[:at] + fragment + data[at:]


GENERAL = {
    "wrong_type": wrong_type,
    "delete_key": delete_key,
    "unknown_key": unknown_key,
    "truncate": truncate,
    "invalid_yaml": invalid_yaml,
}
ROBOT_ONLY = {"duplicate_priority": duplicate_priority, "missing_signal": missing_signal}
ALL = {**GENERAL, **ROBOT_ONLY}

# Checking a mutant --------------------------------------------------------------------------

_LOCATED = re.compile(r"^(\d+):(\d+): \S")
#: YAML's line breaks (not Python's, which also split at \x0b, \x0c, \x1c...).
_YAML_BREAK = re.compile(r"\r\n|[\r\n\x85\u2028\u2029]")


def yaml_lines(data: bytes) -> int:
    """Lines in the file as YAML counts them; a message may point one past the last (EOF)."""
    return len(_YAML_BREAK.findall(data.decode("utf-8", errors="replace"))) + 1


def assert_well_reported(path: Path, data: bytes, code: int, out: str, err: str) -> None:
    assert "Traceback" not in out + err, err
    assert code in (0, 2), f"exit {code}: {err}"
    lines = err.splitlines()
    if code == 0:
        assert out.startswith(f"{path}: ok: "), out
    else:
        assert lines, "exit 2 without a message"
    # Lint warnings may come with exit 0; they are located the same way.
    last_line = yaml_lines(data)
    for line in lines:
        assert line.startswith(f"{path}:"), line
        m = _LOCATED.match(line[len(f"{path}:") :])
        assert m, line
        assert int(m.group(1)) >= 1 and int(m.group(1)) <= last_line, (
            f"line out of range (file has {last_line}): {line}"
        )
        assert int(m.group(2)) >= 1, line


def check_in_process(
    path: Path, data: bytes, capsys: pytest.CaptureFixture[str]
) -> tuple[int, str, str]:
    path.write_bytes(data)
    capsys.readouterr()
    code = main(["check", str(path)])
    captured = capsys.readouterr()
    assert_well_reported(path, data, code, captured.out, captured.err)
    return code, captured.out, captured.err


def source_id(p: Path) -> str:
    return p.relative_to(REPO).as_posix()


# The tests ----------------------------------------------------------------------------------


def test_the_sources_are_valid_to_begin_with(capsys: pytest.CaptureFixture[str]) -> None:
    for source in SOURCES:
        assert main(["check", str(source)]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("kind", sorted(GENERAL))
@pytest.mark.parametrize("source", SOURCES, ids=source_id)
@FUZZ
@given(data=st.data())
def test_a_mutated_file_gets_located_messages_and_no_traceback(
    source: Path, kind: str, data: st.DataObject, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mutant = GENERAL[kind](source.read_text(encoding="utf-8"), data.draw)
    check_in_process(tmp_path / f"mutant-{source.stem}.yaml", mutant, capsys)


@pytest.mark.parametrize("kind", sorted(ROBOT_ONLY))
@FUZZ
@given(data=st.data())
def test_a_broken_reference_in_the_robot_file_is_located(
    kind: str, data: st.DataObject, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "mutant-robot.yaml"
    mutant = ROBOT_ONLY[kind](ROBOT.read_text(encoding="utf-8"), data.draw)
    code, _, err = check_in_process(path, mutant, capsys)
    assert code == 2
    problem = "already used by" if kind == "duplicate_priority" else "no (signal|behaviour) named"
    assert re.search(problem, err), err


def test_the_duplicate_priority_points_at_the_second_use(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = ROBOT.read_text(encoding="utf-8")
    dst = find(text, "behaviours", 1, "priority")
    assert dst is not None
    mutant = splice(text, dst.node.start_mark.index, dst.node.end_mark.index, "40")
    path = tmp_path / "dup.yaml"
    _, _, err = check_in_process(path, mutant, capsys)
    line = dst.node.start_mark.line + 1
    assert err.startswith(f"{path}:{line}:"), err
    assert "priority 40 is already used by 'bucket_avoidance'" in err


@pytest.mark.parametrize(
    ("fragment", "where"),
    [(b"\x00", "control character"), (b"\xff", "not UTF-8"), (b"\x07", "control character")],
)
def test_a_bad_byte_is_reported_on_its_own_line(
    fragment: bytes, where: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = ROBOT.read_text(encoding="utf-8")
    at = text.index("motor:")
    mutant = text[:at].encode() + fragment + text[at:].encode()
    path = tmp_path / "badbyte.yaml"
    code, _, err = check_in_process(path, mutant, capsys)
    assert code == 2
    [line] = err.splitlines()
    if where == "control character":
        assert line.startswith(f"{path}:{text[:at].count(chr(10)) + 1}:"), line


@pytest.mark.parametrize("separator", ["\u2028", "\x85", "\u2029"])
def test_a_line_separator_inside_a_value_does_not_split_the_message(
    separator: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # YAML keeps U+2028 inside a plain scalar; str.splitlines (and many tools) break on it.
    # Found by this fuzzer: the message used to come out as two "lines".
    text = ROBOT.read_text(encoding="utf-8").replace("[arc_right,", f"[arc_ri{separator}ght,")
    path = tmp_path / "separator.yaml"
    code, _, err = check_in_process(path, text.encode(), capsys)
    assert code == 2
    [line] = err.splitlines()
    assert "no move named 'arc_ri" in line, line  # the separator escaped (or folded by YAML)


@settings(FUZZ, max_examples=8)
@given(data=st.data())
def test_the_real_command_line_agrees_with_the_in_process_check(
    data: st.DataObject, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source = data.draw(st.sampled_from(SOURCES))
    kinds = sorted(ALL) if source == ROBOT else sorted(GENERAL)
    kind = data.draw(st.sampled_from(kinds))
    path = tmp_path / f"cli-{source.stem}.yaml"
    mutant = ALL[kind](source.read_text(encoding="utf-8"), data.draw)
    expected = check_in_process(path, mutant, capsys)
    proc = subprocess.run(
        [sys.executable, "-m", "subsume.cli", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert_well_reported(path, mutant, proc.returncode, proc.stdout, proc.stderr)
    assert (proc.returncode, proc.stdout, proc.stderr) == expected


def simplest(strategy: st.SearchStrategy[Any]) -> Any:
    """The simplest value of a strategy: a fixed draw, for checking the mutations."""
    return find_example(strategy, lambda _: True, settings=settings(database=None))


def test_each_mutation_really_changes_the_file() -> None:
    text = ROBOT.read_text(encoding="utf-8")
    for kind, mutate in ALL.items():
        assert mutate(text, simplest) != text.encode(), kind
