"""Argument types for the command line: numbers with bounds and one-line errors, and the
``--set`` option that ``run``, ``batch`` and ``whatif`` share.

>>> positive = number(float, gt=0)
>>> positive("2.5")
2.5
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import TypeVar

__all__ = ["add_set_option", "number", "run_duration", "run_seconds"]

N = TypeVar("N", int, float)


def number(
    kind: type[N],
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
) -> Callable[[str], N]:
    """A parser for an ``int`` or finite ``float`` option within the given bounds."""
    what = "a whole number" if kind is int else "a number"

    def parse(text: str) -> N:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {what}: {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text}")
        if gt is not None and not value > gt:
            raise argparse.ArgumentTypeError(f"must be > {gt:g}, got {text}")
        if ge is not None and le is not None and not ge <= value <= le:
            raise argparse.ArgumentTypeError(f"must be within [{ge:g}, {le:g}], got {text}")
        if ge is not None and value < ge:
            raise argparse.ArgumentTypeError(f"must be at least {ge:g}, got {text}")
        if le is not None and value > le:
            raise argparse.ArgumentTypeError(f"must be at most {le:g}, got {text}")
        return value

    return parse


#: Seconds of a run; the bound is subsume.core.result.MAX_DURATION_S (not imported: it pulls
#: the runtime in).
run_seconds = number(float, gt=0, le=1e9)


def run_duration(text: str) -> float:
    """``--duration`` of a run that may go on until stopped: seconds, or ``inf``."""
    if text.strip().lower() in ("inf", "infinity"):
        return math.inf
    return run_seconds(text)


def add_set_option(parser: argparse.ArgumentParser, help_text: str) -> None:
    """``--set FIELD.PATH=VALUE``, repeatable, into ``args.sets`` (parsed later by
    :mod:`subsume.schema.overrides`, which names a bad one)."""
    parser.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="FIELD.PATH=VALUE",
        help=help_text,
    )
