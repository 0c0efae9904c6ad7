"""A trace loaded into arrays, for every view of a run (plot, animation, explain, HTML).

:func:`load_trace` reads a ``subsume-trace/1`` file (see ``docs/trace.md``) with
:func:`subsume.trace.read_trace` and returns a :class:`TraceData`: one row per control
iteration (times, poses, winners, proposals, sensors, motor powers, gating), the events,
the behaviour stack in priority order and, for simulated runs, the arena geometry.

>>> data = load_trace("/tmp/t.jsonl")  # doctest: +SKIP
>>> i = data.index_at(41.85)  # doctest: +SKIP
>>> data.winners[i], data.motor[i], data.colours[data.winners[i] or NONE]  # doctest: +SKIP

Only numpy is needed here: no plotting library is imported.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from subsume.config.placed import PlacedArena, PlacedBucket, PlacedLamp, PlacedRock, PlacedWall
from subsume.errors import TraceError
from subsume.trace import read_trace, record_problem

__all__ = [
    "NONE",
    "PALETTE",
    "Arena",
    "BehaviourInfo",
    "Bucket",
    "Command",
    "Lamp",
    "Rock",
    "Stretch",
    "TraceData",
    "TraceEvent",
    "Wall",
    "behaviour_colours",
    "load_trace",
]

#: The key of "nobody proposed" in winner counts and colours (as in the ``end`` record).
NONE = "none"
#: Colours of the behaviours, highest priority first (hex RGB); repeats past ten layers.
PALETTE: tuple[str, ...] = (
    "#d62728",  # red: the top layer (robot4: bucket avoidance)
    "#ff7f0e",  # orange
    "#2ca02c",  # green
    "#1f77b4",  # blue
    "#9467bd",  # purple
    "#8c564b",  # brown
    "#e377c2",  # pink
    "#17becf",  # cyan
    "#bcbd22",  # olive
    "#393b79",  # indigo
)
#: The colour of iterations in which nobody proposed.
NONE_COLOUR = "#7f7f7f"

#: A proposal as written in a trace: a move name or ``[left, right]`` powers.
Command = str | tuple[float, float]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


def behaviour_colours(names: Sequence[str]) -> dict[str, str]:
    """One fixed colour per behaviour (``names`` highest priority first), plus :data:`NONE`."""
    colours = {name: PALETTE[i % len(PALETTE)] for i, name in enumerate(names)}
    colours[NONE] = NONE_COLOUR
    return colours


@dataclass(frozen=True)
class BehaviourInfo:
    """One layer of the stack, from the header, with its configuration when recorded."""

    name: str
    priority: int
    #: The class name (``ProximityAvoid``).
    type: str
    #: Input slot -> signal name, from the robot file (``{"range": "range"}``).
    inputs: dict[str, str] = field(default_factory=dict)
    #: The behaviour's params as validated (defaults filled in).
    params: dict[str, Any] = field(default_factory=dict)


#: The arena as placed for the run's seed: one definition, shared with the simulator that
#: wrote it (:mod:`subsume.config.placed`); the short names are kept for the views.
Arena = PlacedArena
Wall = PlacedWall
Lamp = PlacedLamp
Bucket = PlacedBucket
Rock = PlacedRock


@dataclass(frozen=True)
class TraceEvent:
    """An ``event`` record: its time, kind, and the rest of its fields."""

    t: float
    kind: str
    data: dict[str, Any]
    #: Index of the first iteration at or after the event (``len(data)`` if after the last).
    index: int

    def describe(self) -> str:
        """The fields as ``key value`` pairs, for one-line listings."""
        return ", ".join(f"{k} {v}" for k, v in self.data.items())


@dataclass(frozen=True)
class Stretch:
    """A maximal run of iterations ``[start, stop)`` with the same winner (None: nobody)."""

    winner: str | None
    start: int
    stop: int
    #: Time of the first iteration and the end of the last one (``t[stop - 1] + period``).
    t_start: float
    t_end: float

    @property
    def iterations(self) -> int:
        return self.stop - self.start

    @property
    def duration_s(self) -> float:
        return self.t_end - self.t_start


@dataclass
class TraceData:
    """A whole trace as arrays indexed by iteration ``i`` (0 .. ``n - 1``).

    Iteration ``i`` is the trace's ``it`` record with ``k == i + 1`` in a normal trace; it
    holds from ``t[i]`` until the next iteration. Per-iteration arrays all have length ``n``.
    """

    path: Path
    #: The header record as written.
    header: dict[str, Any]
    #: The ``end`` record, or None when the trace was cut off before it.
    end: dict[str, Any] | None
    #: The stack, highest priority first.
    behaviours: tuple[BehaviourInfo, ...]
    #: Seconds between control iterations (``header["control_period_s"]``).
    period_s: float
    #: ``sim``, ``serial`` or ``fake``.
    backend_type: str
    #: The arena (sim runs), or None.
    arena: Arena | None
    #: The robot's body radius from the robot file, or None.
    body_radius_m: float | None
    #: Iteration numbers ``k`` (from 1) and times ``t`` (seconds).
    k: IntArray
    t: FloatArray
    #: ``(n, 3)`` poses ``x_m, y_m, heading_rad``; None when the backend knew no pose.
    pose: FloatArray | None
    #: The winner of each iteration (None: nobody proposed) and its move name.
    winners: list[str | None]
    moves: list[str]
    #: Index of each iteration's winner in :attr:`names`, -1 when nobody proposed.
    winner_index: IntArray
    #: Every behaviour's standing proposal per iteration, by name.
    proposals: dict[str, list[Command | None]]
    #: ``(n, len(names))``: True where that behaviour had a proposal standing.
    proposing: BoolArray
    #: Sensor readings per iteration, by signal name: ``(n, count)`` for light sensors and
    #: rangefinders, ``(n,)`` for scalar signals (encoder ticks).
    sensors: dict[str, FloatArray]
    #: Sensor kinds from the robot file (``light``, ``rangefinder``, ``wheel_encoder``).
    sensor_kinds: dict[str, str]
    #: ``(n, 2)`` motor powers as sent (zero on gated iterations).
    motor: FloatArray
    #: True where a duty rule switched the motors off.
    gated: BoolArray
    #: The lamp lit during each iteration (-1: none, or not a sim run).
    lit_lamp: IntArray
    #: Every event, in trace order.
    events: tuple[TraceEvent, ...]
    #: The raw ``it`` records, for anything not in the arrays.
    records: list[dict[str, Any]] = field(repr=False)

    # -- the stack -------------------------------------------------------------------------

    @property
    def names(self) -> tuple[str, ...]:
        """Behaviour names, highest priority first."""
        return tuple(b.name for b in self.behaviours)

    @property
    def colours(self) -> dict[str, str]:
        """The colour of each behaviour and of :data:`NONE` (see :func:`behaviour_colours`)."""
        return behaviour_colours(self.names)

    def behaviour(self, name: str) -> BehaviourInfo:
        """The layer called ``name``; KeyError if there is none."""
        for b in self.behaviours:
            if b.name == name:
                return b
        raise KeyError(name)

    @property
    def duty(self) -> dict[str, int]:
        """Duty rules from the robot file: behaviour -> ``off_every``."""
        motor = self.header.get("config", {}).get("motor", {})
        return {str(r["behaviour"]): int(r["off_every"]) for r in motor.get("duty", [])}

    # -- time ------------------------------------------------------------------------------

    @property
    def n(self) -> int:
        """Number of control iterations."""
        return len(self.t)

    def __len__(self) -> int:
        return self.n

    @property
    def t_start(self) -> float:
        """Time of the first iteration (0.0 when there is none)."""
        return float(self.t[0]) if self.n else 0.0

    @property
    def t_end(self) -> float:
        """End of the last iteration: its time plus one period."""
        return float(self.t[-1]) + self.period_s if self.n else 0.0

    @property
    def duration_s(self) -> float:
        """Seconds of run the trace covers (the ``end`` record's ``sim_time_s`` if any)."""
        if self.end is not None and isinstance(self.end.get("sim_time_s"), int | float):
            return float(self.end["sim_time_s"])
        return float(self.t[-1]) if self.n else 0.0

    def index_at(self, t: float) -> int:
        """The iteration in effect at time ``t``: the last one with ``t[i] <= t``.

        Times before the first iteration give 0, after the last give ``n - 1``; an empty
        trace raises IndexError.
        """
        if not self.n:
            raise IndexError("the trace has no control iterations")
        i = int(np.searchsorted(self.t, t + 1e-9, side="right")) - 1
        return min(max(i, 0), self.n - 1)

    # -- derived views ---------------------------------------------------------------------

    def events_of(self, *kinds: str) -> list[TraceEvent]:
        """The events of these kinds (all events when none are given)."""
        if not kinds:
            return list(self.events)
        return [e for e in self.events if e.kind in kinds]

    def event_counts(self) -> dict[str, int]:
        """Number of events of each kind, most frequent first."""
        return dict(Counter(e.kind for e in self.events).most_common())

    def failed_by(self, t: float) -> dict[str, str]:
        """Behaviours that failed at or before ``t``: name -> ``"ExceptionType: message"``."""
        return {
            str(e.data.get("behaviour")): str(e.data.get("error", ""))
            for e in self.events
            if e.kind == "behaviour_failed" and e.t <= t + 1e-9
        }

    def finished_by(self, t: float) -> dict[str, float]:
        """Behaviours whose ``run()`` returned at or before ``t``: name -> when."""
        return {
            str(e.data.get("behaviour")): e.t
            for e in self.events
            if e.kind == "done" and e.t <= t + 1e-9
        }

    def stretches(self) -> list[Stretch]:
        """Maximal runs of the same winner, in order."""
        out: list[Stretch] = []
        if not self.n:
            return out
        idx = self.winner_index
        cuts = np.flatnonzero(idx[1:] != idx[:-1]) + 1
        starts = [0, *cuts.tolist()]
        stops = [*cuts.tolist(), self.n]
        for a, b in zip(starts, stops, strict=True):
            out.append(
                Stretch(
                    self.winners[a], a, b, float(self.t[a]), float(self.t[b - 1]) + self.period_s
                )
            )
        return out

    def handovers(self) -> int:
        """How often the winner changed from one iteration to the next (None counts too)."""
        return max(len(self.stretches()) - 1, 0)

    def wins(self) -> dict[str, int]:
        """Iterations won per behaviour (stack order) and by :data:`NONE`."""
        counts = np.bincount(self.winner_index + 1, minlength=len(self.names) + 1)
        out = {name: int(counts[j + 1]) for j, name in enumerate(self.names)}
        out[NONE] = int(counts[0])
        return out

    def control_share(self) -> dict[str, float]:
        """Fraction of iterations won per behaviour and by :data:`NONE` (as in ``end``)."""
        total = max(self.n, 1)
        return {name: count / total for name, count in self.wins().items()}

    def streak(self, i: int) -> int:
        """How many iterations in a row, ending at ``i``, the winner of ``i`` has won."""
        w = self.winner_index[i]
        j = i
        while j > 0 and self.winner_index[j - 1] == w:
            j -= 1
        return i - j + 1


# -- loading ---------------------------------------------------------------------------------


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


def _command(value: Any) -> Command | None:
    if value is None or isinstance(value, str):
        return value
    return (float(value[0]), float(value[1]))


def _behaviours(header: dict[str, Any]) -> tuple[BehaviourInfo, ...]:
    configured = {b.get("name"): b for b in header.get("config", {}).get("behaviours", []) or []}
    out = []
    for b in header.get("behaviours", []):
        cfg = configured.get(b["name"], {})
        out.append(
            BehaviourInfo(
                name=str(b["name"]),
                priority=int(b["priority"]),
                type=str(b.get("type", "")),
                inputs=dict(cfg.get("inputs") or {}),
                params=dict(cfg.get("params") or {}),
            )
        )
    out.sort(key=lambda b: b.priority, reverse=True)
    return tuple(out)


def _sensor_array(values: Iterable[Any]) -> FloatArray:
    rows = [
        [_float(v) for v in value] if isinstance(value, list | tuple) else _float(value)
        for value in values
    ]
    try:
        return np.asarray(rows, dtype=np.float64)
    except ValueError:  # ragged (a sensor's count changed): pad with NaN
        lists = [r if isinstance(r, list) else [r] for r in rows]
        width = max(len(r) for r in lists)
        return np.asarray([r + [math.nan] * (width - len(r)) for r in lists], dtype=np.float64)


def load_trace(path: str | Path) -> TraceData:
    """Read a trace into a :class:`TraceData`.

    Raises :class:`~subsume.errors.TraceError` (one line) for a missing, empty, truncated or
    non-trace file, and for a trace whose records lack the fields ``docs/trace.md`` lists.
    A trace without an ``end`` record (cut off between lines) loads, with ``end`` None.
    """
    p = Path(path)
    header, records = read_trace(p)
    try:
        return _build(p, header, records)
    except TraceError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise TraceError(
            f"{p}: not a trace this version can read ({type(exc).__name__}: {exc})"
        ) from None


def _build(p: Path, header: dict[str, Any], records: list[dict[str, Any]]) -> TraceData:
    its: list[dict[str, Any]] = []
    raw_events: list[dict[str, Any]] = []
    end: dict[str, Any] | None = None
    for line, rec in enumerate(records, start=2):
        kind = rec["type"]
        if kind in ("it", "event"):
            problem = record_problem(rec)
            if problem is not None:
                raise TraceError(f"{p}:{line}: {problem}")
            (its if kind == "it" else raw_events).append(rec)
        elif kind == "end":
            end = rec
    try:
        behaviours = _behaviours(header)
        backend = header.get("backend") or {}
        arena = Arena.from_json(backend["arena"]) if backend.get("arena") else None
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise TraceError(f"{p}:1: malformed trace header ({type(exc).__name__}: {exc})") from None
    names = [b.name for b in behaviours]
    # Behaviours that appear in the records but not in the header (should not happen).
    for rec in its:
        for name in rec.get("proposals") or {}:
            if name not in names:
                names.append(name)
                behaviours = (*behaviours, BehaviourInfo(name, -len(names), ""))
    position = {name: j for j, name in enumerate(names)}

    n = len(its)
    t = np.fromiter((float(r["t"]) for r in its), dtype=np.float64, count=n)
    k = np.fromiter((int(r["k"]) for r in its), dtype=np.int64, count=n)
    winners: list[str | None] = [r["winner"] for r in its]
    winner_index = np.fromiter(
        (-1 if w is None else position.get(w, -1) for w in winners), dtype=np.int64, count=n
    )
    moves = [str(r.get("move", "stop" if r["winner"] is None else "")) for r in its]
    proposals: dict[str, list[Command | None]] = {
        name: [_command((r.get("proposals") or {}).get(name)) for r in its] for name in names
    }
    proposing = np.zeros((n, len(names)), dtype=np.bool_)
    for j, name in enumerate(names):
        proposing[:, j] = [c is not None for c in proposals[name]]
    motor = np.asarray(
        [[float(r["motor"][0]), float(r["motor"][1])] for r in its], dtype=np.float64
    )
    motor = motor.reshape(n, 2)
    gated = np.fromiter((bool(r.get("gated", False)) for r in its), dtype=np.bool_, count=n)

    pose: FloatArray | None = None
    if any(r.get("pose") is not None for r in its):
        pose = np.asarray(
            [
                [_float(v) for v in r["pose"]] if r.get("pose") is not None else [math.nan] * 3
                for r in its
            ],
            dtype=np.float64,
        ).reshape(n, 3)

    config = header.get("config") or {}
    sensor_cfg = config.get("sensors") or {}
    sensor_names = list(sensor_cfg)
    for r in its:
        for name in r.get("sensors") or {}:
            if name not in sensor_names:
                sensor_names.append(name)
    sensors = {
        name: _sensor_array((r.get("sensors") or {}).get(name) for r in its)
        for name in sensor_names
    }
    sensor_kinds = {
        name: str((sensor_cfg.get(name) or {}).get("kind", "unknown")) for name in sensor_names
    }

    events = tuple(
        TraceEvent(
            t=float(e["t"]),
            kind=str(e["kind"]),
            data={key: v for key, v in e.items() if key not in ("type", "t", "kind")},
            index=int(np.searchsorted(t, float(e["t"]) - 1e-9, side="left")),
        )
        for e in raw_events
    )

    lit = np.full(n, -1, dtype=np.int64)
    if arena is not None and arena.lit_lamp is not None:
        lit[:] = arena.lit_lamp
        for e in events:
            if e.kind == "bulb_reached":
                nxt = e.data.get("next")
                lit[e.index :] = -1 if nxt is None else int(nxt)

    body = config.get("body") or {}
    radius = body.get("radius_m")
    return TraceData(
        path=p,
        header=header,
        end=end,
        behaviours=behaviours,
        period_s=float(header.get("control_period_s") or (t[1] - t[0] if n > 1 else 0.05)),
        backend_type=str(backend.get("type", "unknown")),
        arena=arena,
        body_radius_m=None if radius is None else float(radius),
        k=k,
        t=t,
        pose=pose,
        winners=winners,
        moves=moves,
        winner_index=winner_index,
        proposals=proposals,
        proposing=proposing,
        sensors=sensors,
        sensor_kinds=sensor_kinds,
        motor=motor,
        gated=gated,
        lit_lamp=lit,
        events=events,
        records=its,
    )
