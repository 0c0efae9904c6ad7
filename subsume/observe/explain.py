"""``subsume explain``: who had control at one instant, and why, from a trace.

``explain_at(data, t)`` describes the control iteration in effect at time ``t``: every
layer's proposal or silence in priority order, the winner, the inputs the winner reads
(the sensor values at that iteration, the motor state), the duty rule and whether it gated
the motors. ``explain_trace_at(path, t)`` gives the same from one pass that keeps two
iterations (:class:`subsume.observe.trace_stats.WindowAt`). The summary of the whole run
(``summarize``, ``format_summary``) is :mod:`subsume.observe.summary`'s, named here too.

Both return dataclasses (``to_json()`` for ``--json``) and have a ``format_*`` function for
the text the command prints.

>>> data = load_trace("/tmp/t.jsonl")  # doctest: +SKIP
>>> print(format_explanation(explain_at(data, 41.85)))  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from subsume.core.behaviour import Behaviour, Moment
from subsume.errors import TraceError, UsageError
from subsume.observe.chatter import Chatter, find_chatter
from subsume.observe.sensor_views import sensor_views
from subsume.observe.summary import (
    Share,
    Summary,
    _event_json,
    _event_line,
    _plain,
    _show,
    format_summary,
    summarize,
)
from subsume.observe.trace_data import BehaviourInfo, Command, TraceData, TraceEvent
from subsume.schema.sensor import SensorView

__all__ = [
    "Chatter",
    "Duty",
    "Explanation",
    "Input",
    "Layer",
    "Share",
    "Summary",
    "explain_at",
    "explain_trace_at",
    "find_chatter",
    "format_explanation",
    "format_summary",
    "summarize",
]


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


def _reason(
    b: BehaviourInfo,
    proposal: Command | None,
    data: TraceData,
    i: int,
    t: float,
    types: dict[str, type[Behaviour[Any]] | None],
    own_events: dict[str, list[TraceEvent]],
) -> str:
    """Why ``b`` proposes or is silent, in its type's own words (:meth:`Behaviour.explain`).

    The type is looked up by the name the robot file gave it and its params validated again,
    so the sentence uses the values the run used; a type that is not installed here says
    nothing.
    """
    cls = types.get(b.name)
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
    events = tuple((e.t, e.kind, e.data) for e in own_events.get(b.name, ()) if e.t <= t + 1e-9)
    try:
        return cls.explain(params, Moment(t, proposal, inputs, events))
    except Exception:  # a type's explanation must never break explain
        return ""


def _behaviour_types(data: TraceData) -> dict[str, type[Behaviour[Any]] | None]:
    """Each layer's type by name, looked up once (looked up per layer, explaining a stack
    of N layers cost N squared)."""
    from subsume.core.registry import resolve
    from subsume.errors import PluginError

    config = data.header.get("config")
    layers = config.get("behaviours") if isinstance(config, dict) else None
    types: dict[str, type[Behaviour[Any]] | None] = {}
    for layer in layers if isinstance(layers, list) else []:
        if not isinstance(layer, dict) or layer.get("name") in types:
            continue
        type_name = layer.get("type")
        try:
            found = resolve(type_name) if isinstance(type_name, str) else None
        except PluginError:
            found = None
        types[str(layer.get("name"))] = found
    return types


def _events_by_behaviour(data: TraceData) -> dict[str, list[TraceEvent]]:
    out: dict[str, list[TraceEvent]] = {}
    for e in data.events:
        name = e.data.get("behaviour")
        if isinstance(name, str):
            out.setdefault(name, []).append(e)
    return out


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
    _check_at(data.path, data.n, data.t_end, data.duration_s, at_s)
    i = data.index_at(at_s)
    return _explain(data, i, at_s, index=i, iterations=data.n, streak=lambda: data.streak(i))


def explain_trace_at(path: str | Path, at_s: float) -> Explanation:
    """:func:`explain_at` of the trace at ``path``, read in one pass that keeps only the
    iteration in effect at ``at_s``, the one before it, and the events."""
    from subsume.observe.trace_stats import load_window

    w = load_window(path, at_s)
    _check_at(w.data.path, w.iterations, w.t_end, w.duration_s, at_s)
    return _explain(
        w.data, w.data.n - 1, at_s, index=w.index, iterations=w.iterations, streak=lambda: w.streak
    )


def _check_at(path: Path, n: int, t_end: float, duration_s: float, at_s: float) -> None:
    if not n:
        raise TraceError(f"{path}: the trace has no control iterations, nothing to explain")
    if not (math.isfinite(at_s) and 0 <= at_s < t_end + 1e-9):
        raise UsageError(f"--at {at_s:g} s is outside the run (0 to {duration_s:g} s)")


def _explain(
    data: TraceData,
    i: int,
    at_s: float,
    *,
    index: int,
    iterations: int,
    streak: Callable[[], int],
) -> Explanation:
    """The explanation of row ``i`` of ``data``: iteration ``index`` of ``iterations``."""
    t = float(data.t[i])
    note = ""
    if at_s < t - 1e-9:
        note = f"{at_s:g} s is before the first control iteration; showing the first"
    winner = data.winners[i]
    failed = data.failed_by(t)
    finished = data.finished_by(t)
    layers: list[Layer] = []
    above = True
    types, own_events = _behaviour_types(data), _events_by_behaviour(data)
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
            reason = (
                "" if state == "failed" else _reason(b, proposal, data, i, t, types, own_events)
            )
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
        won = streak()
        gated = bool(data.gated[i])
        to_next = n - won % n if won % n else n
        duty = Duty(winner, n, won, gated, int(data.k[i]) + (0 if gated else to_next))

    before = [e for e in data.events if e.t <= t + 1e-9]
    after = [e for e in data.events if e.t > t + 1e-9]
    pose = None
    if data.pose is not None and np.isfinite(data.pose[i]).all():
        x, y, h = (float(v) for v in data.pose[i])
        pose = (x, y, h)
    lit = int(data.lit_lamp[i])
    return Explanation(
        at_s=at_s,
        index=index,
        k=int(data.k[i]),
        t=t,
        iterations=iterations,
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
