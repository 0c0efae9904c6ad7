"""Loading robot and arena files, with every problem reported as FILE:LINE:COL."""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path
from typing import Any

from subsume.core.checks import stack_problems
from subsume.errors import ConfigError
from subsume.schema.loader import Document, read_document, validate_document
from subsume.schema.robot import RobotConfig

__all__ = [
    "check_named_files",
    "file_kind",
    "load_arena",
    "load_robot",
    "named_file_problems",
    "resolve_file_params",
]


def load_robot(path: str | Path) -> RobotConfig:
    """Load and fully check a robot file: fields, references, behaviour types and params."""
    return validate_robot(read_document(path))


def validate_robot(doc: Document) -> RobotConfig:
    """Check a robot file: its ``plugins:`` are imported first, so their types can be named."""
    data = doc.data
    if (
        isinstance(data, dict)
        and not {"robot", "behaviours"} & set(data)
        and {"lamps", "size_m"} & set(data)
    ):
        # Else: one "required field is missing" per robot field, and not a word of why.
        raise ConfigError(
            [
                doc.problem(
                    (),
                    "this is an arena file, not a robot file; run a robot in it with"
                    f" --arena: subsume run robots/robot4.yaml --arena {doc.path}",
                )
            ]
        )
    import_file_plugins(doc)
    resolve_file_params(doc)
    return validate_document(doc, RobotConfig, stack_problems)


def resolve_file_params(doc: Document) -> None:
    """Make each behaviour param that names a file (its type's ``FILE_PARAMS``) absolute,
    taken relative to the robot file, in place."""
    from subsume.core.registry import BEHAVIOURS
    from subsume.errors import PluginError

    data = doc.data
    layers = data.get("behaviours") if isinstance(data, dict) else None
    for layer in layers if isinstance(layers, list) else ():
        params = layer.get("params") if isinstance(layer, dict) else None
        if not isinstance(params, dict) or not isinstance(layer.get("type"), str):
            continue
        try:
            fields = BEHAVIOURS.resolve(layer["type"]).FILE_PARAMS
        except PluginError:
            continue  # reported where the type is named
        for name in fields:
            ref = params.get(name)
            if isinstance(ref, str) and ref:
                params[name] = str(resolve_relative(doc.path, ref))


def import_file_plugins(doc: Document) -> None:
    """Import the modules the file's ``plugins:`` list names, each failure a located problem."""
    from subsume.errors import PluginError
    from subsume.schema.plugins import import_plugins

    data = doc.data
    modules = data.get("plugins") if isinstance(data, dict) else None
    if not isinstance(modules, list):
        return  # absent, or wrong: the model reports it where it is
    problems: list[str] = []
    for i, name in enumerate(modules):
        if not isinstance(name, str):
            continue
        try:
            import_plugins([name], base_dir=doc.path.parent)
        except PluginError as exc:
            problems.append(doc.problem(("plugins", i), str(exc)))
    if problems:
        raise ConfigError(problems)


def load_arena(path: str | Path) -> Any:
    """Load and check an arena file (returns an :class:`~subsume.schema.arena.ArenaConfig`)."""
    return validate_arena(read_document(path))


def validate_arena(doc: Document) -> Any:
    from subsume.schema.arena import ArenaConfig

    import_file_plugins(doc)
    return validate_document(doc, ArenaConfig)


def file_kind(doc: Document) -> str:
    """``"robot"`` or ``"arena"``, judged by the top-level keys."""
    data = doc.data
    if isinstance(data, dict):
        if "robot" in data or "behaviours" in data:
            return "robot"
        if "lamps" in data or "size_m" in data:
            return "arena"
    raise ConfigError(
        [doc.problem((), "neither a robot file (no 'robot' key) nor an arena file (no 'lamps')")]
    )


def resolve_relative(base_file: str | Path, ref: str) -> Path:
    """A path named inside a file, taken relative to that file's folder."""
    p = Path(ref)
    return p if p.is_absolute() else Path(base_file).parent / p


def named_file_problems(
    config: RobotConfig, doc: Document, *, given: Collection[str] = ()
) -> list[str]:
    """Every file the robot file names that is not there, each on the line that names it.

    ``given``: fields the command line overrides (``--arena``), not looked for. A named arena
    that is there is checked too, its problems in its own file.
    """
    backend = config.backend
    problems: list[str] = []
    for name in type(backend).FILE_FIELDS:
        ref = getattr(backend, name, None)
        if not isinstance(ref, str) or name in given:
            continue
        path = resolve_relative(doc.path, ref)
        if not path.is_file():
            problems.append(
                doc.problem(
                    ("backend", name),
                    f"no such file '{ref}' (looked for {path}); the path is relative to this"
                    " file: is it spelt right?",
                )
            )
        elif name == "arena":
            try:
                validate_arena(read_document(path))
            except ConfigError as exc:
                problems.extend(exc.problems)
    return problems


def check_named_files(
    config: RobotConfig, robot_file: str | Path, *, given: Collection[str] = ()
) -> None:
    """Raise :class:`ConfigError` with :func:`named_file_problems`, if there are any."""
    backend = config.backend
    refs = [getattr(backend, n, None) for n in type(backend).FILE_FIELDS if n not in given]
    if not any(isinstance(ref, str) for ref in refs):
        return  # nothing named: the file need not be read again
    problems = named_file_problems(config, read_document(robot_file), given=given)
    if problems:
        raise ConfigError(problems)
