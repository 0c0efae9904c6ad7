"""``subsume explain``: who had control, and why, from a trace; or a summary of the run.

``explain_at(data, t)`` describes the control iteration in effect at time ``t``: every
layer's proposal or silence in priority order, the winner, the inputs the winner reads
(the sensor values at that iteration, the motor state), the duty rule and whether it gated
the motors. ``summarize(data)`` gives the control share per behaviour, the hand-overs,
the longest stretch of control per behaviour, and the events.

Both return dataclasses (``to_json()`` for ``--json``) and have a ``format_*`` function for
the text the command prints.

>>> data = load_trace("/tmp/t.jsonl")  # doctest: +SKIP
>>> print(format_explanation(explain_at(data, 41.85)))  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import ValidationError

from subsume.behaviour import Behaviour, Moment
from subsume.errors import TraceError, UsageError
from subsume.missions.base import format_metric
from subsume.observe.sensor_views import sensor_views
from subsume.observe.trace_data import (
    NONE,
    BehaviourInfo,
    Command,
    TraceData,
    TraceEvent,
)
from subsume.sensors.base import SensorView
from subsume.text import plural

__all__ = [
    "Chatter",
    "Duty",
    "Explanation",
    "Input",
    "Layer",
    "Share",
    "Summary",
    "explain_at",
    "find_chatter",
    "format_explanation",
    "format_summary",
    "summarize",
]

#: Events listed by time in a summary.
FIRST_EVENTS = 10


# -- one instant -----------------------------------------------------------------------------


@dataclass
class Layer:
    """One behaviour at one iteration."""

    name: str
    priority: int
    type: str
    #: ``proposing``, ``silent``, ``failed`` or ``finished`` (its ``run()`` returned).
    state: str
    proposal: Command | None
    #: ``winner``, ``suppressed`` (proposing below the winner), or ``""``.
    role: str
    #: Why it proposes or is silent, where its type is known (a sentence), else ``""``.
    reason: str = ""
    failure: str | None = None


@dataclass
class Input:
    """A signal the winner reads, and its value at this iteration."""

    slot: str
    signal: str
    kind: str
    value: Any
    #: The value as every view prints it (its kind's :meth:`SensorView.text`).
    text: str = ""


@dataclass
class Duty:
    """The winner's duty rule and what it did this iteration."""

    behaviour: str
    off_every: int
    #: Iterations in a row the winner has won, this one included.
    streak: int
    gated: bool
    #: Iteration number ``k`` of the next gated iteration if the winner keeps control.
    next_gated_k: int


@dataclass
class Explanation:
    """Who had control at one instant, and why (see :func:`explain_at`)."""

    at_s: float
    index: int
    k: int
    t: float
    iterations: int
    winner: str | None
    move: str
    motor: tuple[float, float]
    gated: bool
    layers: list[Layer]
    inputs: list[Input]
    #: The motor signal the behaviours read at this iteration: the previous iteration's.
    previous_motor: dict[str, Any] | None
    duty: Duty | None
    sensors: dict[str, Any]
    pose: tuple[float, float, float] | None
    lit_lamp: int | None
    #: The last event at or before ``t`` and the next one after it.
    event_before: dict[str, Any] | None
    event_after: dict[str, Any] | None
    note: str = ""
    #: What wires and commitment did at this iteration (traces of wired arbitration only).
    wiring: str = ""
    #: Each sensor's reading as every view prints it (switches as ``off``/``on``).
    sensor_text: dict[str, str] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = _plain(dataclasses.asdict(self))
        return out


def _value(values: np.ndarray[Any, Any], i: int) -> Any:
    row = values[i]
    if values.ndim == 1:
        v = float(row)
        return int(v) if math.isfinite(v) and v.is_integer() else v
    return [float(v) for v in row]


def _event_json(e: TraceEvent | None) -> dict[str, Any] | None:
    if e is None:
        return None
    return {"t": e.t, "kind": e.kind, **e.data}


