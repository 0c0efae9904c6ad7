"""The docs stay true to the code: examples validate, commands parse, tables match the models.

When one of these fails after a code change, fix the page it names. The excerpts were
produced by the commands shown next to them, so regenerate them by running those commands.
"""

from __future__ import annotations

import importlib
import io
import json
import re
import shlex
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, get_args

import pytest
import yaml
from pydantic import BaseModel, TypeAdapter

from subsume.backends.base import BackendConfig
from subsume.backends.sim.world import EventKind
from subsume.cli import build_parser, main
from subsume.core.files import file_kind, validate_arena, validate_robot
from subsume.core.registry import available, resolve
from subsume.missions.base import MissionConfig
from subsume.schema.arena import ArenaConfig
from subsume.schema.loader import parse_document
from subsume.schema.plugins import BACKENDS, MISSIONS, SENSOR_KINDS
from subsume.schema.robot import RobotConfig
from subsume.schema.sensor import SensorConfig

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs"
PAGES = ("architecture.md", "configuration.md", "trace.md", "robot4.md")
ROBOT4 = REPO / "robots" / "robot4.yaml"


@dataclass(frozen=True)
class Block:
    page: str
    line: int
    lang: str
    body: str
    #: The HTML comment on the last non-blank line before the fence, if any.
    marker: str | None


def fenced_blocks(page: str) -> list[Block]:
    lines = (DOCS / page).read_text(encoding="utf-8").splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        if lines[i].startswith("```"):
            lang = lines[i][3:].strip()
            start = i
            prev = next((ln.strip() for ln in reversed(lines[:start]) if ln.strip()), "")
            marker = prev[4:-3].strip() if prev.startswith("<!--") else None
            i += 1
            body: list[str] = []
            while not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            out.append(Block(page, start + 1, lang, "\n".join(body) + "\n", marker))
        i += 1
    return out


def all_blocks(lang: str) -> list[Block]:
    return [b for page in PAGES for b in fenced_blocks(page) if b.lang == lang]


def block_id(block: Block) -> str:
    return f"{block.page}:{block.line}"


# YAML examples ------------------------------------------------------------------------------

YAML_BLOCKS = all_blocks("yaml")


@pytest.mark.parametrize("block", YAML_BLOCKS, ids=block_id)
def test_every_yaml_example_is_a_valid_robot_or_arena_file(block: Block) -> None:
    if block.marker == "snippet":
        yaml.safe_load(block.body)  # a partial snippet must still be YAML
        return
    doc = parse_document(block.body, Path(f"{block.page}:{block.line}"))
    if file_kind(doc) == "robot":
        validate_robot(doc)
    else:
        validate_arena(doc)


def test_configuration_shows_a_complete_robot_file_and_a_complete_arena_file() -> None:
    kinds = set()
    for block in fenced_blocks("configuration.md"):
        if block.lang == "yaml" and block.marker != "snippet":
            kinds.add(file_kind(parse_document(block.body, Path("example.yaml"))))
    assert kinds == {"robot", "arena"}


# Commands -----------------------------------------------------------------------------------

_SHELL_STOP = {">", ">>", "|", "&&", "||", ";", "2>", "&"}


def shown_commands() -> list[tuple[str, list[str]]]:
    out = []
    for block in all_blocks("sh"):
        for line in block.body.splitlines():
            words = shlex.split(line, comments=True)
            if not words or Path(words[0]).name != "subsume":
                continue
            args: list[str] = []
            for word in words[1:]:
                if word in _SHELL_STOP:
                    break
                args.append(word)
            out.append((f"{block.page}: {line.strip()}", args))
    return out


COMMANDS = shown_commands()


def test_the_docs_show_subsume_commands() -> None:
    assert len(COMMANDS) >= 10
    shown = {args[0] for _, args in COMMANDS}
    assert {"check", "run", "schema"} <= shown


@pytest.mark.parametrize(("where", "args"), COMMANDS, ids=[c[0] for c in COMMANDS])
def test_every_command_shown_parses(where: str, args: list[str]) -> None:
    parser = build_parser()
    try:
        parser.parse_args(args)
    except SystemExit as exc:  # argparse reports a bad command line by exiting
        pytest.fail(f"{where}: does not parse (exit {exc.code})")


# Field tables -------------------------------------------------------------------------------

