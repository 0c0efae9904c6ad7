"""The ``diff``, ``whatif`` and ``export`` commands (see ``docs/observing.md``).

Listed in :data:`subsume.cli.COMMAND_MODULES`. Matplotlib, Rerun and the Foxglove SDK are
imported only when a command that needs them runs.

``diff`` and ``whatif`` exit with 0 when the two runs are identical, 1 when they differ and
2 on a bad trace or a run that cannot be reproduced, like ``diff(1)``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import tempfile
from pathlib import Path
from typing import Any

from subsume.argtypes import add_set_option, number
from subsume.errors import UsageError
from subsume.outputs import PICTURES, FileOutput, add_force_option, output_path
from subsume.text import plural

__all__ = ["add_parsers", "cmd_diff", "cmd_export", "cmd_whatif"]

_dpi = number(int, ge=10, le=1000)
_seconds = number(float, ge=0.0)
#: What ``export`` writes, by the output's suffix.
EXPORTS = {".mcap": "MCAP for Foxglove", ".rrd": "a Rerun recording"}


def add_parsers(subparsers: Any) -> None:
    """Register ``diff``, ``whatif`` and ``export`` on the ``subsume`` command line."""
    p = subparsers.add_parser(
        "diff",
        help="compare two runs: the first divergence and what changed",
        description="Compare two traces iteration by iteration: the first instant at which"
        " the winners or the motor powers differ and what every layer proposed there, then"
        " the change in control share, in the end record's numbers and in event counts."
        " Exit status 0: identical, 1: they differ, 2: a bad trace.",
    )
    p.add_argument("a", type=Path, help="a trace written by 'subsume run --trace'")
    p.add_argument("b", type=Path, help="the trace to compare it with")
    p.add_argument(
        "--from",
        dest="from_s",
        type=_seconds,
        metavar="S",
        help="compare from this instant of the runs' clock on (seconds; default: the start)",
    )
    p.add_argument(
        "--to",
        dest="to_s",
        type=_seconds,
        metavar="S",
        help="compare up to this instant (seconds, included; default: the end)",
    )
    p.add_argument(
        "--robot",
        metavar="NAME",
        help="of a team trace, this robot's own trace (subsume run --arena)",
    )
    _add_output(p)
    p.set_defaults(func=cmd_diff)

    p = subparsers.add_parser(
        "whatif",
        help="run a trace's robot, arena and seed again with fields changed, and diff",
        description="Run the trace's robot file, arena file and seed again (simulated, in"
        " virtual time) with each --set applied, then compare the two runs as 'subsume"
        " diff' does. Without --set, the run is reproduced byte for byte. Exit status 0:"
        " identical, 1: they differ, 2: a bad trace or a run that cannot be reproduced.",
    )
    p.add_argument("trace", type=Path, help="a trace of a simulated run")
    add_set_option(
        p,
        "change a field of the robot file, as in 'batch --set'"
        " (behaviours.goal_seeking.params.ambient=0.2); repeat for several",
    )
    p.add_argument(
        "--trace",
        dest="out_trace",  # its --force comes with -o's (_add_output)
        type=output_path,
        metavar="FILE",
        help="keep the new run's trace here (default: a temporary file; never TRACE itself)",
    )
    _add_output(p)
    p.set_defaults(func=cmd_whatif)

    p = subparsers.add_parser(
        "export",
        help="convert a trace for Foxglove (.mcap) or Rerun (.rrd)",
        description="Write a trace as an MCAP file that Foxglove opens (needs the 'mcap'"
        " extra) or as a Rerun recording (needs the 'rerun' extra), chosen by the suffix"
        " of -o.",
    )
    p.add_argument("trace", type=Path, help="a trace written by 'subsume run --trace'")
    p.add_argument(
        "-o",
        "--output",
        type=output_path,
        required=True,
        help="run.mcap or run.rrd: what to write",
    )
    p.add_argument(
        "--robot",
        metavar="NAME",
        help="of a team trace, this robot's own trace (subsume run --arena)",
    )
    p.add_argument(
        "--ros2",
        action="store_true",
        help="the .mcap as a ROS 2 bag (CDR, ros2msg schemas; needs the 'ros2' extra)",
    )
    add_force_option(p)
    p.set_defaults(func=cmd_export)


def _add_output(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "-o",
        "--output",
        type=output_path,
        help="also draw both runs' winners, one above the other",
    )
    p.add_argument("--dpi", type=_dpi, default=100, help="resolution of -o (default 100)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    add_force_option(p)


def _picture(args: argparse.Namespace, *inputs: Path | None) -> FileOutput | None:
    """``-o``, checked before any trace is read or run is made."""
    if args.output is None:
        return None
    return FileOutput.check(
        args.output,
        what="the picture",
        formats=PICTURES,
        kind="image",
        inputs=inputs,
        force=args.force,
    )


def _report(
    a: Any,
    b: Any,
    args: argparse.Namespace,
    labels: tuple[str, str],
    picture: FileOutput | None,
    b_name: str | None = None,
) -> int:
    from subsume.observe.diff import diff_traces, format_diff, plot_diff

    diff = diff_traces(a, b)
    if b_name is not None:
        diff.b = Path(b_name)
    if picture is not None:
        plot_diff(a, b, diff, picture, labels=labels, dpi=args.dpi)
    if args.json:
        print(json.dumps(diff.to_json(), sort_keys=True))
    else:
        print(format_diff(diff, labels=labels))
        if args.output is not None:
            print(f"\npicture: {args.output}")
    return 0 if diff.identical else 1


def _one_robot(stack: contextlib.ExitStack, path: Path, robot: str | None) -> Path:
    """``path``, or robot ``robot``'s own trace when ``path`` is a team trace."""
    from subsume.observe.team_trace import is_team_trace, robot_traces, team_robots

    if not is_team_trace(path):
        return path
    if robot is None:
        raise UsageError(
            f"{path}: a team trace: name the robot with --robot NAME (robots:"
            f" {', '.join(team_robots(path))})"
        )
    [(_, own)] = stack.enter_context(robot_traces(path, robot))
    return own