def _fmt(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}f}"


def _reason(b: BehaviourInfo, proposal: Command | None, data: TraceData, i: int, t: float) -> str:
    """Why ``b`` proposes or is silent, in its type's own words (:meth:`Behaviour.explain`).

    The type is looked up by the name the robot file gave it and its params validated again,
    so the sentence uses the values the run used; a type that is not installed here says
    nothing.
    """
    cls = _behaviour_type(data, b.name)
    if cls is None:
        return ""
    try:
        params = cls.Params.model_validate(b.params)
    except ValidationError:
        return ""
    inputs = {
        slot: _value(data.sensors[signal], i)
        for slot, signal in b.inputs.items()
        if signal in data.sensors
    }
    events = tuple(
        (e.t, e.kind, e.data)
        for e in data.events
        if e.t <= t + 1e-9 and e.data.get("behaviour") == b.name
    )
    try:
        return cls.explain(params, Moment(t, proposal, inputs, events))
    except Exception:  # a type's explanation must never break explain
        return ""


def _behaviour_type(data: TraceData, name: str) -> type[Behaviour[Any]] | None:
    from subsume.errors import PluginError
    from subsume.registry import resolve

    config = data.header.get("config")
    layers = config.get("behaviours") if isinstance(config, dict) else None
    for layer in layers if isinstance(layers, list) else []:
        if isinstance(layer, dict) and layer.get("name") == name:
            type_name = layer.get("type")
            if not isinstance(type_name, str):
                return None
            try:
                return resolve(type_name)
            except PluginError:
                return None
    return None


def _wiring(arb: dict[str, Any] | None, winner: str | None) -> str:
    """A sentence from an iteration's ``arb`` record: where the command entered, and why."""
    if not arb:
        return ""
    parts: list[str] = []
    at = arb.get("at")
    if winner is not None and at is not None and at != winner:
        how = "held by" if arb.get("held") else "through"
        parts.append(f"{winner}'s command enters at {at}'s place, {how} its suppress wire")
    elif arb.get("held"):
        parts.append(f"{winner}'s command is held by a suppress wire")
    if arb.get("committed"):
        parts.append(f"{winner} keeps control by commitment (min_hold_s)")
    inhibited = arb.get("inhibited") or []
    if inhibited:
        parts.append("inhibited by a wire: " + ", ".join(inhibited))
    return "; ".join(parts)


