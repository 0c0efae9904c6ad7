"""``--set`` and ``--sweep``: changing fields of a robot file from the command line.

A field is addressed by its dotted path in the file: ``body.radius_m``,
``motor.duty.0.off_every`` (a list index), and behaviours by their name:
``behaviours.goal_seeking.params.ambient``. Values are YAML (``0.35``, ``[25, -25]``,
``{a: 1}``, ``arc_left``). The modified document is validated exactly like the file
itself, and every problem still points at the file's line where the path exists:

>>> from subsume.schema.loader import parse_document
>>> from pathlib import Path
>>> doc = parse_document("a: {b: [1, 2]}\\nc: 3\\n", Path("x.yaml"))
>>> new = apply_overrides(doc, [parse_set("a.b.1=5"), parse_set("d=[1, 2]")])
>>> new.data
{'a': {'b': [1, 5]}, 'c': 3, 'd': [1, 2]}
>>> parse_sweep("a.b.0=1,[2, 3],x").values
[1, [2, 3], 'x']
"""

from __future__ import annotations

import copy
import itertools
import json
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import yaml

from subsume.errors import ConfigError, UsageError
from subsume.schema.loader import Document, Loc, kind_of

__all__ = [
    "OverriddenDocument",
    "Override",
    "Sweep",
    "apply_overrides",
    "combinations",
    "format_value",
    "parse_set",
    "parse_sweep",
]

Option = Literal["--set", "--sweep"]


def format_value(value: Any) -> str:
    """A value as one would type it after ``=``: ``0.35``, ``[25, -25]``, ``arc_left``."""
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(", ", ": "), default=str)


@dataclass(frozen=True)
class Override:
    """One field set to one value, from ``--set`` or one value of a ``--sweep``."""

    option: Option
    #: The dotted path as typed, split at the dots.
    path: tuple[str, ...]
    value: Any
    #: The value as typed, when known (``--set``); shown in messages.
    text: str | None = None

    @property
    def path_text(self) -> str:
        return ".".join(self.path)

    def __str__(self) -> str:
        shown = self.text if self.text is not None else format_value(self.value)
        return f"{self.option} {self.path_text}={shown}"


@dataclass(frozen=True)
class Sweep:
    """``--sweep PATH=V1,V2,...``: one field, the values it takes in turn."""

    path: tuple[str, ...]
    values: list[Any]

    @property
    def path_text(self) -> str:
        return ".".join(self.path)

    def overrides(self) -> list[Override]:
        return [Override("--sweep", self.path, v) for v in self.values]


def _split(text: str, option: Option) -> tuple[tuple[str, ...], str]:
    path_text, eq, value_text = text.partition("=")
    path_text = path_text.strip()
    if not eq:
        raise UsageError(f"{option} {text}: expected FIELD.PATH=VALUE")
    parts = tuple(path_text.split("."))
    if not path_text or any(not p.strip() for p in parts):
        raise UsageError(f"{option} {text}: the field path is empty or has an empty part")
    return tuple(p.strip() for p in parts), value_text