def cmd_diff(args: argparse.Namespace) -> int:
    from subsume.observe.trace_data import load_trace

    picture = _picture(args, args.a, args.b)
    window = None
    if args.from_s is not None or args.to_s is not None:
        window = (args.from_s or 0.0, math.inf if args.to_s is None else args.to_s)
        if window[1] < window[0]:
            raise UsageError(f"--to {args.to_s:g} is before --from {args.from_s:g}")
    with contextlib.ExitStack() as stack:
        a = load_trace(_one_robot(stack, args.a, args.robot), window=window)
        b = load_trace(_one_robot(stack, args.b, args.robot), window=window)
        return _report(a, b, args, ("A", "B"), picture)  # they read the files as they go


def cmd_whatif(args: argparse.Namespace) -> int:
    from subsume.core.trace import check_trace_target
    from subsume.observe.trace_data import load_trace
    from subsume.observe.whatif import whatif

    # Every output checked before the run (seconds of it): never the input trace itself.
    picture = _picture(args, args.trace, args.out_trace)
    if args.out_trace is not None:
        check_trace_target(args.out_trace, force=args.force, inputs=[args.trace])
    from subsume.observe.team_trace import is_team_trace

    if is_team_trace(args.trace):
        raise UsageError(
            f"{args.trace}: a team trace: whatif runs one robot again alone, which cannot"
            " reproduce a team's run; run the team again with 'subsume run --arena'"
        )
    original = load_trace(args.trace)
    with tempfile.TemporaryDirectory(prefix="subsume-whatif-") as tmp:
        out = args.out_trace or Path(tmp) / "whatif.jsonl"
        rerun = whatif(original, args.sets, out, force=args.force)
        labels = ("trace", "what if")
        if not args.json:
            change = "; ".join(f"--set {s}" for s in rerun.sets) or "no change"
            print(f"what if: {change} ({rerun.duration_s:g} s, seed {original.header['seed']})")
            if args.out_trace is not None:
                print(f"its trace: {out}")
        kept = None if args.out_trace else "a new run (not kept: --trace FILE keeps it)"
        return _report(original, load_trace(out), args, labels, picture, kept)


def cmd_export(args: argparse.Namespace) -> int:
    from subsume.observe.trace_data import load_trace

    suffix = args.output.suffix.lower()
    if suffix not in EXPORTS:
        known = ", ".join(f"{k} ({v})" for k, v in EXPORTS.items())
        raise UsageError(f"{args.output}: export writes {known}; name the output so")
    out = FileOutput.check(args.output, what=EXPORTS[suffix], inputs=[args.trace], force=args.force)
    if args.ros2 and suffix != ".mcap":
        raise UsageError(f"{args.output}: --ros2 writes a ROS 2 bag as MCAP: name it .mcap")
    with contextlib.ExitStack() as stack:
        data = load_trace(_one_robot(stack, args.trace, args.robot))
        if suffix == ".mcap":
            from subsume.observe.export_mcap import export_mcap

            counts = export_mcap(data, out, ros2=args.ros2)
        else:
            from subsume.observe.export_rerun import export_rrd

            counts = export_rrd(data, out)
        print(
            f"{args.output}: {EXPORTS[suffix]}, {plural(data.n, 'control iteration')},"
            f" {plural(counts.events, 'event')}"
        )
    return 0
