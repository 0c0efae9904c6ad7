"""The dashboard's side of a run: an observer that keeps what the page shows, and the
simulator's controls.

:class:`Board` watches a :class:`~subsume.core.session.Session` like every other view (see
:mod:`subsume.core.observer`). Each control iteration it keeps one small row (for the
timeline and the scrub back through the run); a few times a second of *wall* time it builds a
frame (the pose, every layer with its state and the reason its type gives, as ``subsume
explain`` words it, the sensors, the motors) and hands it to ``publish``, which the web
server gives to every viewer. Nothing here knows about sockets: a slow viewer cannot reach
the run.

The controls (pause, step, pace, restart) are asked for from any thread and obeyed by the
run's own thread at the next control iteration; a pause holds the run inside that iteration,
so virtual time stands still and the trace stays the one the same seed always gives.

>>> board = Board(frame_hz=10.0)
>>> board.control("pause")
>>> board.status()["paused"]
True
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from subsume.core.behaviour import BehaviourState, Moment
from subsume.core.observer import Observer, RunView

if TYPE_CHECKING:
    from subsume.core.backend import BackendEvent
    from subsume.core.behaviour import Behaviour
    from subsume.core.motor import MotorState
    from subsume.core.result import RunResult
    from subsume.schema.robot import RobotConfig

__all__ = ["FRAME_HZ", "HISTORY_ROWS", "PACES", "Board"]

#: Frames per second of wall time sent to the viewers (the issue asks for at least 10).
FRAME_HZ = 20.0
#: Control iterations kept for the timeline: half an hour of a 20 Hz robot (about 20 MB).
HISTORY_ROWS = 36_000
#: The paces the page offers: real time, ten times, as fast as the machine can (None).
PACES: dict[str, float | None] = {"1x": 1.0, "10x": 10.0, "max": None}
#: Events kept for the page and for the behaviours' explanations.
KEPT_EVENTS = 200
#: Decimals of a reading as the trace records it: a reason is worded from the same numbers
#: ``subsume explain`` reads back, so the page and the command say the same thing.
_TRACE_DECIMALS = 5
#: How often a paused run beats the watchdog, seconds of wall time (a pause is not a hang).
_PAUSED_BEAT_S = 0.1

Row = tuple[Any, ...]
# A row: (t, winner, move, left, right, gated, pose, proposals, readings, stack, arb note,
# wires: the wiring and each wire's state then, see _wire_states)

#: A wire as the page names it: kind, by, of, hold_s (the wiring changes only on a reload).
Wire = tuple[str, str, str, float]


def _rounded(value: Any) -> Any:
    if type(value) is float:
        return round(value, _TRACE_DECIMALS) if math.isfinite(value) else None
    if isinstance(value, tuple | list):
        return [_rounded(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _rounded(v) for k, v in value.items()}
    if value is None or isinstance(value, bool | int | str):
        return value
    return str(value)


def _proposal_text(proposal: Any) -> str | None:
    if proposal is None or isinstance(proposal, str):
        return proposal
    try:
        return f"[{float(proposal[0]):.2f}, {float(proposal[1]):.2f}]"
    except (TypeError, ValueError, IndexError):
        return str(proposal)


class _Layer:
    """One layer of the stack as the page needs it (the stack changes only on a reload)."""

    __slots__ = ("behaviour", "inputs", "name", "priority", "type")

    def __init__(self, b: Behaviour[Any], type_name: str, inputs: Mapping[str, str]) -> None:
        self.behaviour, self.name, self.priority = b, b.name, b.priority
        self.type, self.inputs = type_name, dict(inputs)


class Board(Observer):
    """What the dashboard shows of a run, and the simulator's controls.

    ``publish(frame)`` is called from the run's thread with each frame (a dict ready for
    JSON), ``frame_hz`` times a second of wall time at most, and at every pause, step and end.
    """

    def __init__(
        self,
        publish: Callable[[dict[str, Any]], None] | None = None,
        *,
        frame_hz: float = FRAME_HZ,
        history_rows: int = HISTORY_ROWS,
    ) -> None:
        self.publish = publish or (lambda frame: None)
        self.frame_period_s = 1.0 / frame_hz
        self.rows: deque[Row] = deque(maxlen=history_rows)
        self.events: deque[dict[str, Any]] = deque(maxlen=KEPT_EVENTS)
        # Reentrant: a signal's handler (:meth:`halt`) may run while the run's thread holds it.
        self.lock = threading.RLock()
        self._wake = threading.Condition(self.lock)
        #: Which run this is (1, 2, ... as restarts make new ones), and its seed.
        self.run_number = 0
        self.seed = 0
        self.virtual = False
        self.setup: dict[str, Any] = {}
        self.latest: dict[str, Any] | None = None
        self.ended: str | None = None
        # Controls, set from any thread under the lock, obeyed on the run's thread.
        self.paused = False
        self.steps = 0
        self.pace: float | None = 1.0
        self._pace_changed = False
        self.restart_seed: int | None = None
        #: Why the dashboard is stopping (a signal's name), once it is.
        self.halted: str | None = None
        self.pending = False
        self._loop: asyncio.AbstractEventLoop | None = None
        #: Called while paused, so that the run's watchdog sees a pause, not a hang.
        self.keep_alive: Callable[[], None] = lambda: None
        #: Asked to end the run when a restart is asked for (the session's request_stop).
        self.stop_run: Callable[[str], None] = lambda reason: None
        self._run: RunView | None = None
        self._arbiter: Any = None
        self._wiring: tuple[Wire, ...] = ()
        self._stack: tuple[_Layer, ...] = ()
        self._signals: tuple[tuple[str, Any], ...] = ()
        self._pose: Callable[[], tuple[float, float, float] | None] = lambda: None
        self._lit: int | None = None
        self._next_frame_at = 0.0
        self._own_events: dict[str, list[tuple[float, str, Mapping[str, Any]]]] = {}
        self._failed: dict[str, float] = {}
        #: The config the run started with, and each hot reload it took since (its time
        #: and the config it handed over to): what a what-if replays.
        self.first_config: RobotConfig | None = None
        self.reloads: list[tuple[float, RobotConfig]] = []

    # -- controls (any thread) -----------------------------------------------------------

    def control(self, op: str, value: Any = None) -> None:
        """``pause``, ``resume``, ``step`` (one control iteration, then pause), ``pace``
        (``1x``, ``10x``, ``max``) or ``restart`` (``value``: the new seed). Raises
        ValueError for anything else."""
        with self._wake:
            if op == "pause":
                self.paused = True
            elif op == "resume":
                self.paused, self.steps = False, 0
            elif op == "step":
                self.paused, self.steps = True, self.steps + 1
            elif op == "pace":
                if not isinstance(value, str) or value not in PACES:
                    raise ValueError(f"pace must be one of {', '.join(PACES)}")
                self.pace, self._pace_changed = PACES[value], True
            elif op == "restart":
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise ValueError("restart needs a seed: a whole number, 0 or more")
                self.restart_seed = value
            else:
                raise ValueError(f"unknown control {op!r}")
            self.pending = True
            self._wake.notify_all()

    def halt(self, reason: str) -> None:
        """Stop for good (a signal arrived; safe to call from its handler): a paused run
        is let go and asked to stop, a wait for a restart ends."""
        with self._wake:
            self.halted, self.paused, self.pending = reason, False, True
            self._wake.notify_all()
        loop = self._loop
        if loop is not None and not loop.is_closed():
            # The run's loop calls it as it would a signal handler of its own.
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self.stop_run, reason)

    def wait_for_restart(self, timeout_s: float | None = None) -> int | None:
        """After a run ended: block until a restart is asked for; its seed (None: timed out
        or halted)."""
        with self._wake:
            self._wake.wait_for(
                lambda: self.restart_seed is not None or self.halted is not None, timeout_s
            )
            seed, self.restart_seed = self.restart_seed, None
            self.pending = self.paused or self._pace_changed
            return seed

    def take_restart(self) -> int | None:
        """The seed of a restart asked for (and clear it), or None."""
        with self.lock:
            seed, self.restart_seed = self.restart_seed, None
            return seed

    def replay(self) -> tuple[RobotConfig | None, list[tuple[float, RobotConfig]]]:
        """The config the run started with and its reloads so far (see :attr:`reloads`)."""
        with self.lock:
            return self.first_config, list(self.reloads)

    def winners(self, from_s: float, to_s: float) -> list[tuple[float, str | None, Any]]:
        """``(time, winner, arb note)`` of each control iteration kept from ``from_s`` to
        ``to_s``: what the page showed (the note as the trace has it)."""
        with self.lock:
            rows = list(self.rows)
        return [(r[0], r[1], _rounded(r[10])) for r in rows if from_s - 1e-6 <= r[0] <= to_s + 1e-6]

    def status(self) -> dict[str, Any]:
        pace = self.pace
        name = next((k for k, v in PACES.items() if v == pace), str(pace))
        return {
            "paused": self.paused,
            "pace": name,
            "ended": self.ended,
            "virtual": self.virtual,
            "run": self.run_number,
            "seed": self.seed,
        }

    # -- the observer (the run's thread) -------------------------------------------------

    def start(self, run: RunView) -> None:
        from subsume.core.clock import clock_of

        self._run = run
        self._loop = asyncio.get_running_loop()
        self.virtual = run.backend.virtual_time
        clock = clock_of() if self.virtual else None
        self._set_pace = getattr(clock, "set_pace", None)
        with self.lock:
            self.run_number += 1
            self.seed = run.seed
            self.rows.clear()
            self.events.clear()
            self.ended = None
            self._pace_changed = self.virtual  # the run starts at the board's pace
            self.pending = True
            self.first_config, self.reloads = run.config, []
        self._own_events.clear()
        self._failed.clear()
        self._restack(run)
        stepped = run.stepped
        live = stepped.live_pose() if stepped is not None else None
        if live is not None:
            self._pose = lambda: (live.x_m, live.y_m, live.heading_rad)
        elif stepped is not None:
            self._pose = stepped.pose
        else:
            self._pose = lambda: None
        header = run.backend.header()
        arena = header.get("arena") if isinstance(header.get("arena"), dict) else None
        self._lit = arena.get("lit_lamp") if arena else None
        self.setup = self._setup(run, arena)
        self._next_frame_at = 0.0

    def _restack(self, run: RunView) -> None:
        # Wired arbitration says how each pick was made (the trace's ``arb``); priority not.
        self._arbiter = run.arbiter if run.arbiter.notes else None
        self._wiring = tuple((w.kind, w.by, w.of, w.hold_s) for w in run.arbiter.wire_timers(0.0))
        configs = {bc.name: bc for bc in run.config.behaviours}
        self._stack = tuple(
            _Layer(b, configs[b.name].type if b.name in configs else "?", _inputs(configs, b))
            for b in sorted(run.behaviours, key=lambda b: b.priority, reverse=True)
        )
        bus = run.bus
        self._signals = tuple((n, bus[n]) for n in run.config.sensors if n in bus)

    def _setup(self, run: RunView, arena: dict[str, Any] | None) -> dict[str, Any]:
        from subsume.observe.sensor_views import view_meta

        config = run.config
        radius = config.body.radius_m
        meta = {}
        for name, cfg in config.sensors.items():
            meta[name] = {"kind": cfg.kind, **view_meta(cfg.view(radius))}
        return {
            "type": "setup",
            "robot": config.robot,
            "description": config.description,
            "backend": run.backend.kind,
            "seed": run.seed,
            "run": self.run_number,
            "arena": _rounded(arena),
            "body_radius_m": radius,
            "sensor_meta": meta,
            "sensor_names": [n for n, _ in self._signals],
            "duration_s": run.duration_s,
            "wires": [w.model_dump(mode="json") for w in getattr(config, "wires", []) or []],
            "robot_file": run.header.get("robot_file"),
        }

    @property
    def now(self) -> float:
        """The time of the latest control iteration kept (0.0 before the first)."""
        rows = self.rows
        return float(rows[-1][0]) if rows else 0.0

    def iteration(self, now: float, state: MotorState) -> None:
        pose = self._pose()
        row = (
            now,
            state.winner,
            state.move,
            state.left,
            state.right,
            state.gated,
            pose,
            tuple([layer.behaviour.proposal for layer in self._stack]),
            tuple([sig.value for _, sig in self._signals]),
            self._stack,
            self._arbiter.note if self._arbiter is not None else None,
            (self._wiring, self._wire_states(now)) if self._wiring else None,
        )
        with self.lock:
            self.rows.append(row)
        if self.pending:
            self._obey(now, row)
        wall = time.monotonic()
        if wall >= self._next_frame_at:
            # On the period's beat, so a run as fast as it can goes gets frame_hz frames a
            # second, not more; never closer than three quarters of a period, so that a
            # stall is not caught up in a burst, and at real-time pace a 20 Hz robot (it
            # iterates a hair less than 50 ms apart as often as not) still gets each one.
            period = self.frame_period_s
            self._next_frame_at = max(self._next_frame_at + period, wall + 0.75 * period)
            self._send(row)

    def _wire_states(self, now: float) -> tuple[float | bool, ...]:
        """Each wire's state at ``now``, small enough to keep for every iteration: the
        seconds its hold has left after a release, else whether it acts (``by`` proposes)."""
        return tuple(
            w.active if w.left_s is None else w.left_s for w in self._arbiter.wire_timers(now)
        )

    def _obey(self, now: float, row: Row) -> None:
        """Apply the controls asked for; hold the run here while it is paused."""
        resumed = False
        with self._wake:
            if self.halted is not None:
                self.pending = False
                self.stop_run(self.halted)
                return
            if self.restart_seed is not None:
                self.paused, self.steps = False, 0
                self.pending = False
                self.stop_run("restart")
                return
            if self.steps and self.paused:
                self.steps -= 1
                if self.steps:
                    return  # more steps to go: this iteration runs on
            while self.paused and self.virtual and self.restart_seed is None and not self.halted:
                if not resumed:
                    self._send(row)  # the page shows the instant the run stands at
                resumed = True
                self._wake.wait(_PAUSED_BEAT_S)
                self.keep_alive()
                if self.steps:
                    break
            self.paused = self.paused and self.virtual
            self.pending = self.paused or self.restart_seed is not None
            changed, self._pace_changed = self._pace_changed, False
            pace = self.pace
        if self._set_pace is not None and (changed or resumed):
            # From here: the wall clock is counted afresh, so a pause is not caught up.
            self._set_pace(pace)

    def event(self, event: BackendEvent) -> None:
        data = event.data
        kind = event.kind
        if kind == "bulb_reached":
            nxt = data.get("next")
            self._lit = nxt if isinstance(nxt, int) else None
        elif kind == "behaviour_failed" and isinstance(data.get("behaviour"), str):
            self._failed.setdefault(data["behaviour"], event.time_s)
        elif kind == "reload" and self._run is not None:
            self._restack(self._run)
            self.setup = {**self.setup, "wires": _wires(self._run)}
            with self.lock:
                self.reloads.append((event.time_s, self._run.config))
        name = data.get("behaviour")
        if isinstance(name, str):
            own = self._own_events.setdefault(name, [])
            own.append((event.time_s, kind, data))
            if len(own) > KEPT_EVENTS:
                del own[: len(own) - KEPT_EVENTS]
        with self.lock:
            self.events.append({"t": round(event.time_s, 3), "kind": kind, "data": _rounded(data)})

    def end(self, result: RunResult) -> None:
        with self.lock:
            self.ended = result.stopped_by
        if self.rows:
            self._send(self.rows[-1])

    # -- frames --------------------------------------------------------------------------

    def _send(self, row: Row) -> None:
        self.latest = frame = self.frame(row)
        self.publish(frame)

    def frame(self, row: Row, wins: Mapping[str, int] | None = None) -> dict[str, Any]:
        """The frame of one history row: what the page shows of that control iteration
        (``wins``: each layer's wins up to it; default: so far)."""
        t, winner, move, left, right, gated, pose, proposals, readings, stack, arb, wired = row
        run = self._run
        if wins is None:
            wins = run.wins if run is not None else {}
        values = {name: _rounded(v) for (name, _), v in zip(self._signals, readings, strict=False)}
        layers = []
        above = True
        for layer, proposal in zip(stack, proposals, strict=False):
            b = layer.behaviour
            failed_at = self._failed.get(layer.name)
            if failed_at is not None and failed_at <= t + 1e-9:
                state = "failed"
            elif b.state is BehaviourState.DONE and proposal is None:
                state = "finished"
            else:
                state = "silent" if proposal is None else "proposing"
            role = ""
            if layer.name == winner:
                role, above = "winner", False
            elif proposal is not None and not above:
                role = "suppressed"
            layers.append(
                {
                    "name": layer.name,
                    "priority": layer.priority,
                    "type": layer.type,
                    "state": state,
                    "role": role,
                    "proposal": _proposal_text(proposal),
                    "reason": "" if state == "failed" else self._reason(layer, t, proposal, values),
                    "failure": b.failure if state == "failed" else None,
                    "wins": wins.get(layer.name, 0),
                }
            )
        return {
            "type": "frame",
            "run": self.run_number,
            "wall": time.time(),
            "t": round(t, 5),
            "winner": winner,
            "move": move,
            "motor": [round(left, 4), round(right, 4)],
            "gated": gated,
            "pose": None if pose is None else [round(v, 4) for v in pose],
            "lit": self._lit,
            "sensors": values,
            "layers": layers,
            "arb": _rounded(arb),
            "wires": _wire_frame(wired),
            "events": [e for e in list(self.events) if e["t"] <= t + 1e-9][-8:],
            "status": self.status(),
        }

    def _reason(self, layer: _Layer, t: float, proposal: Any, values: Mapping[str, Any]) -> str:
        """Why the layer proposes or is silent, in its type's words (as ``subsume explain``)."""
        b = layer.behaviour
        inputs = {slot: values[sig] for slot, sig in layer.inputs.items() if sig in values}
        events = tuple(e for e in self._own_events.get(layer.name, ()) if e[0] <= t + 1e-9)
        proposal = _rounded(proposal) if proposal is not None else None
        try:
            return type(b).explain(b.params, Moment(t, proposal, inputs, events))
        except Exception:  # a type's explanation must never break the page
            return ""

    def frame_at(self, t: float) -> dict[str, Any] | None:
        """The frame of the control iteration in effect at ``t`` (None: not kept)."""
        with self.lock:
            rows = list(self.rows)
        if not rows or not math.isfinite(t):
            return None
        lo, hi = 0, len(rows) - 1
        if t < rows[0][0] - 1e-9:
            return None
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if rows[mid][0] <= t + 1e-9:
                lo = mid
            else:
                hi = mid - 1
        wins: dict[str, int] = {}
        for r in rows[: lo + 1]:  # who had won how often by then (a few ms for 36,000)
            wins[r[1]] = wins.get(r[1], 0) + 1
        return self.frame(rows[lo], wins)

    def history(self, max_points: int = 4000) -> dict[str, Any]:
        """The run so far, thinned to ``max_points``: times, winners, poses, motors."""
        with self.lock:
            rows = list(self.rows)
        stride = max(1, math.ceil(len(rows) / max_points))
        picked = rows[::stride]
        if rows and picked[-1] is not rows[-1]:
            picked.append(rows[-1])
        return {
            "type": "history",
            "run": self.run_number,
            "t": [round(r[0], 4) for r in picked],
            "winner": [r[1] for r in picked],
            "pose": [
                None if r[6] is None else [round(r[6][0], 3), round(r[6][1], 3)] for r in picked
            ],
            "motor": [[round(r[3], 3), round(r[4], 3)] for r in picked],
        }


def _wire_frame(wired: tuple[tuple[Wire, ...], tuple[float | bool, ...]] | None) -> list[Any]:
    """Each wire as the page draws it: which, its state (``on``: ``by`` proposes;
    ``holding``: released, ``left_s`` of the hold to go; ``off``) and its own countdown."""
    if wired is None:
        return []
    out = []
    for (kind, by, of, hold_s), state in zip(*wired, strict=True):
        holding = type(state) is float
        out.append(
            {
                "kind": kind,
                "by": by,
                "of": of,
                "hold_s": hold_s,
                "state": "holding" if holding else "on" if state else "off",
                "left_s": round(state, 3) if holding else None,
            }
        )
    return out


def _inputs(configs: Mapping[str, Any], b: Behaviour[Any]) -> Mapping[str, str]:
    bc = configs.get(b.name)
    return dict(bc.inputs) if bc is not None else {}


def _wires(run: RunView) -> list[Any]:
    return [w.model_dump(mode="json") for w in getattr(run.config, "wires", []) or []]