def explain_at(data: TraceData, at_s: float) -> Explanation:
    """Who had control at ``at_s`` seconds, and why.

    Raises :class:`~subsume.errors.UsageError` for a time outside the run and
    :class:`~subsume.errors.TraceError` for a trace with no control iterations.
    """
    if not data.n:
        raise TraceError(f"{data.path}: the trace has no control iterations, nothing to explain")
    if not (math.isfinite(at_s) and 0 <= at_s < data.t_end + 1e-9):
        raise UsageError(f"--at {at_s:g} s is outside the run (0 to {data.duration_s:g} s)")
    i = data.index_at(at_s)
    t = float(data.t[i])
    note = ""
    if at_s < t - 1e-9:
        note = f"{at_s:g} s is before the first control iteration; showing the first"
    winner = data.winners[i]
    failed = data.failed_by(t)
    finished = data.finished_by(t)
    layers: list[Layer] = []
    above = True
    for b in data.behaviours:
        proposal = data.proposals[b.name][i]
        state = "failed" if b.name in failed else "silent" if proposal is None else "proposing"
        role = ""
        if b.name == winner:
            role, above = "winner", False
        elif proposal is not None and not above:
            role = "suppressed"
        if b.name in finished:
            state, reason = "finished", f"its run() returned at {finished[b.name]:g} s"
        else:
            reason = "" if state == "failed" else _reason(b, proposal, data, i, t)
        layers.append(
            Layer(b.name, b.priority, b.type, state, proposal, role, reason, failed.get(b.name))
        )

    inputs: list[Input] = []
    previous: dict[str, Any] | None = None
    if i > 0:
        previous = {
            "k": int(data.k[i - 1]),
            "motor": [float(v) for v in data.motor[i - 1]],
            "move": data.moves[i - 1],
            "winner": data.winners[i - 1],
            "gated": bool(data.gated[i - 1]),
        }
    views = sensor_views(data.header)
    plain = SensorView()  # a sensor whose kind is not installed here: numbers
    readings = {
        name: views.get(name, plain).plain(_value(values, i))
        for name, values in data.sensors.items()
    }
    # Switches by their states' names; numbers as explain has always printed them.
    sensor_text = {
        name: views[name].text(v) if name in views and views[name].states else _show(v)
        for name, v in readings.items()
    }
    if winner is not None:
        info = data.behaviour(winner)
        for slot, name in info.inputs.items():
            if name in data.sensors:
                kind = data.sensor_kinds.get(name, "?")
                inputs.append(Input(slot, name, kind, readings[name], sensor_text[name]))
            elif name == "motor":
                inputs.append(Input(slot, name, "motor", previous))
            else:
                inputs.append(Input(slot, name, "?", None))

    duty: Duty | None = None
    rules = data.duty
    if winner is not None and winner in rules:
        n = rules[winner]
        streak = data.streak(i)
        gated = bool(data.gated[i])
        to_next = n - streak % n if streak % n else n
        duty = Duty(winner, n, streak, gated, int(data.k[i]) + (0 if gated else to_next))

    before = [e for e in data.events if e.t <= t + 1e-9]
    after = [e for e in data.events if e.t > t + 1e-9]
    pose = None
    if data.pose is not None and np.isfinite(data.pose[i]).all():
        x, y, h = (float(v) for v in data.pose[i])
        pose = (x, y, h)
    lit = int(data.lit_lamp[i])
    return Explanation(
        at_s=at_s,
        index=i,
        k=int(data.k[i]),
        t=t,
        iterations=data.n,
        winner=winner,
        move=data.moves[i],
        motor=(float(data.motor[i, 0]), float(data.motor[i, 1])),
        gated=bool(data.gated[i]),
        layers=layers,
        inputs=inputs,
        previous_motor=previous,
        duty=duty,
        sensors=readings,
        sensor_text=sensor_text,
        pose=pose,
        lit_lamp=None if lit < 0 else lit,
        event_before=_event_json(before[-1] if before else None),
        event_after=_event_json(after[0] if after else None),
        wiring=_wiring(data.records[i].get("arb"), winner),
        note=note,
    )


def _show(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.3f}".rstrip("0").rstrip(".") if math.isfinite(value) else "-"
    if isinstance(value, dict):
        return ", ".join(f"{k} {_show(v)}" for k, v in value.items())
    return str(value)


def _command(c: Command | None) -> str:
    if c is None:
        return "-"
    if isinstance(c, str):
        return c
    return f"[{c[0]:.2f}, {c[1]:.2f}]"


def _ordinal(n: int) -> str:
    if 10 <= n % 100 <= 20:
        return f"{n}th"
    return f"{n}{ {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th') }"


def _event_line(e: dict[str, Any]) -> str:
    rest = ", ".join(f"{k} {_show(v)}" for k, v in e.items() if k not in ("t", "kind"))
    return f"{e['t']:.2f} s {e['kind']}" + (f" ({rest})" if rest else "")


