"""Runs in Rerun: ``subsume export TRACE -o run.rrd`` and ``subsume run ... --rerun``.

:class:`RerunLog` logs one run to a Rerun recording, whether it comes from a trace
(:func:`export_rrd`) or live from the runtime's ``on_iteration`` hook (:class:`LiveRerun`).
The timelines are ``sim_time`` (the run's clock) and ``iteration``. Entities:

| entity | archetype | what |
|---|---|---|
| ``world/arena/...`` | Cylinders3D, Boxes3D, LineStrips3D (static) | the arena, with tape |
| ``world/robot`` | Transform3D | the true pose |
| ``world/robot/body``, ``.../heading`` | Cylinders3D, Arrows3D (static) | the body in its frame |
| ``world/robot/sensors/NAME`` | LineStrips3D | every ray from its mount, as long as the reading |
| ``world/trail`` | LineStrips3D | the path so far, in the colour of each stretch's winner |
| ``control/winner`` | Scalars | the winner's priority (0: nobody) |
| ``control/takeovers`` | TextLog | each change of winner, with its reason |
| ``layers/proposing`` | Scalars | per layer: 1 while it proposes, else 0 |
| ``layers/NAME/proposal`` | TextLog | each change of the layer's proposal |
| ``motor/powers``, ``motor/gated`` | Scalars | left and right powers as sent, duty gating |
| ``sensors/NAME`` | Scalars | every reading (one series per channel) |
| ``events`` | TextLog | every event, at its time |

Needs the ``rerun`` extra (``rerun-sdk``).

>>> export_rrd(load_trace("/tmp/t.jsonl"), "/tmp/t.rrd").iterations  # doctest: +SKIP
2400
"""

from __future__ import annotations

import errno
import hashlib
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from subsume.core.observer import Observer, RunView
from subsume.errors import UsageError
from subsume.observe.scene import (
    EVENT_ERRORS,
    EVENT_WARNINGS,
    TAPE_COLOUR,
    WALL_COLOUR,
    ExportCounts,
    arena_solids,
    arena_tape,
    ray_segment,
    sees,
    sensor_rays,
    takeover_reason,
)
from subsume.observe.trace_data import NONE, Arena, TraceData, behaviour_colours
from subsume.outputs import FileOutput, Staged

if TYPE_CHECKING:
    import rerun as rr

    from subsume.core.motor import MotorState

__all__ = [
    "APPLICATION_ID",
    "LiveRerun",
    "RerunLog",
    "export_rrd",
    "open_recording",
    "recording_target",
    "rerun_mode",
]

APPLICATION_ID = "subsume"
#: The trail is logged whole every this many iterations (and at the end): a growing line
#: logged every iteration would cost the square of the run's length.
TRAIL_EVERY = 10
#: How long the end of a stream may take to reach its file or viewer. Rerun's default is
#: to wait for ever: when its file writer's thread stops on a full disk, the flush (and
#: then a disconnect) can wait for ever (about one export in ten, on a tiny trace).
FLUSH_TIMEOUT_S = 10.0
#: ``--rerun`` modes and whether each takes an argument.
MODES = {"spawn": False, "save": True, "connect": None}


def _rgb(hex_colour: str) -> tuple[int, int, int]:
    h = hex_colour.lstrip("#")
    return (int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16))


