"""Safe YAML loading that remembers where every value came from.

Every problem is reported as ``FILE:LINE:COL: field.path: message``, one per line.
"""

from __future__ import annotations

import re
import stat
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from subsume.errors import ConfigError
from subsume.suggest import did_you_mean
from subsume.text import printable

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


#: How deep mappings and lists may nest. Robot and arena files need a handful of levels;
#: PyYAML composes recursively and hits Python's recursion limit at about 450.
MAX_DEPTH = 64
#: How many values a file may hold once every alias is expanded. A robot file holds a few
#: hundred; 7 levels of 10 aliases in 380 bytes would expand to 10 million.
MAX_EXPANDED_VALUES = 200_000
_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"


class _Loader(yaml.SafeLoader):
    """SafeLoader that bounds nesting, for the constructor below."""

    _depth = 0

    def compose_node(self, parent: yaml.Node | None, index: yaml.Node | int | None) -> yaml.Node:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark  # type: ignore[no-untyped-call]
                what = f"nested more than {MAX_DEPTH} levels deep; flatten the file"
                raise ConfigError([_at(self.name, mark, "<yaml>", what)])
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _Builder:
    """Turns the node graph into data, once per node, recording where each path starts.

    An alias is the same node as its anchor: it is built once and shared (as
    ``yaml.safe_load`` does), so the work is linear in the file's size. Positions are
    recorded the first time a node is reached; a path through an alias is located at the
    alias's key. The expanded size (each alias counted as a copy) is capped.
    """

    def __init__(self, loader: _Loader) -> None:
        self.loader = loader
        self.marks: dict[Loc, tuple[int, int]] = {}
        #: Each node built so far (by identity): its data and its expanded size in values.
        self._built: dict[int, tuple[Any, int]] = {}

    def build(self, node: yaml.Node, loc: Loc) -> Any:
        return self._node(node, loc)[0]

    def _node(self, node: yaml.Node, loc: Loc) -> tuple[Any, int]:
        self.marks.setdefault(loc, (node.start_mark.line + 1, node.start_mark.column + 1))
        done = self._built.get(id(node))
        if done is not None:  # an alias: the same data again
            return done
        if isinstance(node, yaml.MappingNode):
            out = self._mapping(node, loc)
        elif isinstance(node, yaml.SequenceNode):
            self._check_tag(node, _SEQ_TAG, loc)
            items = [self._node(item, (*loc, i)) for i, item in enumerate(node.value)]
            out = ([v for v, _ in items], 1 + sum(n for _, n in items))
        else:
            out = (self.loader.construct_object(node, deep=True), 1)
        if out[1] > MAX_EXPANDED_VALUES:
            what = (
                f"aliases expand this to more than {MAX_EXPANDED_VALUES:,} values;"
                " use fewer aliases"
            )
            raise ConfigError([self._problem(node, loc, what)])
        self._built[id(node)] = out
        return out

    def _problem(self, node: yaml.Node, loc: Loc, message: str) -> str:
        line, col = self.marks.get(loc, (node.start_mark.line + 1, node.start_mark.column + 1))
        field = ".".join(str(p) for p in loc) or "<root>"
        return _one_line(f"{self.loader.name}:{line}:{col}: {field}: {message}")

    def _check_tag(self, node: yaml.Node, tag: str, loc: Loc) -> None:
        if node.tag != tag:
            what = f"the tag {node.tag} is not supported here; remove it"
            raise ConfigError([_fmt(self.loader.name, node, loc, what)])

    def _mapping(self, node: yaml.MappingNode, loc: Loc) -> tuple[Any, int]:
        self._check_tag(node, _MAP_TAG, loc)
        own = sum(1 for k, _ in node.value if k.tag != "tag:yaml.org,2002:merge")
        self.loader.flatten_mapping(node)  # merged pairs (<<: *base) first, then its own
        merged = len(node.value) - own
        result: dict[Any, Any] = {}
        own_keys: set[Any] = set()
        size = 1
        for i, (key_node, value_node) in enumerate(node.value):
            key = self.loader.construct_object(key_node, deep=True)
            if not isinstance(key, str | int | float | bool) and key is not None:
                what = "keys must be plain scalars"
                raise ConfigError([_fmt(self.loader.name, key_node, loc, what)])
            child: Loc = (*loc, key if isinstance(key, int) else str(key))
            mark = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            if i < merged:
                # A merged key: a later merge and the node's own keys override it.
                self.marks.setdefault(child, mark)
            else:
                if key in own_keys:
                    what = "duplicate key"
                    raise ConfigError([_fmt(self.loader.name, key_node, (*loc, str(key)), what)])
                own_keys.add(key)
                self.marks[child] = mark
            result[key], n = self._node(value_node, child)
            size += n
        return result, size


