"""``subsume run``: one robot, one run, through a :class:`~subsume.core.session.Session`;
what it prints, and what a signal during the start does."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.core.observer import Observer
from subsume.errors import UsageError
from subsume.text import plural, printable

if TYPE_CHECKING:
    from subsume.core.motor import MotorState

__all__ = ["cmd_run"]


def cmd_run(args: argparse.Namespace) -> int:
    with _sigterm_ends_the_start():
        return _cmd_run(args)


#: The trace of the run being started, until its loop has its own signal handlers.
_starting_trace: list[Any] = []


#: The signals that end a process by default and are not Ctrl-C (KeyboardInterrupt: exit 130,
#: "subsume: interrupted"), with what is printed when one ends the start.
_ENDING = {
    signal.SIGTERM: "terminated",
    signal.SIGHUP: "hung up (SIGHUP)",
    signal.SIGQUIT: "quit (SIGQUIT)",
}


def _terminated(signum: int, frame: object) -> None:
    # Nothing was sent to the motors yet (the backend opens inside the run). Raising here
    # could land anywhere, a Rust extension included; leave at once instead, without
    # the temporary file of a trace that never started.
    for trace in _starting_trace:
        with contextlib.suppress(Exception):
            trace.discard()
    what = _ENDING.get(signal.Signals(signum), "terminated")
    os.write(2, f"subsume: {what} before the run started\n".encode())
    os._exit(128 + signum)


@contextlib.contextmanager
def _sigterm_ends_the_start() -> Iterator[None]:
    """Until the run's loop has its own handlers, SIGTERM, SIGHUP or SIGQUIT would end the
    process on the spot and leave a trace's temporary file behind: clean it up, then exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, _terminated) for sig in _ENDING}
    try:
        yield
    finally:
        _starting_trace.clear()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _cmd_run(args: argparse.Namespace) -> int:
    if args.config is None:
        from subsume.cli.team import cmd_run_team

        return cmd_run_team(args)
    if args.plot is not None and not args.trace:
        raise UsageError("--plot needs --trace FILE: the plot is drawn from the trace")
    outputs = _check_run_outputs(args)  # before any work, so a mistake costs nothing
    config = _load_robot(args.config, args.sets)
    from subsume.core.files import check_named_files

    # Before the backend looks for them: a missing file is refused on the line naming it.
    check_named_files(config, args.config, given={n for n in ("arena", "elf") if vars(args)[n]})
    if args.sets and args.watch:
        raise UsageError("--watch reloads the file as it is, without the --set changes: use one")
    from subsume.api import backend_config

    chosen = backend_config(config, args.backend)
    if args.mock_pins and not getattr(chosen, "MOCK_PINS", False):
        raise UsageError(
            f"--mock-pins runs a board's pins in the simulator; backend '{chosen.type}' has"
            " none: add --backend gpio"
        )
    hardware = not (chosen.virtual_time or args.mock_pins)
    if args.namespace is not None and chosen.type != "ros2":
        raise UsageError("--namespace is a ROS 2 namespace: for --backend ros2")
    if args.watch and not (args.realtime or args.live or hardware):
        raise UsageError(
            "--watch follows edits while the robot runs: add --realtime (a simulation runs"
            " faster than anyone can edit)"
        )
    duration = args.duration if args.duration is not None else 300.0
    if math.isinf(duration) and not (args.realtime or args.live or hardware):
        raise UsageError(
            "--duration inf runs until stopped: for hardware, or with --realtime or --live"
            " (a simulation would run as fast as it can for ever)"
        )
    from subsume.core.trace import TraceWriter

    # The writer refuses a path that is not a trace before any work is done, and writes
    # beside it until the run starts recording (see TraceWriter).
    trace = TraceWriter(args.trace, force=args.force) if args.trace else None
    if trace is not None:
        _starting_trace.append(trace)
    options = {"arena": args.arena, "port": args.port, "baud": args.baud, "elf": args.elf}
    if args.mock_pins:
        options["mock_pins"] = True
    options["namespace"] = args.namespace
    from subsume.core.session import Session

    observers: list[Any] = []
    live = None
    if args.live:
        from subsume.observe.live import LiveView

        live = LiveView(duration_s=None if math.isinf(duration) else duration)
        observers.append(live)
    rerun = None
    if args.rerun:
        from subsume.observe.export_rerun import LiveRerun, open_recording

        rec, saving = open_recording(args.rerun, save_to=outputs.get("rerun"))
        rerun = LiveRerun(rec, saving=saving)
        observers.append(rerun)
    bar = None
    if live is None and not math.isinf(duration) and sys.stderr.isatty():
        bar = _RunProgress(duration)
        observers.append(bar)
    try:
        try:
            session = Session(
                config,
                backend=args.backend,
                seed=args.seed,
                robot_file=args.config,
                options=options,
                trace=trace,
                duration_s=duration,
                observers=observers,
                # A live view of a run a thousand times faster than real time shows nothing.
                realtime=args.realtime or args.live or hardware,
                watch=args.watch,
            )
        except BaseException:
            if trace is not None:
                trace.discard()
            raise
        result = session.run_sync(handle_signals=True)
    finally:
        if bar is not None:
            bar.close()
        if live is not None:
            live.close()
        if rerun is not None:
            rerun.close()
    if args.plot is not None:
        from subsume.observe.plot import plot_trace

        plot_trace(args.trace, outputs["plot"])
    out = result.to_json()
    if args.json:
        from subsume.outputs import print_result

        print_result(json.dumps(out, sort_keys=True))  # a lost result is an error, not 0
    else:
        late = result.count("late_iteration") if args.realtime or args.live or hardware else 0
        print(printable(_human_summary(out, simulated=not hardware, late=late)))
    return 1 if result.stopped_by == "error" else 0