class RerunLog:
    """Logs a run, iteration by iteration, to one recording stream.

    ``header`` is a trace header (or one built the same way for a live run): its
    ``config`` gives the sensors and the body, ``behaviours`` the stack, and
    ``backend.arena`` the arena.
    """

    def __init__(self, rec: rr.RecordingStream, header: dict[str, Any]) -> None:
        self.rec = rec
        config = header.get("config") or {}
        layers = sorted(header.get("behaviours") or [], key=lambda b: -int(b["priority"]))
        self.priorities = {str(b["name"]): int(b["priority"]) for b in layers}
        self.colours = behaviour_colours(list(self.priorities))
        self.rays = sensor_rays(header)
        self.radius = float((config.get("body") or {}).get("radius_m") or 0.1)
        backend = header.get("backend") or {}
        self.arena = Arena.from_json(backend["arena"]) if backend.get("arena") else None
        self._winner: str | None = None
        self._first = True
        self._proposals: dict[str, Any] = {}
        self._series_named: set[str] = set()
        self._trail: list[tuple[float, float]] = []
        self._trail_colours: list[str] = []
        self.iterations = 0
        self.events = 0
        self.takeovers = 0

    # -- once ------------------------------------------------------------------------------

    def log_static(self) -> None:
        """The arena and the robot's body, logged once as static geometry."""
        import rerun as rr

        log = self.rec.log
        if self.arena is not None:
            walls, cylinders, boxes = arena_solids(self.arena)
            log(
                "world/arena/walls",
                rr.LineStrips3D(
                    [[(*w.start, w.height_m), (*w.end, w.height_m)] for w in walls],
                    colors=[_rgb(WALL_COLOUR)],
                    radii=[0.01],
                ),
                static=True,
            )
            for tape in arena_tape(self.arena):
                log(
                    f"world/arena/{tape.name}",
                    rr.LineStrips3D(
                        [[(x, y, 0.001) for x, y in tape.points_m]],
                        colors=[_rgb(TAPE_COLOUR)],
                        radii=[tape.width_m / 2],
                    ),
                    static=True,
                )
            for c in cylinders:
                log(
                    f"world/arena/{c.name}",
                    rr.Cylinders3D(
                        lengths=[c.height_m],
                        radii=[c.radius_m],
                        centers=[(c.centre[0], c.centre[1], c.height_m / 2)],
                        colors=[_rgb(c.colour)],
                    ),
                    static=True,
                )
            for b in boxes:
                log(
                    f"world/arena/{b.name}",
                    rr.Boxes3D(
                        sizes=[(b.size_m[0], b.size_m[1], b.height_m)],
                        centers=[(b.centre[0], b.centre[1], b.height_m / 2)],
                        rotation_axis_angles=[
                            rr.RotationAxisAngle(axis=(0, 0, 1), radians=b.angle_rad)
                        ],
                        colors=[_rgb(b.colour)],
                    ),
                    static=True,
                )
        log("layers/proposing", rr.SeriesLines(names=list(self.priorities)), static=True)
        log("motor/powers", rr.SeriesLines(names=["left", "right"]), static=True)
        log(
            "world/robot/body",
            rr.Cylinders3D(
                lengths=[0.1],
                radii=[self.radius],
                centers=[(0.0, 0.0, 0.05)],
                colors=[(80, 80, 80)],
            ),
            static=True,
        )
        log(
            "world/robot/heading",
            rr.Arrows3D(origins=[(0.0, 0.0, 0.11)], vectors=[(self.radius, 0.0, 0.0)]),
            static=True,
        )

    # -- every iteration -------------------------------------------------------------------

    def log_iteration(
        self,
        k: int,
        t: float,
        pose: Sequence[float] | None,
        sensors: dict[str, Any],
        proposals: dict[str, Any],
        winner: str | None,
        move: str,
        motor: tuple[float, float],
        gated: bool,
    ) -> None:
        """One control iteration, as a trace's ``it`` record holds it."""
        import rerun as rr

        rec, log = self.rec, self.rec.log
        rec.set_time("iteration", sequence=k)
        rec.set_time("sim_time", duration=t)
        self.iterations += 1
        if self._first or winner != self._winner:
            self.takeovers += not self._first
            reason = takeover_reason(
                None if self._first else self._winner,
                winner,
                _show(proposals.get(winner) if winner else None),
                self.priorities,
            )
            log(
                "control/takeovers",
                rr.TextLog(
                    reason, level="INFO", color=_rgb(self.colours.get(winner or NONE, "#7f7f7f"))
                ),
            )
            self._winner = winner
        self._first = False
        log("control/winner", rr.Scalars(self.priorities.get(winner, 0) if winner else 0))
        # One entity per group of series, not per series: each log call has a fixed cost
        # (robot4, 120 s: 44% fewer calls and about 30% less CPU time than one per series).
        log(
            "layers/proposing",
            rr.Scalars([0.0 if proposals.get(name) is None else 1.0 for name in self.priorities]),
        )
        for name in self.priorities:
            shown = _show(proposals.get(name))
            if name not in self._proposals or self._proposals[name] != shown:
                self._proposals[name] = shown
                log(f"layers/{name}/proposal", rr.TextLog(shown or "silent", level="DEBUG"))
        log("motor/powers", rr.Scalars([motor[0], motor[1]]))
        log("motor/gated", rr.Scalars(1.0 if gated else 0.0))
        for name, value in sensors.items():
            values = [
                float(v)
                for v in (value if isinstance(value, list | tuple) else [value])
                if isinstance(v, bool | int | float)
            ]
            if not values:
                continue
            if name not in self._series_named:
                self._series_named.add(name)
                names = [name] if len(values) == 1 else [f"{name}[{j}]" for j in range(len(values))]
                log(f"sensors/{name}", rr.SeriesLines(names=names), static=True)
            log(f"sensors/{name}", rr.Scalars(values))
        if pose is None or not all(math.isfinite(float(v)) for v in pose):
            return
        x, y, heading = (float(v) for v in pose)
        log(
            "world/robot",
            rr.Transform3D(
                translation=(x, y, 0.0),
                rotation=rr.RotationAxisAngle(axis=(0, 0, 1), radians=heading),
            ),
        )
        by_signal: dict[str, tuple[list[Any], list[tuple[int, int, int]]]] = {}
        for ray in self.rays:
            value = sensors.get(ray.signal)
            if isinstance(value, list | tuple):
                value = value[ray.index] if ray.index < len(value) else None
            if not isinstance(value, int | float):
                continue
            seg = ray_segment(ray, float(value))
            if seg is None:
                continue
            near = sees(ray, float(value))
            strips, colours = by_signal.setdefault(ray.signal, ([], []))
            strips.append(list(seg))
            colours.append(
                (228, 26, 28) if near else (255, 215, 0) if ray.kind == "level" else (170, 170, 170)
            )
        for signal, (strips, colours) in by_signal.items():
            log(
                f"world/robot/sensors/{signal}",
                rr.LineStrips3D(strips, colors=colours, radii=[0.005]),
            )
        self._trail.append((x, y))
        self._trail_colours.append(self.colours.get(winner or NONE, "#7f7f7f"))
        if len(self._trail) % TRAIL_EVERY == 1:
            self.log_trail()

    def log_trail(self) -> None:
        """The path so far, one strip per stretch of the same winner."""
        import rerun as rr

        if len(self._trail) < 2:
            return
        strips: list[list[tuple[float, float, float]]] = []
        colours: list[tuple[int, int, int]] = []
        start = 0
        for i in range(1, len(self._trail) + 1):
            if i == len(self._trail) or self._trail_colours[i] != self._trail_colours[start]:
                # Each stretch ends where the next begins, so the line has no gaps.
                points = self._trail[start : min(i + 1, len(self._trail))]
                strips.append([(px, py, 0.005) for px, py in points])
                colours.append(_rgb(self._trail_colours[start]))
                start = i
        self.rec.log("world/trail", rr.LineStrips3D(strips, colors=colours, radii=[0.008]))

    def log_event(self, t: float, kind: str, data: dict[str, Any]) -> None:
        """One event at its own time."""
        import rerun as rr

        self.rec.set_time("sim_time", duration=t)
        level = "ERROR" if kind in EVENT_ERRORS else "WARN" if kind in EVENT_WARNINGS else "INFO"
        fields = ", ".join(f"{k} {v}" for k, v in data.items())
        self.rec.log("events", rr.TextLog(f"{kind}: {fields}" if fields else kind, level=level))
        self.events += 1

    def counts(self) -> ExportCounts:
        return ExportCounts(self.iterations, self.events, self.takeovers)


