"""The ``plot``, ``animate``, ``explain`` and ``timeline`` commands (``docs/observing.md``).

Listed in :data:`subsume.cli.COMMAND_MODULES`. Matplotlib is imported only when a command
runs, so ``subsume --help`` and the other commands never load it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from subsume.argtypes import number
from subsume.outputs import PICTURES, PNG_OR_SVG, FileOutput, add_force_option, output_path
from subsume.text import plural, printable

__all__ = ["add_parsers", "cmd_animate", "cmd_explain", "cmd_graph", "cmd_plot", "cmd_timeline"]

_positive = number(float, gt=0)
_dpi = number(int, ge=10, le=1000)
_seconds = number(float, ge=0)


def _trace_parent(dpi: int) -> argparse.ArgumentParser:
    """What the drawings of a trace share: the trace, ``--dpi``, ``--force`` and ``--robot``."""
    trace = argparse.ArgumentParser(add_help=False)
    trace.add_argument("trace", type=Path, help="a trace written by 'subsume run --trace'")
    trace.add_argument("--dpi", type=_dpi, default=dpi, help=f"resolution (default {dpi})")
    add_force_option(trace)
    trace.add_argument(
        "--robot",
        metavar="NAME",
        help="the robot of a team trace (needed for one) (subsume run --arena)",
    )
    return trace


def _window_parent() -> argparse.ArgumentParser:
    window = argparse.ArgumentParser(add_help=False)
    window.add_argument("--start", type=_seconds, default=None, help="from this time, seconds")
    window.add_argument("--end", type=_seconds, default=None, help="to this time, seconds")
    return window


def _output(parser: argparse.ArgumentParser, help_text: str) -> None:
    parser.add_argument("-o", "--output", type=output_path, help=help_text)


def add_parsers(subparsers: Any) -> None:
    """Register ``plot``, ``animate``, ``explain``, ``timeline`` and ``graph``."""
    p = subparsers.add_parser(
        "plot",
        parents=[_trace_parent(dpi=100)],
        help="draw a run from its trace: the path by behaviour, and a timeline",
    )
    _output(p, "image file (default: TRACE with .png)")
    p.set_defaults(func=cmd_plot)

    p = subparsers.add_parser(
        "animate",
        parents=[_trace_parent(dpi=80), _window_parent()],
        help="animate a run from its trace (GIF, or MP4)",
    )
    _output(p, ".gif, or .mp4 with ffmpeg (default: TRACE with .gif)")
    p.add_argument(
        "--speed", type=_positive, default=10.0, help="run seconds per second (default 10)"
    )
    p.add_argument("--fps", type=_positive, default=10.0, help="frames per second (default 10)")
    p.set_defaults(func=cmd_animate)

    p = subparsers.add_parser(
        "explain", help="who had control and why at an instant, or a summary of the run"
    )
    p.add_argument("trace", type=Path, help="a trace written by 'subsume run --trace'")
    p.add_argument("--at", type=_seconds, default=None, metavar="SECONDS", help="this instant")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    p.add_argument(
        "--robot", metavar="NAME", help="the robot of a team trace (subsume run --arena)"
    )
    p.set_defaults(func=cmd_explain)

    p = subparsers.add_parser(
        "timeline",
        parents=[_trace_parent(dpi=100), _window_parent()],
        help="draw who proposed and who won, layer by layer (PNG or SVG)",
    )
    _output(p, ".png or .svg (default: TRACE with .timeline.png)")
    p.set_defaults(func=cmd_timeline)

    p = subparsers.add_parser(
        "graph", help="draw a robot file's network: layers, wires, commitment (PNG or SVG)"
    )
    p.add_argument("config", type=Path, help="robot file")
    _output(p, ".png or .svg (default: ROBOT with .svg)")
    p.add_argument("--dpi", type=_dpi, default=100, help="resolution of a PNG (default 100)")
    add_force_option(p)
    p.set_defaults(func=cmd_graph)


def _image(
    args: argparse.Namespace, default: Path, what: str, formats: Sequence[str], source: Path
) -> FileOutput:
    """``-o``, else ``default``: an image in one of ``formats``, checked before it is drawn."""
    return FileOutput.check(
        args.output or default,
        what=what,
        formats=formats,
        kind="image",
        inputs=[source],
        force=args.force,
    )


@contextlib.contextmanager
def _one_robot(args: argparse.Namespace, suffix: str) -> Iterator[None]:
    """For a team trace, the view of robot ``--robot``: its own trace, and by default an
    output named ``TRACE.NAME`` + ``suffix``."""
    from subsume.observe.team_trace import is_team_trace, robot_traces, team_robots

    if not is_team_trace(args.trace):
        with robot_traces(args.trace, args.robot):  # refuses --robot here
            yield
        return
    if args.robot is None:
        from subsume.errors import UsageError

        raise UsageError(
            f"{args.trace}: a team trace: name the robot to draw with --robot NAME (robots:"
            f" {', '.join(team_robots(args.trace))})"
        )
    original = args.trace
    if args.output is None:
        args.output = original.with_name(f"{original.stem}.{args.robot}{suffix}")
    with robot_traces(original, args.robot) as [(_, trace)]:
        args.trace = trace
        try:
            yield
        finally:
            args.trace = original


def cmd_plot(args: argparse.Namespace) -> int:
    from subsume.observe.team_trace import is_team_trace

    if args.robot is None and is_team_trace(args.trace):
        out = _image(args, args.trace.with_suffix(".png"), "the picture", PICTURES, args.trace)
        from subsume.observe.team_plot import plot_team

        drawn = plot_team(args.trace, out, dpi=args.dpi)
        print(f"{out.path}: {plural(drawn, 'robot')} drawn")
        return 0
    with _one_robot(args, ".png"):
        return _cmd_plot(args)


def _cmd_plot(args: argparse.Namespace) -> int:
    out = _image(args, args.trace.with_suffix(".png"), "the picture", PICTURES, args.trace)
    from subsume.observe.plot import plot_trace

    data = plot_trace(args.trace, out, dpi=args.dpi)
    print(f"{out.path}: {plural(len(data.winners), 'control iteration')} drawn")
    return 0


def cmd_timeline(args: argparse.Namespace) -> int:
    with _one_robot(args, ".timeline.png"):
        return _cmd_timeline(args)


def _cmd_timeline(args: argparse.Namespace) -> int:
    # Not TRACE.png: that is plot's picture (and run --plot's, often), not to be replaced.
    out = _image(
        args,
        args.trace.with_name(f"{args.trace.stem}.timeline.png"),
        "the timeline",
        PNG_OR_SVG,
        args.trace,
    )
    from subsume.observe.timeline import timeline_trace

    n = timeline_trace(args.trace, out, t_from=args.start, t_to=args.end, dpi=args.dpi)
    print(f"{out.path}: {plural(n, 'control iteration')} drawn")
    return 0


def cmd_graph(args: argparse.Namespace) -> int:
    out = _image(args, args.config.with_suffix(".svg"), "the drawing", PNG_OR_SVG, args.config)
    from subsume.core.files import load_robot
    from subsume.observe.graph import draw_network

    config = load_robot(args.config)
    wires = draw_network(config, out, dpi=args.dpi)
    print(f"{out.path}: {plural(len(config.behaviours), 'layer')}, {plural(wires, 'wire')} drawn")
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    from subsume.observe.team_trace import is_team_trace

    if args.robot is None and is_team_trace(args.trace):
        return _cmd_animate(args, team=True)  # every robot in one animation
    with _one_robot(args, ".gif"):
        return _cmd_animate(args)


def _cmd_animate(args: argparse.Namespace, *, team: bool = False) -> int:
    from subsume.observe.animate import animate_trace, check_output
    from subsume.observe.team_animate import animate_team
    from subsume.progress import ProgressBar

    if args.start is not None and args.end is not None and args.end <= args.start:
        from subsume.errors import UsageError

        raise UsageError(f"--end {args.end:g} must come after --start {args.start:g}")
    path = args.output or args.trace.with_suffix(".gif")
    check_output(path)  # the format, and ffmpeg for .mp4
    target = FileOutput.check(path, what="the animation", inputs=[args.trace], force=args.force)
    out = target.path
    bar: ProgressBar | None = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = ProgressBar(total, "frames", label=f"{out.name}:")
        bar.update(done)

    try:
        info = (animate_team if team else animate_trace)(
            args.trace,
            target,
            start=args.start,
            end=args.end,
            speed=args.speed,
            fps=args.fps,
            dpi=args.dpi,
            progress=progress,
        )
    finally:
        if bar is not None:
            bar.close()
    print(
        f"{out}: {plural(info.frames, 'frame')} at {info.fps:g} fps,"
        f" {info.start_s:g}-{info.end_s:g} s of the run at {info.speed:g}x"
    )
    return 0


def cmd_explain(args: argparse.Namespace) -> int:
    from subsume.observe.explain import (
        explain_trace_at,
        format_explanation,
        format_summary,
        summarize,
    )
    from subsume.observe.team_trace import robot_traces
    from subsume.observe.trace_stats import load_stats

    texts: list[str] = []
    payloads: dict[str, Any] = {}
    with robot_traces(args.trace, args.robot) as traces:
        for name, trace in traces:
            # Each in one pass, in memory that does not grow with the run's length.
            if args.at is not None:
                explanation = explain_trace_at(trace, args.at)
                text = format_explanation(explanation)
                payload = explanation.to_json()
            else:
                summary = summarize(load_stats(trace))
                text = format_summary(summary)
                payload = summary.to_json()
            if name is None:
                print(json.dumps(payload, sort_keys=True) if args.json else printable(text))
                return 0
            texts.append(f"robot {name}:\n{text}")
            payloads[name] = {"robot": name, **payload}
    if args.json:
        # One robot: its explanation as a one-robot trace's, with its name; a team: by name.
        one = next(iter(payloads.values())) if args.robot is not None else payloads
        print(json.dumps(one, sort_keys=True))
    else:
        print(printable("\n\n".join(texts)))
    return 0