def format_explanation(e: Explanation) -> str:
    """The text ``subsume explain --at`` prints."""
    lines = [f"at {e.at_s:g} s: control iteration {e.k} of {e.iterations} (t = {e.t:g} s)"]
    if e.note:
        lines.append(f"  ({e.note})")
    if e.winner is None:
        lines.append("winner: nobody proposed; the motors stop")
    else:
        prio = next(layer.priority for layer in e.layers if layer.name == e.winner)
        lines.append(
            f"winner: {e.winner} (priority {prio}), move {e.move},"
            f" motors [{e.motor[0]:.2f}, {e.motor[1]:.2f}]" + (" (gated: off)" if e.gated else "")
        )
    above = [layer for layer in e.layers if layer.role == "winner"]
    if above:
        higher = [
            f"{layer.name} ({layer.priority}) {layer.state}"
            for layer in e.layers
            if layer.priority > above[0].priority
        ]
        why = "the highest-priority layer proposing"
        if e.wiring:
            why = f"in control by the wires ({e.wiring})"
        lines.append(
            f"why: {e.winner} is {why}"
            + (f"; above it: {', '.join(higher)}" if higher else "; it is the top layer")
        )
    elif e.winner is None:
        lines.append("why: no layer was proposing")
        if e.wiring:
            lines.append(f"wires: {e.wiring}")
    lines.append("")
    lines.append("layers, highest priority first:")
    width = max((len(layer.name) for layer in e.layers), default=4)
    for layer in e.layers:
        mark = ">" if layer.role == "winner" else " "
        if layer.state == "failed":
            what = f"FAILED ({layer.failure})"
        elif layer.state == "finished":
            what = "finished"
        elif layer.proposal is None:
            what = "silent"
        else:
            what = f"proposes {_command(layer.proposal)}"
            if layer.role == "winner":
                what += ": WINS"
            elif layer.role == "suppressed":
                what += ": suppressed by a higher layer"
        lines.append(f" {mark}{layer.priority:>4}  {layer.name:<{width}}  {what}")
        if layer.reason:
            lines.append(f"        {'':<{width}}  {layer.reason}")
    if e.winner is not None:
        lines.append("")
        lines.append(f"inputs {e.winner} reads (their latest values at this iteration):")
        if not e.inputs:
            lines.append("  none")
        for inp in e.inputs:
            if inp.kind == "motor":
                v = inp.value
                shown = (
                    "no iteration yet"
                    if v is None
                    else f"iteration {v['k']}: {v['winner'] or 'nobody'} {v['move']},"
                    f" motors {_show(v['motor'])}" + (" (gated)" if v["gated"] else "")
                )
                lines.append(f"  {inp.slot} = {inp.signal} (motor state): {shown}")
            else:
                shown = inp.text or _show(inp.value)
                lines.append(f"  {inp.slot} = {inp.signal} ({inp.kind}): {shown}")
    lines.append("")
    if e.duty is not None:
        d = e.duty
        state = (
            "so the motors are off this iteration"
            if d.gated
            else f"motors on; the next off is iteration {d.next_gated_k} if it keeps control"
        )
        nth = _ordinal(d.off_every)
        lines.append(
            f"duty: {d.behaviour} has off_every {d.off_every} (motors off on every {nth}"
            f" iteration it wins in a row); it has won {d.streak} in a row, {state}"
        )
    else:
        lines.append(f"duty: no duty rule for {e.winner or 'nobody'}; motors as proposed")
    lines.append("")
    lines.append(
        "sensors: "
        + "; ".join(
            f"{name} {e.sensor_text.get(name) or _show(value)}" for name, value in e.sensors.items()
        )
    )
    if e.pose is not None:
        x, y, h = e.pose
        lines.append(f"pose: x {x:.3f} m, y {y:.3f} m, heading {math.degrees(h):.0f} deg")
    if e.lit_lamp is not None:
        lines.append(f"lit lamp: {e.lit_lamp}")
    if e.event_before is not None:
        lines.append(f"last event: {_event_line(e.event_before)}")
    if e.event_after is not None:
        lines.append(f"next event: {_event_line(e.event_after)}")
    return "\n".join(lines)


# -- the whole run ---------------------------------------------------------------------------