def _show(command: Any) -> str | None:
    if command is None or isinstance(command, str):
        return command
    return f"[{float(command[0]):g}, {float(command[1]):g}]"


def export_rrd(data: TraceData, out_path: str | Path | FileOutput) -> ExportCounts:
    """Write the trace ``data`` to ``out_path`` as a Rerun recording (whole, or not at all);
    return what was written."""
    target = FileOutput.of(out_path, what="the Rerun recording", inputs=[data.path])
    with target.open().committing() as staged:
        try:
            return _write_rrd(data, staged)
        except RuntimeError as exc:  # Rerun did not hand over the stream's end in time
            raise target.failure(OSError(errno.EIO, str(exc))) from None


class _RrdSink:
    """A recording kept in memory by Rerun and written to ``staged`` by our own write at
    the end.

    Rerun's file sink writes from a thread of its own; when a full disk stops that thread,
    the stream's flush, its disconnect and even its ``__del__`` can wait for ever (seen in
    about one export in ten of a tiny trace). Here Rerun only writes to memory, and a failed
    write is our ``OSError``, reported at once by the output policy. The cost: the recording
    is held in memory until the end (one read: Rerun's stream cannot be read in pieces into
    one file).
    """

    def __init__(self, rec: rr.RecordingStream, staged: Staged) -> None:
        import rerun as rr

        self._stream = rr.binary_stream(recording=rec)
        self._staged = staged

    def finish(self) -> None:
        """Write the whole recording (RuntimeError: Rerun took too long to hand it over;
        :class:`~subsume.outputs.OutputError`: the write failed)."""
        data = self._stream.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT_S)
        if data:
            self._staged.write(data)


