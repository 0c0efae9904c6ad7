"""``subsume arena generate``: write a generated arena file (see ``docs/batch.md``).

Listed in :data:`subsume.cli.COMMAND_MODULES`; the generator (and numpy) is imported only
when the command runs.
"""

from __future__ import annotations

import argparse
import shlex
from typing import Any

from subsume.argtypes import number
from subsume.outputs import FileOutput, add_force_option, output_path, print_result
from subsume.text import plural

__all__ = ["add_parsers", "cmd_arena_generate"]

_count = number(int, ge=0)
_side = number(float, ge=1.0, le=50.0)


def add_parsers(subparsers: Any) -> None:
    """Register ``arena generate``."""
    arena = subparsers.add_parser("arena", help="work with arena files")
    sub = arena.add_subparsers(dest="arena_command", required=True, parser_class=type(arena))
    p = sub.add_parser(
        "generate",
        help="write a random arena that is valid and solvable by construction",
        description=(
            "Write the arena of SEED: sides 3-5 m, 3-5 lamps, 4-7 buckets, 3-6 rocks, 0-2"
            " interior walls and ambient light 0.08-0.26 unless given. Every lamp is"
            " reachable, every gap is passable by the robot or closed, and no lamp is"
            " enclosed by buckets."
        ),
    )
    p.add_argument("--seed", type=int, required=True, metavar="N", help="the arena's seed")
    p.add_argument(
        "--class",
        dest="room_class",
        default="open",
        metavar="NAME",
        help="the kind of room: open (the default), rooms, corridor_l, corridor_u, large, dim,"
        " crowded, ring, grid or pockets (docs/robot4.md); other than open, it decides the"
        " room's size and contents",
    )
    p.add_argument("--size-m", type=_side, nargs=2, metavar=("W", "H"), help="width, height")
    p.add_argument("--lamps", type=number(int, ge=1, le=12), metavar="K")
    p.add_argument("--buckets", type=_count, metavar="K")
    p.add_argument("--rocks", type=_count, metavar="K")
    p.add_argument("--walls", type=_count, metavar="K", help="interior walls")
    p.add_argument("--ambient", type=number(float, ge=0), metavar="A", help="room light")
    p.add_argument(
        "-o", "--output", type=output_path, metavar="FILE", help="arena file (default: stdout)"
    )
    add_force_option(p)
    p.set_defaults(func=cmd_arena_generate)


def cmd_arena_generate(args: argparse.Namespace) -> int:
    from subsume.schema.generate import generate_arena

    out = None
    if args.output is not None:
        out = FileOutput.check(
            args.output,
            what="the arena file",
            formats=(".yaml", ".yml"),
            kind="arena file",
            force=args.force,
        )
    words = ["subsume", "arena", "generate", "--seed", str(args.seed)]
    if args.room_class != "open":
        from subsume.errors import UsageError
        from subsume.schema.rooms import generate_room

        given = [n for n in ("size_m", "lamps", "buckets", "rocks", "walls", "ambient")]
        given = [n for n in given if getattr(args, n) is not None]
        if given:
            flag = "--" + given[0].replace("_", "-")
            raise UsageError(
                f"{flag} is for open rooms: a --class {args.room_class} room is drawn whole"
            )
        arena = generate_room(args.room_class, args.seed)
        words += ["--class", args.room_class]
        return _write(args, out, arena, words)
    arena = generate_arena(
        args.seed,
        size_m=tuple(args.size_m) if args.size_m else None,
        lamps=args.lamps,
        buckets=args.buckets,
        rocks=args.rocks,
        walls=args.walls,
        ambient=args.ambient,
    )
    if args.size_m:
        words += ["--size-m", *(f"{v:g}" for v in args.size_m)]
    for name in ("lamps", "buckets", "rocks", "walls", "ambient"):
        value = getattr(args, name)
        if value is not None:
            words += [f"--{name}", f"{value:g}"]
    return _write(args, out, arena, words)


def _write(args: argparse.Namespace, out: FileOutput | None, arena: Any, words: list[str]) -> int:
    from subsume.schema.generate import arena_yaml

    text = arena_yaml(arena, shlex.join(words))
    if out is None:
        print_result(text, end="")
    else:
        out.write_text(text)
        print(
            f"{args.output}: {arena.size_m[0]:g} m x {arena.size_m[1]:g} m,"
            f" {plural(len(arena.lamps), 'lamp')}, {plural(len(arena.buckets), 'bucket')},"
            f" {plural(len(arena.rocks), 'rock')}, {plural(len(arena.walls), 'wall')},"
            f" ambient {arena.ambient:g}"
        )
    return 0
