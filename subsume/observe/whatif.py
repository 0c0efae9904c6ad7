"""``subsume whatif``: run a trace's robot, arena and seed again with some fields changed.

A simulated run is a pure function of the robot file, the arena file and the seed (see
``docs/trace.md``), so running them again gives the same trace, byte for byte, and running
them with one field changed shows exactly what that field does. The trace's header names
the files (``robot_file``, ``arena_file``), the duration asked for (``duration_s``) and the
digest of the validated robot config (``config_sha256``); a run that cannot be reproduced
(on hardware, or from files that changed since) is refused with a one-line reason.

>>> change = "behaviours.bucket_avoidance.params.threshold_m=0.45"
>>> rerun = whatif(load_trace("/tmp/t.jsonl"), [change], "/tmp/w.jsonl")  # doctest: +SKIP
>>> rerun.path  # doctest: +SKIP
PosixPath('/tmp/w.jsonl')
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from subsume.errors import SubsumeError
from subsume.observe.trace_data import TraceData

__all__ = ["NotReproducible", "Rerun", "whatif"]

#: How a run that ended early (interrupted) is re-run: up to the instant it stopped.
_INTERRUPTED = frozenset({"sighup", "sigint", "sigquit", "sigterm", "stopped", "cancelled"})


class NotReproducible(SubsumeError):
    """The trace's run cannot be run again exactly (hardware, or changed files)."""

    exit_code = 2


@dataclass(frozen=True)
class Rerun:
    """The run made again: its trace and the changes it was made with."""

    path: Path
    #: The ``--set`` texts, as given.
    sets: tuple[str, ...]
    duration_s: float


def _canonical(value: Any) -> Any:
    """``value`` as it reads back from JSON: tuples become lists, keys strings."""
    return json.loads(json.dumps(value, sort_keys=True))


def _same_firmware(where: Path, backend: dict[str, Any]) -> str:
    """The firmware a firmware-backend run ran, if it is still there and unchanged."""
    import hashlib

    elf = backend.get("elf")
    if not elf or not Path(elf).is_file():
        raise NotReproducible(
            f"{where}: its firmware {elf} is not there: build it again (make -C firmware)"
        )
    if hashlib.sha256(Path(elf).read_bytes()).hexdigest() != backend.get("elf_sha256"):
        raise NotReproducible(
            f"{where}: the firmware {elf} changed since this run (its SHA-256 differs from the"
            " trace's elf_sha256); rebuild the one it ran, or record a new trace"
        )
    return str(elf)


def whatif(trace: TraceData, sets: Sequence[str], out: str | Path, *, force: bool = False) -> Rerun:
    """Run ``trace``'s robot, arena and seed again with ``sets`` applied; trace it to ``out``.

    ``out`` is never ``trace``'s own file; ``force`` lets it replace a file that is not a
    trace (:func:`subsume.core.trace.check_trace_target`).

    ``sets`` use the grammar of ``batch --set`` (:mod:`subsume.schema.overrides`). Raises
    :class:`NotReproducible` for a run that cannot be reproduced, and
    :class:`~subsume.errors.ConfigError` for an override the robot file does not take.
    """
    from subsume.core.files import validate_robot
    from subsume.core.session import Session, build_backend
    from subsume.core.trace import TraceWriter, check_trace_target, config_digest
    from subsume.schema.loader import read_document
    from subsume.schema.overrides import apply_overrides, parse_set

    overrides = [parse_set(s) for s in sets]  # a typo is reported before anything runs
    check_trace_target(Path(out), force=force, inputs=[trace.path])
    header = trace.header
    where = trace.path
    if trace.backend_type not in ("sim", "firmware"):
        what = "a run on the robot" if trace.backend_type == "serial" else "not simulated"
        raise NotReproducible(
            f"{where}: {what} ({trace.backend_type} backend): only simulated runs can be"
            " run again; record one with 'subsume run ROBOT --trace FILE'"
        )
    robot_file, arena_file, digest = (
        header.get("robot_file"),
        header.get("arena_file"),
        header.get("config_sha256"),
    )
    if not (robot_file and arena_file and digest):
        raise NotReproducible(
            f"{where}: the header does not name its robot file, arena file and config digest"
            " (a trace from an older subsume, or not from 'subsume run'); run it again with"
            " 'subsume run ROBOT --trace FILE'"
        )
    for kind, name in (("robot", robot_file), ("arena", arena_file)):
        if not Path(name).is_file():
            raise NotReproducible(
                f"{where}: its {kind} file {name} is not there (paths are relative to where"
                " 'subsume run' ran): run whatif from that folder"
            )
    doc = read_document(robot_file)
    original = validate_robot(doc)
    if config_digest(original.model_dump(mode="json")) != digest:
        raise NotReproducible(
            f"{where}: the robot file {robot_file} changed since this run (its config digest"
            " differs from the trace's config_sha256); restore it, or record a new trace"
        )
    seed = trace.seed
    options = {"arena": arena_file}
    kind = trace.backend_type
    if kind == "firmware":
        options["elf"] = _same_firmware(where, header["backend"])
    placed = build_backend(original, backend=kind, seed=seed, options=options).header()
    if _canonical(placed.get("arena")) != _canonical(header["backend"].get("arena")):
        raise NotReproducible(
            f"{where}: the arena file {arena_file} changed since this run (the arena it places"
            " for this seed is not the trace's); restore it, or record a new trace"
        )

    config = validate_robot(apply_overrides(doc, overrides)) if overrides else original
    duration = float(header.get("duration_s") or trace.duration_s)
    if trace.end is not None and trace.end.get("stopped_by") in _INTERRUPTED:
        duration = trace.duration_s  # up to the instant the run was interrupted
    backend = build_backend(config, backend=kind, seed=seed, options=options)
    # The header 'subsume run' wrote, so that a run with no change is byte-identical.
    extra: dict[str, Any] = {"arena_file": arena_file, "robot_file": robot_file}
    if overrides:
        extra["whatif"] = {"trace": str(where), "set": [str(o) for o in overrides]}
    writer = TraceWriter(out, force=force)
    Session(
        config, backend=backend, seed=seed, trace=writer, header=extra, duration_s=duration
    ).run_sync()
    return Rerun(Path(out), tuple(sets), duration)