def _check_run_outputs(args: argparse.Namespace) -> dict[str, Any]:
    """Check what the run writes (docs/outputs.md): never an input, each path fit to write."""
    from subsume.outputs import PICTURES, FileOutput, require_stdout

    if args.json:
        require_stdout("--json")
    inputs = [args.config, args.arena, args.elf]
    checked: dict[str, Any] = {}
    if args.trace:
        from subsume.core.trace import check_trace_target

        check_trace_target(args.trace, force=args.force, inputs=inputs)
    if args.rerun:
        from subsume.observe.export_rerun import recording_target

        # A mistake in the mode is reported here too, before anything is opened.
        checked["rerun"] = recording_target(
            args.rerun, force=args.force, inputs=[*inputs, args.trace]
        )
    if args.plot is not None:
        checked["plot"] = FileOutput.check(
            args.plot,
            what="the picture",
            formats=PICTURES,
            kind="image",
            inputs=[*inputs, args.trace],
            force=args.force,
        )
    return checked


def _load_robot(path: Path, sets: Sequence[str]) -> Any:
    """The robot file with ``--set`` changes applied, checked like the file itself."""
    from subsume.core.files import load_robot, validate_robot

    if not sets:
        return load_robot(path)
    from subsume.schema.loader import read_document
    from subsume.schema.overrides import apply_overrides, parse_set

    overrides = [parse_set(s) for s in sets]
    doc = read_document(path)
    validate_robot(doc)  # the file's own problems first, as batch does
    return validate_robot(apply_overrides(doc, overrides))


class _RunProgress(Observer):
    """The run's clock and who drives, on the shared progress bar (a terminal only)."""

    def __init__(self, duration: float) -> None:
        from subsume.progress import ProgressBar

        self.bar = ProgressBar(duration, "s", rate=False, min_interval_s=0.25)

    def iteration(self, now: float, state: MotorState) -> None:
        self.bar.update(now, state.winner or "-")

    def close(self) -> None:
        self.bar.close()


def _human_summary(out: dict[str, Any], *, simulated: bool, late: int = 0) -> str:
    """``late``: the iterations of a run in real time that came late (``late_iteration``)."""
    share = ", ".join(
        f"{k} {v * 100:.1f}%"
        for k, v in sorted(out["control_share"].items(), key=lambda kv: -kv[1])
    )
    ran_s, wall_s = out["sim_time_s"], out["wall_time_s"]
    speed = ran_s / wall_s if wall_s > 0 else float("inf")
    # Two figures below 10x: a run in real time that fell behind by a fifth is 0.80x, not
    # the "1x" a rounding to whole numbers made of it.
    factor = f"{speed:.0f}x" if speed >= 10 else f"{speed:.2f}x"
    factor += " real time"
    if late:
        # Paced virtual time catches up after the loop was held: the factor alone reads 1x.
        factor += f"; it fell behind: {plural(late, 'iteration')} late"
    # Asked of the backend, not read from the result: the firmware backend has a link too,
    # but its board and its world are emulated in virtual time.
    ran = "simulated" if simulated else "on the robot"
    lines = [
        f"seed {out['seed']}: {ran_s:.1f} s {ran} in {wall_s:.2f} s"
        f" wall ({factor}), stopped by {out['stopped_by']}",
        f"control share: {share}",
    ]
    if out.get("metrics"):
        lines.insert(1, "mission: " + ", ".join(_metric(k, v) for k, v in out["metrics"].items()))
    if out.get("failures"):
        lines.append(
            "failed behaviours: " + "; ".join(f"{k}: {v}" for k, v in out["failures"].items())
        )
    if out.get("link"):
        lines.append("link: " + ", ".join(f"{k} {v}" for k, v in out["link"].items()))
    if out.get("trace"):
        lines.append(f"trace: {out['trace']} (sha256 {out['trace_sha256'][:16]}…)")
    return "\n".join(lines)


def _metric(name: str, value: Any) -> str:
    from subsume.missions.base import format_metric

    return format_metric(name, value)