_MARKER = re.compile(r"^<!-- model: ([\w.]+) -->$")
_REQUIRED = object()


def model_tables() -> dict[str, list[list[str]]]:
    """Every ``<!-- model: dotted.Name -->`` marker of configuration.md and its table rows."""
    lines = (DOCS / "configuration.md").read_text(encoding="utf-8").splitlines()
    tables: dict[str, list[list[str]]] = {}
    for i, line in enumerate(lines):
        m = _MARKER.match(line.strip())
        if not m:
            continue
        assert m.group(1) not in tables, f"two tables for {m.group(1)}"
        rows: list[list[str]] = []
        j = i + 1
        while j < len(lines) and lines[j].startswith("|"):
            rows.append([c.strip() for c in lines[j].strip().strip("|").split("|")])
            j += 1
        assert len(rows) > 2, f"no table after the marker for {m.group(1)}"
        assert rows[0][:3] == ["field", "type", "default"], rows[0]
        tables[m.group(1)] = rows[2:]
    return tables


TABLES = model_tables()


def load_model(dotted: str) -> type[BaseModel]:
    module, _, name = dotted.rpartition(".")
    model = getattr(importlib.import_module(module), name)
    assert isinstance(model, type) and issubclass(model, BaseModel), dotted
    return model


def field_name(cell: str) -> str:
    m = re.fullmatch(r"`(\w+)`", cell)
    assert m, f"the field column should hold one `name`, not {cell!r}"
    return m.group(1)


def documented_default(cell: str) -> Any:
    """The default a table cell states: ``_REQUIRED``, a YAML literal, or None (not stated)."""
    if cell.startswith("required"):
        return _REQUIRED
    m = re.match(r"`([^`]*)`", cell)
    return None if m is None else ("literal", yaml.safe_load(m.group(1)))


@pytest.mark.parametrize("dotted", sorted(TABLES))
def test_each_table_lists_exactly_the_fields_of_its_model(dotted: str) -> None:
    model = load_model(dotted)
    names = [field_name(row[0]) for row in TABLES[dotted]]
    assert len(names) == len(set(names)), f"{dotted}: a field is listed twice"
    fields = set(model.model_fields)
    assert set(names) == fields, (
        f"{dotted}: documented but not in the model: {sorted(set(names) - fields)};"
        f" in the model but not documented: {sorted(fields - set(names))}"
    )


@pytest.mark.parametrize("dotted", sorted(TABLES))
def test_each_documented_default_is_the_models_default(dotted: str) -> None:
    model = load_model(dotted)
    for row in TABLES[dotted]:
        name = field_name(row[0])
        field = model.model_fields[name]
        stated = documented_default(row[2])
        if stated is None:
            continue
        if stated is _REQUIRED:
            assert field.is_required(), f"{dotted}.{name} is documented as required"
            continue
        assert not field.is_required(), f"{dotted}.{name} is required, not {row[2]}"
        # With the field's validators: a plug-in field (backend, mission) resolves its type.
        annotation = (
            Annotated[field.annotation, *field.metadata] if field.metadata else field.annotation
        )
        value = TypeAdapter(annotation).validate_python(stated[1])
        default = field.get_default(call_default_factory=True)
        assert value == default, f"{dotted}.{name}: documented {row[2]}, model has {default!r}"