def _yaml(text: str, what: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        detail = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise UsageError(f"{what}: the value is not valid YAML ({detail})") from None


def parse_set(text: str) -> Override:
    """Parse ``FIELD.PATH=VALUE``; the value is a YAML scalar or flow value."""
    path, value_text = _split(text, "--set")
    return Override("--set", path, _yaml(value_text, f"--set {text}"), value_text)


def parse_sweep(text: str) -> Sweep:
    """Parse ``FIELD.PATH=V1,V2,...``; commas inside ``[...]`` or ``{...}`` do not split."""
    path, value_text = _split(text, "--sweep")
    if not value_text.strip():
        raise UsageError(f"--sweep {text}: no values after '='")
    values = _yaml(f"[{value_text}]", f"--sweep {text}")
    if not isinstance(values, list) or not values:
        raise UsageError(f"--sweep {text}: expected V1,V2,... after '='")
    return Sweep(path, values)


def combinations(sets: Sequence[Override], sweeps: Sequence[Sweep]) -> list[list[Override]]:
    """Every combination of one value per sweep (the first sweep varies slowest).

    Each combination is the ``--set`` overrides followed by one override per sweep. The same
    field in two sweeps is a :class:`UsageError`.
    """
    seen: set[str] = set()
    for sw in sweeps:
        if sw.path_text in seen:
            raise UsageError(f"--sweep {sw.path_text}: the same field is swept twice")
        seen.add(sw.path_text)
    product: Iterator[tuple[Override, ...]] = itertools.product(*(s.overrides() for s in sweeps))
    return [[*sets, *combo] for combo in product]


class OverriddenDocument(Document):
    """A robot document with overrides applied; problems name the override they concern."""

    def __init__(
        self,
        base: Document,
        data: Any,
        marks: dict[Loc, tuple[int, int]],
        applied: list[tuple[Loc, Override]],
    ) -> None:
        super().__init__(base.path, data, marks)
        self.base = base
        #: Each override with the concrete path (list indices, not names) it set.
        self.applied = applied

    def problem(self, loc: Loc, message: str) -> str:
        line = super().problem(loc, message)
        related = [o for at, o in self.applied if loc and _related(at, loc)]
        if not related:
            related = [o for _, o in self.applied]
        if not related:
            return line
        return f"{', '.join(str(o) for o in related)}: {line}"


def _related(a: Loc, b: Loc) -> bool:
    n = min(len(a), len(b))
    return a[:n] == b[:n]


def apply_overrides(doc: Document, overrides: Sequence[Override]) -> OverriddenDocument:
    """A copy of ``doc`` with each override applied in turn (later ones win).

    Mappings along the path that the file leaves out are created (``params`` of a behaviour
    that has none); whether the resulting keys are allowed is for validation to say. A path
    through a scalar, a behaviour name that does not exist or a list index out of range is
    a :class:`ConfigError` naming the override and pointing at the file.
    """
    data = copy.deepcopy(doc.data)
    marks = dict(doc.marks)
    applied: list[tuple[Loc, Override]] = []
    for ov in overrides:
        if not isinstance(data, dict):
            raise ConfigError([f"{ov}: {doc.problem((), 'the file is not a mapping')}"])
        loc = _set(doc, data, marks, ov)
        applied.append((loc, ov))
    return OverriddenDocument(doc, data, marks, applied)


def _set(
    doc: Document, data: dict[str, Any], marks: dict[Loc, tuple[int, int]], ov: Override
) -> Loc:
    def fail(loc: Loc, message: str) -> ConfigError:
        return ConfigError([f"{ov}: {Document(doc.path, data, marks).problem(loc, message)}"])

    node: Any = data
    loc: Loc = ()
    for i, part in enumerate(ov.path):
        last = i == len(ov.path) - 1
        key: str | int
        if isinstance(node, dict):
            key = part
            if last:
                _replace(marks, (*loc, key), ov.value)
                node[key] = copy.deepcopy(ov.value)
                return (*loc, key)
            if key not in node or node[key] is None:
                # A mapping the file leaves out (or leaves empty): create it.
                marks.setdefault((*loc, key), Document(doc.path, data, marks).where(loc))
                node[key] = {}
        elif isinstance(node, list):
            key = _list_key(node, part, loc, fail)
        else:
            raise fail(
                loc, f"is {kind_of(node)} ({format_value(node)}), so it has no field '{part}'"
            )
        if last:
            assert isinstance(key, int)
            _replace(marks, (*loc, key), ov.value)
            node[key] = copy.deepcopy(ov.value)
            return (*loc, key)
        node = node[key]
        loc = (*loc, key)
    raise AssertionError("unreachable: a path has at least one part")  # pragma: no cover


def _list_key(node: list[Any], part: str, loc: Loc, fail: Callable[[Loc, str], ConfigError]) -> int:
    entries = f"entries 0..{len(node) - 1}" if node else "no entries"
    if part.lstrip("-").isdigit():
        index = int(part)
        if not 0 <= index < len(node):
            raise fail(loc, f"no entry {index} (the list has {entries})")
        return index
    names = [item.get("name") for item in node if isinstance(item, dict)]
    if part in names:
        return names.index(part)
    if any(isinstance(n, str) for n in names):
        known = ", ".join(str(n) for n in names if isinstance(n, str))
        what = "behaviour" if loc == ("behaviours",) else "entry"
        raise fail(loc, f"no {what} named '{part}' (names: {known})")
    raise fail(loc, f"is a list: address its entries by index ({entries}), not '{part}'")


def _replace(marks: dict[Loc, tuple[int, int]], loc: Loc, value: Any) -> None:
    """Marks for a value put at ``loc``: every path inside it points where ``loc`` is."""
    pos = marks.get(loc) or _nearest(marks, loc)
    n = len(loc)
    for stale in [k for k in marks if len(k) > n and k[:n] == loc]:
        del marks[stale]
    marks[loc] = pos
    for sub in _paths(value):
        marks[(*loc, *sub)] = pos


def _nearest(marks: dict[Loc, tuple[int, int]], loc: Loc) -> tuple[int, int]:
    for n in range(len(loc), -1, -1):
        mark = marks.get(tuple(loc[:n]))
        if mark is not None:
            return mark
    return (1, 1)


def _paths(value: Any) -> Iterator[Loc]:
    if isinstance(value, dict):
        for k, v in value.items():
            key: str | int = k if isinstance(k, int) else str(k)
            yield (key,)
            for sub in _paths(v):
                yield (key, *sub)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield (i,)
            for sub in _paths(v):
                yield (i, *sub)