def _write_rrd(data: TraceData, staged: Staged) -> ExportCounts:
    import rerun as rr

    # The viewer merges recordings with the same id: the same trace gets the same id, and
    # two runs to compare (a whatif) get two.
    digest = hashlib.sha256()
    with Path(data.path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    robot, seed = data.header.get("robot", "robot"), data.header.get("seed", 0)
    rec = rr.RecordingStream(
        APPLICATION_ID, recording_id=f"{robot}-seed{seed}-{digest.hexdigest()[:12]}"
    )
    sink = _RrdSink(rec, staged)
    out = RerunLog(rec, data.header)
    out.log_static()
    events = data.events
    e = 0
    for i, record in enumerate(data.records):
        while e < len(events) and events[e].index <= i:
            out.log_event(events[e].t, events[e].kind, events[e].data)
            e += 1
        left, right = (float(v) for v in data.motor[i])
        out.log_iteration(
            int(data.k[i]),
            float(data.t[i]),
            None if data.pose is None else [float(v) for v in data.pose[i]],
            record.get("sensors") or {},
            record.get("proposals") or {},
            data.winners[i],
            data.moves[i],
            (left, right),
            bool(data.gated[i]),
        )
    for event in events[e:]:
        out.log_event(event.t, event.kind, event.data)
    out.log_trail()
    try:
        sink.finish()
    finally:
        rec.disconnect()  # a stream to memory: nothing to wait on
    return out.counts()


def rerun_mode(mode: Sequence[str]) -> tuple[str, str | None]:
    """Check ``--rerun MODE [ARG]``: ``(spawn, None)``, ``(save, FILE)``, ``(connect, ADDR)``."""
    if not mode or mode[0] not in MODES:
        raise UsageError(
            f"--rerun {' '.join(mode)}: expected 'spawn', 'save FILE.rrd' or 'connect [ADDR]'"
        )
    kind, rest = mode[0], list(mode[1:])
    takes = MODES[kind]
    if (takes is False and rest) or (takes is True and len(rest) != 1) or len(rest) > 1:
        usage = {"spawn": "spawn", "save": "save FILE.rrd", "connect": "connect [ADDR]"}[kind]
        raise UsageError(f"--rerun {' '.join(mode)}: expected '--rerun {usage}'")
    return kind, rest[0] if rest else None


def recording_target(
    mode: Sequence[str], *, force: bool = False, inputs: Sequence[str | Path | None] = ()
) -> FileOutput | None:
    """The file ``--rerun save FILE`` writes, checked before the run (None for other modes)."""
    kind, arg = rerun_mode(mode)
    if kind != "save":
        return None
    assert arg is not None
    return FileOutput.check(
        arg,
        what="the Rerun recording",
        formats=(".rrd",),
        kind="recording",
        inputs=inputs,
        force=force,
    )


def open_recording(
    mode: Sequence[str], *, save_to: FileOutput | None = None
) -> tuple[rr.RecordingStream, Staged | None]:
    """A recording stream for ``--rerun MODE [ARG]`` (see :func:`rerun_mode`), and for
    ``save`` the temporary file it streams to (:class:`LiveRerun` moves it into place).

    Each run is a recording of its own (a random id), so that two runs streamed to one
    viewer stay apart.
    """
    import rerun as rr

    kind, arg = rerun_mode(mode)
    rec = rr.RecordingStream(APPLICATION_ID)
    staged = None
    if kind == "spawn":
        rec.spawn()
    elif kind == "save":
        target = save_to or recording_target(mode, force=True)
        assert target is not None
        staged = target.open()  # written by LiveRerun at the end (see _RrdSink)
    else:
        rec.connect_grpc(arg)
    return rec, staged


class LiveRerun(Observer):
    """Streams a run to Rerun as it goes: an observer of the run (or call :meth:`update`
    from an ``on_iteration`` hook).

    ``saving`` is the temporary file of ``--rerun save``: :meth:`close` moves it into place
    once Rerun has written all of it.
    """

    def __init__(self, rec: rr.RecordingStream, *, saving: Staged | None = None) -> None:
        self.rec = rec
        self.saving = saving
        self._sink = None if saving is None else _RrdSink(rec, saving)
        self.log: RerunLog | None = None
        self._runtime: RunView | None = None
        self._run: RunView | None = None
        self._events_seen = 0

    def _start(self, runtime: RunView) -> RerunLog:
        header = {
            "config": runtime.config.model_dump(mode="json"),
            "behaviours": [
                {"name": b.name, "priority": b.priority} for b in runtime.arbiter.layers
            ],
            "backend": runtime.backend.header(),
        }
        log = RerunLog(self.rec, header)
        log.log_static()
        return log

    def _log_new_events(self, runtime: RunView, log: RerunLog) -> None:
        # The runtime keeps the latest RECENT_EVENTS events and a count of all of them.
        total = sum(runtime.event_counts.values())
        new = total - self._events_seen
        if new > 0:
            for ev in list(runtime.recent_events)[-new:]:
                log.log_event(ev.time_s, ev.kind, dict(ev.data))
            self._events_seen = total

    def start(self, run: RunView) -> None:
        self._run = run

    def iteration(self, now: float, state: MotorState) -> None:
        assert self._run is not None
        self.update(self._run, state)

    def update(self, runtime: RunView, state: MotorState) -> None:
        if self.log is None:
            self.log = self._start(runtime)
            self._runtime = runtime
        log = self.log
        self._log_new_events(runtime, log)
        pose = runtime.stepped.pose() if runtime.stepped is not None else None
        log.log_iteration(
            state.iteration,
            runtime.time(),
            None if pose is None else list(pose),
            {n: runtime.bus[n].value for n in runtime.config.sensors if n in runtime.bus},
            {b.name: b.proposal for b in runtime.behaviours},
            state.winner,
            state.move,
            (state.left, state.right),
            state.gated,
        )

    def close(self) -> None:
        """Log what came after the last iteration (events at shutdown) and end the stream."""
        if self.log is not None and self._runtime is not None:
            self._log_new_events(self._runtime, self.log)
            self.log.log_trail()
        saving, sink = self.saving, self._sink
        if saving is None or sink is None:
            try:
                self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            except RuntimeError as exc:  # the viewer did not take the stream's end in time
                # No disconnect: it would wait on the same stream. A live view only: the
                # run and its trace are whole; say so and go on.
                print(
                    f"subsume: the Rerun viewer did not take the stream's end: {exc}",
                    file=sys.stderr,
                )
                return
            self.rec.disconnect()
            return
        try:
            sink.finish()
        except RuntimeError as exc:  # Rerun did not hand over the stream's end in time
            saving.discard()
            raise saving.output.failure(OSError(errno.EIO, str(exc))) from None
        finally:
            self.rec.disconnect()  # a stream to memory: nothing to wait on
        saving.commit()