def _models_in(annotation: Any) -> Iterator[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        yield annotation
        return
    for arg in get_args(annotation):  # unions, Annotated, list, dict, tuple
        yield from _models_in(arg)


def config_models() -> set[str]:
    """Every model reachable from a robot or arena file, and the built-in params models."""
    seen: set[type[BaseModel]] = set()
    todo: list[type[BaseModel]] = [RobotConfig, ArenaConfig]
    # Sensor kinds, backends and missions are open unions: every built-in plug-in's model.
    for registry in (SENSOR_KINDS, BACKENDS, MISSIONS):
        for name, where in registry.available().items():
            if where.startswith("subsume."):
                todo.append(registry.resolve(name))
    while todo:
        model = todo.pop()
        if model in seen:
            continue
        seen.add(model)
        for field in model.model_fields.values():
            todo.extend(_models_in(field.annotation))
    # The plug-in bases are documented through their kinds' tables.
    seen -= {SensorConfig, BackendConfig, MissionConfig}
    for name, where in available().items():
        if where.startswith("subsume.behaviours."):
            seen.add(resolve(name).Params)
    return {f"{m.__module__}.{m.__qualname__}" for m in seen}


def test_every_configuration_model_has_a_table() -> None:
    assert set(TABLES) == config_models()


# The error example --------------------------------------------------------------------------

#: The edits configuration.md describes for each broken copy of robots/robot4.yaml.
BROKEN_COPIES = {
    "broken.yaml": [
        ("ticks_per_m: 400", "ticks_per_metre: 400"),
        ("  rate_hz: 20\n  moves:", "  rate_hz: fast\n  moves:"),
        ("spin_right:    [0.6, -0.6]", "spin_right:    [1.6, -0.6]"),
    ],
    "broken2.yaml": [
        ("    priority: 20\n", "    priority: 30\n"),
        ("inputs: {light: light}", "inputs: {light: lights}"),
        ("forward, forward, arc_left]", "forward, forward, veer_left]"),
    ],
}


def _without_position(line: str) -> str:
    return re.sub(r"^([^:]+):\d+:\d+: ", r"\1:L:C: ", line)


@pytest.mark.parametrize("name", sorted(BROKEN_COPIES))
def test_the_error_examples_are_what_check_prints(
    name: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    [shown] = [b for b in fenced_blocks("configuration.md") if b.marker == f"output: {name}"]
    text = ROBOT4.read_text(encoding="utf-8")
    for old, new in BROKEN_COPIES[name]:
        assert text.count(old) == 1, f"robot4.yaml changed: cannot apply {old!r}"
        text = text.replace(old, new)
    (tmp_path / name).write_text(text, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    assert main(["check", name]) == 2
    printed = capsys.readouterr().err.splitlines()
    assert [_without_position(x) for x in printed] == [
        _without_position(x) for x in shown.body.splitlines()
    ]


# The trace excerpt --------------------------------------------------------------------------


def json_records(block: Block) -> list[dict[str, Any]]:
    """The records of a ```json block: JSON Lines, or one pretty-printed object."""
    try:
        return [json.loads(line) for line in block.body.splitlines() if line.strip()]
    except json.JSONDecodeError:
        return [json.loads(block.body)]


def documented_event_fields() -> dict[str, set[str]]:
    """The event kinds table of trace.md: kind -> the fields it lists."""
    text = (DOCS / "trace.md").read_text(encoding="utf-8")
    section = text.split("## `event`", 1)[1].split("\n## ", 1)[0]
    kinds: dict[str, set[str]] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and re.fullmatch(r"`\w+`", cells[0]):
            kinds[cells[0].strip("`")] = set(re.findall(r"`(\w+)`", cells[2]))
    return kinds


@pytest.fixture(scope="module")
def real_trace(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    path = tmp_path_factory.mktemp("trace") / "x.jsonl"
    assert main(["run", str(ROBOT4), "--duration", "2", "--trace", str(path), "--json"]) == 0
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


def test_the_trace_excerpt_is_verbatim_from_the_command_shown(
    real_trace: list[dict[str, Any]],
) -> None:
    [excerpt] = [b for b in fenced_blocks("trace.md") if (b.marker or "").startswith("excerpt:")]
    assert excerpt.marker == "excerpt: subsume run robots/robot4.yaml --duration 2"
    real_lines = {json.dumps(r, separators=(",", ":"), sort_keys=True) for r in real_trace}
    for line in excerpt.body.splitlines():
        assert line in real_lines, f"not in a fresh 2 s trace: {line[:80]}..."
    assert len(real_trace) == 42


def test_every_record_shown_has_the_fields_of_a_real_one(
    real_trace: list[dict[str, Any]],
) -> None:
    keys = {r["type"]: set(r) for r in real_trace if r["type"] != "event"}
    events = documented_event_fields()
    shown = [r for b in fenced_blocks("trace.md") if b.lang == "json" for r in json_records(b)]
    assert {r["type"] for r in shown} == {"header", "it", "event", "end"}
    for record in shown:
        if record["type"] == "event":
            assert set(record) == {"type", "t", "kind"} | events[record["kind"]], record
        else:
            assert set(record) == keys[record["type"]], record["type"]


_EMIT = re.compile(
    r'\b(?:emit|_event|_behaviour_event|_record)\(\s*"(\w+)"|BackendEvent\([^()]*?,\s*"(\w+)"'
)


def emitted_event_kinds() -> set[str]:
    """Every event kind named where the package records one."""
    kinds = set(get_args(EventKind))
    for path in (REPO / "subsume").rglob("*.py"):
        for a, b in _EMIT.findall(path.read_text(encoding="utf-8")):
            kinds.add(a or b)
    return kinds


def test_every_event_kind_the_code_emits_is_documented() -> None:
    assert {"stuck", "behaviour_failed", "late_iteration", "bulb_reached"} <= emitted_event_kinds()
    assert set(documented_event_fields()) == emitted_event_kinds()


# References to code and to robot4.yaml -------------------------------------------------------

_CODE_REF = re.compile(r"`(subsume(?:\.\w+)*):([\w.]+)`")
_PATH_REF = re.compile(r"`((?:subsume|tests|robots|sims|docs)/[\w/.-]+\.(?:py|yaml|md))`")


def resolve_code(module: str, attr: str) -> bool:
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        if hasattr(obj, part):
            obj = getattr(obj, part)
        elif isinstance(obj, type) and issubclass(obj, BaseModel) and part in obj.model_fields:
            obj = obj.model_fields[part]
        else:
            return False
    return True


@pytest.mark.parametrize("page", PAGES)
def test_every_code_reference_exists(page: str) -> None:
    text = (DOCS / page).read_text(encoding="utf-8")
    missing = [f"{m}:{a}" for m, a in _CODE_REF.findall(text) if not resolve_code(m, a)]
    assert not missing, f"{page} names code that does not exist: {missing}"
    paths = [p for p in _PATH_REF.findall(text) if not (REPO / p).exists()]
    assert not paths, f"{page} names files that do not exist: {paths}"


def resolve_key(data: Any, path: str) -> bool:
    """Whether ``behaviours[goal_seeking].params.moves`` (``[*]``: every entry) exists."""
    step = re.match(r"(\w+)(?:\[([\w*]+)\])?(?:\.(.*))?$", path)
    assert step, path
    key, pick, rest = step.groups()
    if not isinstance(data, dict) or key not in data:
        return False
    value = data[key]
    if pick is not None:
        entries = [e for e in value if pick == "*" or e.get("name") == pick]
        if not entries:
            return False
        return all(rest is None or resolve_key(e, rest) for e in entries)
    return rest is None or resolve_key(value, rest)


def test_robot4_md_maps_every_seed_sentence_to_keys_that_exist() -> None:
    data = yaml.safe_load(ROBOT4.read_text(encoding="utf-8"))
    rows = [
        [c.strip() for c in line.strip().strip("|").split("|")]
        for line in (DOCS / "robot4.md").read_text(encoding="utf-8").splitlines()
        if re.match(r"^\| \d+ \|", line)
    ]
    assert [int(r[0]) for r in rows] == list(range(1, 54))  # every sentence of 1.0 to 3.0
    assert all(r[1].startswith('"') and r[1].endswith('"') for r in rows)
    for row in rows:
        for token in re.findall(r"`([^`]+)`", row[2]):
            top = re.match(r"\w+", token)
            if top and top.group(0) in data and re.fullmatch(r"[\w.\[\]*]+", token):
                assert resolve_key(data, token), f"sentence {row[0]}: no key {token} in robot4"


def test_observing_md_shows_the_live_view_that_robot4_seed_1_draws_at_one_minute() -> None:
    # The page's excerpt is the view of a real run: it goes stale when robot4 or the view
    # changes, and this says so (regenerate it with the code below).
    from rich.console import Console

    from subsume import Session
    from subsume.observe.live import render_live, snapshot

    taken: list[Any] = []

    def at(run: Any, state: Any) -> None:
        if state.iteration == 1200:
            taken.append(snapshot(run, state, duration_s=120.0))

    Session(ROBOT4, seed=1, duration_s=60.0, on_iteration=at).run_sync()
    text = io.StringIO()
    Console(file=text, width=100, color_system=None).print(render_live(taken[0]))
    drawn = "\n".join(line.rstrip() for line in text.getvalue().splitlines()).strip()
    marker = "output: render_live at iteration 1200 of robot4, seed 1, on a 100-column console"
    [shown] = [b for b in fenced_blocks("observing.md") if b.marker == marker]
    assert shown.body.strip() == drawn