@dataclass
class Share:
    """One behaviour's control over the whole run (``name`` ``none``: nobody proposed)."""

    name: str
    priority: int | None
    iterations: int
    share: float
    stretches: int
    #: The longest stretch of control: seconds, and when it began and ended.
    longest_s: float
    longest_from_s: float | None
    longest_to_s: float | None


@dataclass
class Summary:
    """A run at a glance (see :func:`summarize`)."""

    path: str
    robot: str
    seed: Any
    backend: str
    arena: str | None
    duration_s: float
    iterations: int
    stopped_by: str | None
    shares: list[Share]
    handovers: int
    #: The most frequent hand-overs: ``[from, to, count]`` (``none``: nobody).
    handover_pairs: list[tuple[str, str, int]]
    gated: int
    event_counts: dict[str, int]
    first_events: list[dict[str, Any]]
    failures: dict[str, str]
    #: What the mission scored, from the ``end`` record (empty: no mission, or cut off).
    metrics: dict[str, Any]
    complete: bool = True
    #: The ``end`` record's control share, when it has one, for comparison.
    end_share: dict[str, float] = field(default_factory=dict)
    #: Things worth a look (chatter), one sentence each, with the remedy.
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = _plain(dataclasses.asdict(self))
        return out


@dataclass(frozen=True)
class Chatter:
    """The second of a run in which the winner switched most often."""

    #: Winner switches within that second.
    switches: int
    #: When the second begins (the time of its first switch).
    at_s: float
    #: The two layers that traded control most often in it (``none``: nobody).
    pair: tuple[str, str]


def find_chatter(data: TraceData, window_s: float = 1.0) -> Chatter | None:
    """The ``window_s`` of the run with the most winner switches, or None without any."""
    stretches = data.stretches()
    switches = [
        (b.t_start, (a.winner or NONE, b.winner or NONE)) for a, b in itertools.pairwise(stretches)
    ]
    best: tuple[int, int] | None = None  # (count, index of the window's first switch)
    lo = 0
    for hi, (t, _) in enumerate(switches):
        while t - switches[lo][0] >= window_s - 1e-9:
            lo += 1
        if best is None or hi - lo + 1 > best[0]:
            best = (hi - lo + 1, lo)
    if best is None:
        return None
    count, first = best
    pairs = Counter(tuple(sorted(pair)) for _, pair in switches[first : first + count]).most_common(
        1
    )
    a, b = pairs[0][0]
    return Chatter(count, switches[first][0], (a, b))


def chatter_note(chatter: Chatter | None) -> str | None:
    """A sentence about chatter above the linter's threshold, or None."""
    from subsume.lint import CHATTER_SWITCHES_PER_S

    if chatter is None or chatter.switches <= CHATTER_SWITCHES_PER_S:
        return None
    a, b = chatter.pair
    return (
        f"chatter: the winner switched {chatter.switches} times in one second from"
        f" {chatter.at_s:.2f} s, mostly between '{a}' and '{b}'; a min_hold_s on one of them"
        " keeps it in control (see docs/arbitration.md)"
    )


