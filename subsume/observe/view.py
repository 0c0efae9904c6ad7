"""``subsume view TRACE -o FILE.html``: a self-contained HTML page that replays a run.

The page needs no network and no server: its CSS and JavaScript are inline and the trace is
embedded in it as compact, column-wise JSON (see :func:`build_view_data`). It draws the
arena and the robot on a ``<canvas>``, plays the run back at a chosen speed, scrubs with a
slider, shows the winner of every iteration on a clickable timeline and, for the current
instant, every behaviour's proposal, the sensor readings and the motor output. See
``docs/replay.md``.
"""

from __future__ import annotations

import argparse
import html
import json
import math
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.errors import TraceError, UsageError
from subsume.outputs import FileOutput, add_force_option, output_path

if TYPE_CHECKING:
    from subsume.observe.trace_data import TraceData

from subsume.argtypes import number

__all__ = [
    "DEFAULT_MAX_FRAMES",
    "VIEW_FORMAT",
    "ViewResult",
    "add_parsers",
    "build_view_data",
    "render_html",
    "write_view",
]

VIEW_FORMAT = "subsume-view/1"
#: Iterations kept in a page before it is downsampled: a 300 s robot4 run at 20 Hz has 6,000.
DEFAULT_MAX_FRAMES = 20_000
#: Events kept in a page; later ones are counted, not embedded.
MAX_EVENTS = 20_000
_DATA_TOKEN = "__SUBSUME_DATA__"
_TITLE_TOKEN = "__SUBSUME_TITLE__"
# Decimals kept in the page: millimetres and milliradians for poses, readings to 1e-4.
_POSE_DECIMALS = 3
_VALUE_DECIMALS = 4


@dataclass(frozen=True)
class ViewResult:
    """What :func:`write_view` wrote."""

    path: Path
    frames: int
    iterations: int
    stride: int
    bytes: int
    #: False when the trace had no ``end`` record (the run was cut off).
    complete: bool


def _rounded(value: Any, decimals: int) -> Any:
    if isinstance(value, bool) or value is None or isinstance(value, int | str):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        r = round(value, decimals)
        return int(r) if r == int(r) and abs(r) < 2**53 else r
    if isinstance(value, list | tuple):
        return [_rounded(v, decimals) for v in value]
    if isinstance(value, dict):
        return {str(k): _rounded(v, decimals) for k, v in value.items()}
    return str(value)