def _fmt(name: str, node: yaml.Node, loc: Loc, message: str) -> str:
    field = ".".join(str(p) for p in loc) or "<root>"
    return _at(name, node.start_mark, field, message)


def _at(name: str, mark: Any, field: str, message: str) -> str:
    return _one_line(f"{name}:{mark.line + 1}:{mark.column + 1}: {field}: {message}")


#: Characters that split a line for Python's ``str.splitlines`` (and so for most tools).
_LINE_BREAKS = re.compile("[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


def _one_line(problem: str) -> str:
    """A problem stays one line even when a key or value in it holds a line break, and
    prints safely when it holds a terminal escape sequence."""
    return printable(
        _LINE_BREAKS.sub(lambda m: m.group().encode("unicode_escape").decode(), problem)
    )


#: The largest robot or arena file read, in bytes. robot4's is 3 kB; a stack of 5000
#: behaviours is about 0.5 MB.
MAX_FILE_BYTES = 8 * 1024 * 1024


def read_document(path: str | Path) -> Document:
    """Parse a YAML file safely, keeping positions; raise :class:`ConfigError` on any problem.

    Only a regular file is read (a FIFO would block, ``/dev/zero`` never end), and at most
    :data:`MAX_FILE_BYTES` of it.
    """
    p = Path(path)
    try:
        if not stat.S_ISREG(p.stat().st_mode):
            raise ConfigError([f"{p}:1:1: <root>: not a regular file; give the path of a file"])
        with p.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
        if len(raw) > MAX_FILE_BYTES:
            limit = f"{MAX_FILE_BYTES // (1024 * 1024)} MiB"
            raise ConfigError([f"{p}:1:1: <root>: file is larger than {limit}; not a config file"])
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise ConfigError([f"{p}:1:1: <root>: file not found"]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError([f"{p}:1:1: <root>: cannot read file ({exc})"]) from None
    # read_text's universal newlines, which YAML positions and messages were written for
    return parse_document(text.replace("\r\n", "\n").replace("\r", "\n"), p)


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
    builder = _Builder(loader)
    try:
        node = loader.get_single_node()
        data = builder.build(node, ()) if node is not None else None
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
    return Document(path, data, builder.marks)


#: pydantic's words for a section that is not a mapping name its model class ("a valid
#: dictionary or instance of BodyConfig"), which a YAML file cannot give.
_NOT_A_MAPPING = ("model_type", "model_attributes_type", "dataclass_type")


def kind_of(value: object) -> str:
    """How an error names the kind of a value a file gave: "a list", "a number"..."""
    if value is None:
        return "empty (null)"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    return f"a {type(value).__name__}"


def _message(err: Any) -> str:
    kind = err.get("type", "")
    msg = str(err.get("msg", "invalid value"))
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "required field is missing"
    if kind in _NOT_A_MAPPING:
        got = err.get("input")
        scalar = got is not None and not isinstance(got, dict | list | tuple)
        shown = f" ({got!r})" if scalar else ""
        what = "left empty" if got is None else kind_of(got)
        return f"should be a mapping of fields (key: value), not {what}{shown}"
    msg = msg.removeprefix("Value error, ")
    if "input" in err and kind not in ("missing",) and not isinstance(err["input"], dict | list):
        return f"{msg} (got {err['input']!r})"
    return msg


def _clean_loc(loc: tuple[Any, ...]) -> Loc:
    # pydantic adds discriminator tags and function names to locations; drop those that
    # are not keys of the document so that paths read like the file.
    return tuple(p for p in loc if isinstance(p, int) or not str(p).startswith(("function-",)))


def validation_problems(
    doc: Document, exc: ValidationError, prefix: Loc = (), model: type[BaseModel] | None = None
) -> list[str]:
    """Turn a pydantic error into ``FILE:LINE:COL: field: message`` lines.

    With the ``model`` validated, an unknown key gets the closest known one as a hint.
    """
    problems = []
    for err in exc.errors(include_url=False):
        loc = _strip_tags(doc, (*prefix, *_clean_loc(tuple(err["loc"]))))
        message = _message(err)
        if err.get("type") == "extra_forbidden" and model is not None and loc:
            parent = _model_at(model, loc[len(prefix) : -1], doc.at(loc[:-1]))
            if parent is not None:
                message += did_you_mean(loc[-1], parent.model_fields)
        problems.append(doc.problem(loc, message))
    return problems


def _model_at(model: type[BaseModel], loc: Loc, data: Any) -> type[BaseModel] | None:
    """The model that validates the mapping at ``loc`` (None where a union leaves it open).

    ``data`` is that mapping: a union of models is settled by its ``kind`` or ``type`` tag.
    """
    current: Any = model
    for part in loc:
        current = _unwrap(current)
        if typing.get_origin(current) in (list, tuple, dict):
            args = typing.get_args(current)  # ``part`` is an index or a key: its element
            current = args[-1] if typing.get_origin(current) is dict else args[0]
        elif isinstance(current, type) and issubclass(current, BaseModel):
            field = current.model_fields.get(str(part))
            if field is None:
                return None
            current = field.annotation
        else:
            return None
    current = _plugin_model(current, data) or _unwrap(current)
    if isinstance(current, type) and issubclass(current, BaseModel):
        return current
    tag = next(
        (data.get(k) for k in ("kind", "type") if isinstance(data, dict) and k in data), None
    )
    for arg in typing.get_args(current):
        arg = _unwrap(arg)
        if isinstance(arg, type) and issubclass(arg, BaseModel):
            for k in ("kind", "type"):
                f = arg.model_fields.get(k)
                if f is not None and tag is not None and tag in typing.get_args(f.annotation):
                    return arg
    return None


def _plugin_model(annotation: Any, data: Any) -> type[BaseModel] | None:
    """The plug-in model (a sensor kind's, say) that ``data``'s tag picks, if it is one."""
    if typing.get_origin(annotation) is not typing.Annotated or not isinstance(data, dict):
        return None
    for meta in typing.get_args(annotation)[1:]:
        func = getattr(meta, "func", None)
        registry_name = getattr(func, "plugin_registry", None)
        if registry_name is not None:
            from subsume.schema import plugins

            try:
                found = getattr(plugins, registry_name).resolve(data.get(func.plugin_key))  # type: ignore[union-attr]
            except Exception:  # an unknown kind: reported on its own
                return None
            return found if isinstance(found, type) and issubclass(found, BaseModel) else None
    return None


def _unwrap(annotation: Any) -> Any:
    """``X`` out of ``Annotated[X, ...]`` and ``X | None``."""
    while True:
        origin = typing.get_origin(annotation)
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if origin is typing.Annotated:
            annotation = typing.get_args(annotation)[0]
        elif origin in (typing.Union, types.UnionType) and len(args) == 1:
            annotation = args[0]
        else:
            return annotation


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
        raise ConfigError(validation_problems(doc, exc, model=model)) from None
    if extra_checks is not None:
        problems = extra_checks(obj)
        if problems:
            raise ConfigError([doc.problem(loc, msg) for loc, msg in problems])
    return obj
