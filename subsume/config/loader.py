"""Safe YAML loading that remembers where every value came from.

Every problem is reported as ``FILE:LINE:COL: field.path: message``, one per line.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from subsume.errors import ConfigError

Loc = tuple[str | int, ...]
M = TypeVar("M", bound=BaseModel)


class Document:
    """A parsed YAML file: its data, and the (line, column) of every path in it."""

    def __init__(self, path: Path, data: Any, marks: dict[Loc, tuple[int, int]]) -> None:
        self.path = path
        self.data = data
        self.marks = marks

    def where(self, loc: Loc) -> tuple[int, int]:
        """Line and column of the longest prefix of ``loc`` present in the file (1-based)."""
        for n in range(len(loc), -1, -1):
            mark = self.marks.get(tuple(loc[:n]))
            if mark is not None:
                return mark
        return (1, 1)

    def at(self, loc: Loc) -> Any:
        """The value at ``loc``, or None where the path does not exist."""
        data = self.data
        for part in loc:
            if isinstance(data, dict) and part in data:
                data = data[part]
            elif isinstance(data, list) and isinstance(part, int) and 0 <= part < len(data):
                data = data[part]
            else:
                return None
        return data

    def problem(self, loc: Loc, message: str) -> str:
        line, col = self.where(loc)
        field = ".".join(str(p) for p in loc) or "<root>"
        return _one_line(f"{self.path}:{line}:{col}: {field}: {message}")


class _Loader(yaml.SafeLoader):
    """SafeLoader that records the start mark of every constructed node by path."""


def _construct(
    loader: _Loader, node: yaml.Node, loc: Loc, marks: dict[Loc, tuple[int, int]]
) -> Any:
    marks.setdefault(loc, (node.start_mark.line + 1, node.start_mark.column + 1))
    if isinstance(node, yaml.MappingNode):
        loader.flatten_mapping(node)
        result: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            if not isinstance(key, str | int | float | bool) and key is not None:
                raise ConfigError([_fmt(loader.name, key_node, loc, "keys must be plain scalars")])
            if key in result:
                raise ConfigError([_fmt(loader.name, key_node, (*loc, str(key)), "duplicate key")])
            child: Loc = (*loc, key if isinstance(key, int) else str(key))
            marks[child] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            result[key] = _construct(loader, value_node, child, marks)
        return result
    if isinstance(node, yaml.SequenceNode):
        return [_construct(loader, item, (*loc, i), marks) for i, item in enumerate(node.value)]
    return loader.construct_object(node, deep=True)


def _fmt(name: str, node: yaml.Node, loc: Loc, message: str) -> str:
    field = ".".join(str(p) for p in loc) or "<root>"
    line, col = node.start_mark.line + 1, node.start_mark.column + 1
    return _one_line(f"{name}:{line}:{col}: {field}: {message}")


#: Characters that split a line for Python's ``str.splitlines`` (and so for most tools).
_LINE_BREAKS = re.compile("[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


def _one_line(problem: str) -> str:
    """A problem stays one line even when a key or value in it holds a line break."""
    return _LINE_BREAKS.sub(lambda m: m.group().encode("unicode_escape").decode(), problem)


def read_document(path: str | Path) -> Document:
    """Parse a YAML file safely, keeping positions; raise :class:`ConfigError` on any problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError([f"{p}:1:1: <root>: file not found"]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError([f"{p}:1:1: <root>: cannot read file ({exc})"]) from None
    return parse_document(text, p)


_YAML_BREAK = re.compile("\r\n|[\r\n\x85\u2028\u2029]")


def _line_col(text: str, index: int) -> tuple[int, int]:
    """1-based line and column of character ``index``, counting lines as YAML does."""
    breaks = list(_YAML_BREAK.finditer(text, 0, index))
    line_start = breaks[-1].end() if breaks else 0
    return len(breaks) + 1, index - line_start + 1


def parse_document(text: str, path: Path) -> Document:
    """Parse YAML ``text`` as if it came from ``path``."""
    try:
        loader = _Loader(text)
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow (NUL, BEL)
        line, col = _line_col(text, exc.position)
        what = f"unacceptable character #x{exc.character:04x}: {exc.reason}"
        raise ConfigError([f"{path}:{line}:{col}: <yaml>: {what}"]) from None
    loader.name = str(path)
    marks: dict[Loc, tuple[int, int]] = {}
    try:
        node = loader.get_single_node()
        data = _construct(loader, node, (), marks) if node is not None else None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        what = exc.problem or exc.context or "invalid YAML"
        raise ConfigError([_one_line(f"{path}:{line}:{col}: <yaml>: {what}")]) from None
    except yaml.YAMLError as exc:
        what = " ".join(str(exc).split())  # one line, whatever PyYAML wrote
        raise ConfigError([f"{path}:1:1: <yaml>: {what}"]) from None
    finally:
        loader.dispose()
    return Document(path, data, marks)


def _message(err: Any) -> str:
    kind = err.get("type", "")
    msg = str(err.get("msg", "invalid value"))
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "required field is missing"
    msg = msg.removeprefix("Value error, ")
    if "input" in err and kind not in ("missing",) and not isinstance(err["input"], dict | list):
        return f"{msg} (got {err['input']!r})"
    return msg


def _clean_loc(loc: tuple[Any, ...]) -> Loc:
    # pydantic adds discriminator tags and function names to locations; drop those that
    # are not keys of the document so that paths read like the file.
    return tuple(p for p in loc if isinstance(p, int) or not str(p).startswith(("function-",)))


def validation_problems(doc: Document, exc: ValidationError, prefix: Loc = ()) -> list[str]:
    """Turn a pydantic error into ``FILE:LINE:COL: field: message`` lines."""
    problems = []
    for err in exc.errors(include_url=False):
        loc = _strip_tags(doc, (*prefix, *_clean_loc(tuple(err["loc"]))))
        problems.append(doc.problem(loc, _message(err)))
    return problems


def _strip_tags(doc: Document, loc: Loc) -> Loc:
    """Drop union tags (``light`` in ``sensors.l.light.count``) that are not keys of the file."""
    kept: list[str | int] = []
    for i, part in enumerate(loc):
        here = (*kept, part)
        is_last = i == len(loc) - 1
        if here in doc.marks or part == "[key]":
            kept.append(part)
        elif _is_tag(doc.at(tuple(kept)), part) or (
            not is_last and (*kept, loc[i + 1]) in doc.marks
        ):
            continue
        else:
            kept.append(part)
    return tuple(p for p in kept if p != "[key]")


def _is_tag(data: Any, part: str | int) -> bool:
    return isinstance(data, dict) and any(data.get(k) == part for k in ("kind", "type"))


def load_model(
    path: str | Path,
    model: type[M],
    extra_checks: Callable[[M], list[tuple[Loc, str]]] | None = None,
) -> tuple[M, Document]:
    """Load ``path`` and validate it as ``model``; every problem becomes a :class:`ConfigError`."""
    doc = read_document(path)
    return validate_document(doc, model, extra_checks), doc


def validate_document(
    doc: Document,
    model: type[M],
    extra_checks: Callable[[M], list[tuple[Loc, str]]] | None = None,
) -> M:
    """Validate a parsed document as ``model``, with cross-reference checks afterwards."""
    if not isinstance(doc.data, dict):
        got = "an empty file" if doc.data is None else f"a {type(doc.data).__name__}"
        raise ConfigError([doc.problem((), f"expected a mapping of fields, got {got}")])
    try:
        obj = model.model_validate(doc.data)
    except ValidationError as exc:
        raise ConfigError(validation_problems(doc, exc)) from None
    if extra_checks is not None:
        problems = extra_checks(obj)
        if problems:
            raise ConfigError([doc.problem(loc, msg) for loc, msg in problems])
    return obj