def _proposal_label(value: Any) -> str | None:
    """A proposal as shown: its move name, ``[left, right]`` for raw powers, or ``None``."""
    if value is None:
        return None
    if isinstance(value, str):
        return value
    if (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        return f"[{value[0]:.2f}, {value[1]:.2f}]"
    return json.dumps(value, sort_keys=True)


class _Table:
    """Distinct strings, each given a small index (``-1`` stands for ``None``)."""

    def __init__(self) -> None:
        self.items: list[str] = []
        self._index: dict[str, int] = {}

    def index(self, label: str | None) -> int:
        if label is None:
            return -1
        found = self._index.get(label)
        if found is None:
            found = self._index[label] = len(self.items)
            self.items.append(label)
        return found


def _sensor_meta(trace: TraceData) -> dict[str, dict[str, Any]]:
    """Kind and how to draw each sensor (bars, beams, marks), asked of its kind."""
    from subsume.observe.sensor_views import sensor_views, view_meta

    views = sensor_views(trace.header)
    out: dict[str, dict[str, Any]] = {}
    for name, kind in trace.sensor_kinds.items():
        meta: dict[str, Any] = {"kind": kind}
        if name in views:
            meta.update(view_meta(views[name]))
        out[name] = meta
    return out


def _column(values: Any, decimals: int) -> list[Any]:
    """A numpy column (or ``(n, m)`` block) as JSON-ready lists, NaN as ``null``."""
    return [_rounded(v, decimals) for v in values.tolist()]


def build_view_data(trace: TraceData, *, max_frames: int = DEFAULT_MAX_FRAMES) -> dict[str, Any]:
    """The page's data: the arena, the behaviours and one column per field of the frames.

    A frame is one control iteration; when a trace has more than ``max_frames`` iterations
    every ``stride``-th one is kept (and always the last). Per-frame columns: ``t``, ``k``,
    ``x``/``y``/``h`` (``null`` where the backend knows no pose), ``winner`` (index into
    ``behaviours``, ``-1`` for nobody), ``move`` (index into ``moves``), ``proposals`` (per
    behaviour, an index into ``labels`` or ``-1``), ``sensors`` (per sensor), ``motor``
    (``[left, right]``), ``gated`` (``0``/``1``) and ``lit`` (the lit lamp, ``-1``: none).
    """
    import numpy as np

    from subsume.observe.trace_data import NONE

    if max_frames < 2:
        raise UsageError(f"--max-frames must be at least 2, got {max_frames}")
    n = trace.n
    if n == 0:
        raise TraceError(f"{trace.path}: no control iterations in this trace, nothing to replay")
    # Every stride-th iteration and the last: at most max_frames frames.
    stride = max(1, math.ceil((n - 1) / (max_frames - 1))) if n > max_frames else 1
    picked = list(range(0, n, stride))
    if picked[-1] != n - 1:
        picked.append(n - 1)
    rows = np.asarray(picked, dtype=np.int64)

    labels, moves = _Table(), _Table()
    names = trace.names
    pose = trace.pose
    if pose is None:
        xs: list[Any] = [None] * len(picked)
        ys: list[Any] = xs
        hs: list[Any] = xs
    else:
        xs = _column(pose[rows, 0], _POSE_DECIMALS)
        ys = _column(pose[rows, 1], _POSE_DECIMALS)
        hs = _column(pose[rows, 2], _POSE_DECIMALS)

    events: list[dict[str, Any]] = []
    for e in trace.events[:MAX_EVENTS]:
        item = {"t": _rounded(e.t, 5), "kind": e.kind}
        item.update({k: _rounded(v, _VALUE_DECIMALS) for k, v in e.data.items()})
        events.append(item)

    arena = trace.arena.raw if trace.arena is not None else None
    colours = trace.colours
    return {
        "format": VIEW_FORMAT,
        "source": str(trace.path),
        "robot": trace.header.get("robot"),
        "seed": trace.header.get("seed"),
        "backend": trace.backend_type,
        "arena": _rounded(arena, 5) if isinstance(arena, dict) else None,
        "body_radius_m": trace.body_radius_m if trace.body_radius_m is not None else 0.12,
        "control_period_s": trace.period_s,
        "behaviours": [
            {"name": b.name, "priority": b.priority, "type": b.type, "colour": colours[b.name]}
            for b in trace.behaviours
        ],
        "none_colour": colours[NONE],
        "sensor_meta": _sensor_meta(trace),
        "end": None if trace.end is None else _rounded(trace.end, 5),
        "iterations": n,
        "stride": stride,
        "t": _column(trace.t[rows], 5),
        "k": trace.k[rows].tolist(),
        "x": xs,
        "y": ys,
        "h": hs,
        "winner": trace.winner_index[rows].tolist(),
        "move": [moves.index(trace.moves[i] or None) for i in picked],
        "moves": moves.items,
        "proposals": [
            [labels.index(_proposal_label(trace.proposals[name][i])) for i in picked]
            for name in names
        ],
        "labels": labels.items,
        "sensor_names": list(trace.sensors),
        "sensors": {
            name: _column(values[rows], _VALUE_DECIMALS) for name, values in trace.sensors.items()
        },
        "motor": _column(trace.motor[rows], _VALUE_DECIMALS),
        "gated": trace.gated[rows].astype(np.int64).tolist(),
        "lit": trace.lit_lamp[rows].tolist(),
        "events": events,
        "dropped_events": max(len(trace.events) - MAX_EVENTS, 0),
    }


def _template() -> str:
    return resources.files("subsume.observe").joinpath("view_template.html").read_text("utf-8")


def render_html(data: dict[str, Any], *, title: str | None = None) -> str:
    """The page: the template with ``data`` embedded as JSON (safe inside ``<script>``)."""
    payload = json.dumps(data, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    # Inside <script>, "</script>" or "<!--" would end or confuse the element: "<" only
    # occurs inside JSON strings, where "\u003c" means the same.
    payload = payload.replace("<", "\\u003c").replace("\u2028", "\\u2028")
    payload = payload.replace("\u2029", "\\u2029")
    if title is None:
        robot = data.get("robot") or "run"
        title = f"subsume replay: {robot}, seed {data.get('seed')}"
    page = _template().replace(_TITLE_TOKEN, html.escape(title))
    before, token, after = page.partition(_DATA_TOKEN)
    if not token:
        raise RuntimeError("view_template.html has no data placeholder")
    return before + payload + after


def write_view(
    trace: str | Path,
    output: str | Path | FileOutput,
    *,
    max_frames: int = DEFAULT_MAX_FRAMES,
) -> ViewResult:
    """Read ``trace`` and write its replay page to ``output`` (whole, or not at all)."""
    from subsume.observe.trace_data import load_trace

    target = FileOutput.of(output, what="the page", inputs=[trace])
    data = build_view_data(load_trace(trace), max_frames=max_frames)
    text = render_html(data)
    target.write_text(text)
    return ViewResult(
        path=target.path,
        frames=len(data["t"]),
        iterations=int(data["iterations"]),
        stride=int(data["stride"]),
        bytes=len(text.encode("utf-8")),
        complete=data["end"] is not None,
    )


def cmd_view(args: argparse.Namespace) -> int:
    output: Path = args.output if args.output is not None else args.trace.with_suffix(".html")
    target = FileOutput.check(output, what="the page", inputs=[args.trace], force=args.force)
    result = write_view(args.trace, target, max_frames=args.max_frames)
    if not result.complete:
        print(
            f"subsume: warning: {args.trace}: no 'end' record (the run was cut off);"
            " the page replays what the trace holds",
            file=sys.stderr,
        )
    from subsume.text import plural

    every = f", 1 in {result.stride} iterations" if result.stride > 1 else ""
    print(
        f"{result.path}: replay of {plural(result.iterations, 'iteration')}"
        f" ({plural(result.frames, 'frame')}"
        f"{every}), {result.bytes / 1024:.0f} KiB"
    )
    return 0


def add_parsers(subparsers: Any) -> None:
    """Register ``subsume view``."""
    p = subparsers.add_parser(
        "view",
        help="write a self-contained HTML page that replays a trace",
        description="Write one HTML file (no network needed) that replays a run's trace.",
    )
    p.add_argument("trace", type=Path, help="a trace written by 'subsume run --trace'")
    p.add_argument(
        "-o",
        "--output",
        type=output_path,
        default=None,
        help="the page (default: TRACE with .html)",
    )
    add_force_option(p)
    p.add_argument(
        "--max-frames",
        type=number(int, ge=2),
        default=DEFAULT_MAX_FRAMES,
        help=f"keep at most this many iterations, evenly spaced (default {DEFAULT_MAX_FRAMES})",
    )
    p.set_defaults(func=cmd_view)