def summarize(data: TraceData, *, first_events: int = FIRST_EVENTS) -> Summary:
    """Control share, hand-overs, longest stretches and events of the whole trace."""
    wins = data.wins()
    total = max(data.n, 1)
    stretches = data.stretches()
    shares: list[Share] = []
    priorities: dict[str, int | None] = {b.name: b.priority for b in data.behaviours}
    priorities[NONE] = None
    for name in [*data.names, NONE]:
        mine = [s for s in stretches if (s.winner or NONE) == name]
        longest = max(mine, key=lambda s: s.duration_s, default=None)
        if name == NONE and not mine:
            continue
        shares.append(
            Share(
                name=name,
                priority=priorities[name],
                iterations=wins[name],
                share=wins[name] / total,
                stretches=len(mine),
                longest_s=0.0 if longest is None else longest.duration_s,
                longest_from_s=None if longest is None else longest.t_start,
                longest_to_s=None if longest is None else longest.t_end,
            )
        )
    pairs = Counter(
        ((a.winner or NONE), (b.winner or NONE)) for a, b in itertools.pairwise(stretches)
    )
    end = data.end or {}
    arena = data.arena.name if data.arena is not None else None
    return Summary(
        path=str(data.path),
        robot=str(data.header.get("robot", "?")),
        seed=data.header.get("seed"),
        backend=data.backend_type,
        arena=arena,
        duration_s=data.duration_s,
        iterations=data.n,
        stopped_by=end.get("stopped_by"),
        shares=shares,
        handovers=data.handovers(),
        handover_pairs=[(a, b, c) for (a, b), c in pairs.most_common(5)],
        gated=int(data.gated.sum()),
        event_counts=data.event_counts(),
        first_events=[_event_json(e) or {} for e in data.events[:first_events]],
        failures={
            str(e.data.get("behaviour")): str(e.data.get("error", ""))
            for e in data.events_of("behaviour_failed")
        },
        metrics=dict(end.get("metrics") or {}),
        complete=data.end is not None,
        end_share={str(k): float(v) for k, v in (end.get("control_share") or {}).items()},
        notes=[n for n in (chatter_note(find_chatter(data)),) if n is not None],
    )


def format_summary(s: Summary) -> str:
    """The text ``subsume explain`` prints without ``--at``."""
    where = f"{s.backend} backend" + (f", arena '{s.arena}'" if s.arena else "")
    head = f"{s.path}: {s.robot}, seed {s.seed}, {where}: {s.duration_s:g} s,"
    head += f" {plural(s.iterations, 'control iteration')}"
    head += f", stopped by {s.stopped_by}" if s.stopped_by else " (cut off: no end record)"
    lines = [head, "", "control share (iterations won), highest priority first:"]
    width = max((len(sh.name) for sh in s.shares), default=4)
    for sh in s.shares:
        prio = "" if sh.priority is None else str(sh.priority)
        longest = (
            f"longest {sh.longest_s:.2f} s ({sh.longest_from_s:.2f}-{sh.longest_to_s:.2f} s)"
            if sh.longest_from_s is not None and sh.longest_to_s is not None
            else "never in control"
        )
        lines.append(
            f"  {prio:>4}  {sh.name:<{width}}  {sh.share * 100:5.1f}%  {sh.iterations:>6} it"
            f"  {sh.stretches:>4} {'stretch' if sh.stretches == 1 else 'stretches':<9}  {longest}"
        )
    lines.append("")
    lines.append(f"hand-overs: {s.handovers}")
    if s.handover_pairs:
        pairs = ", ".join(f"{a} -> {b} {c}" for a, b, c in s.handover_pairs)
        lines.append(f"  most often: {pairs}")
    if s.gated:
        lines.append(f"duty-gated iterations (motors off): {s.gated}")
    if s.metrics:
        lines.append("mission: " + ", ".join(format_metric(k, v) for k, v in s.metrics.items()))
    if s.failures:
        lines.append("failed: " + "; ".join(f"{k}: {v}" for k, v in s.failures.items()))
    lines.extend(f"note: {note}" for note in s.notes)
    lines.append("")
    total = sum(s.event_counts.values())
    if not total:
        lines.append("events: none")
    else:
        counts = ", ".join(f"{k} {v}" for k, v in s.event_counts.items())
        lines.append(f"events: {total} ({counts})")
        if total > len(s.first_events):
            lines.append(f"  the first {len(s.first_events)}:")
        for e in s.first_events:
            lines.append(f"  {_event_line(e)}")
    return "\n".join(lines)


def _plain(value: Any) -> Any:
    """Tuples as lists, floats rounded to 6 places: JSON-ready."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, float):
        return round(value, 6) if math.isfinite(value) else None
    return value
