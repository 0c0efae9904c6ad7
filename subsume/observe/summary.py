"""The summary of a whole run, as ``subsume explain`` prints it without ``--at``.

``summarize(data)`` gives the control share per behaviour, the hand-overs, the longest
stretch of control per behaviour, and the events, of a loaded trace or of a run's
statistics read in one pass (:func:`subsume.observe.trace_stats.load_stats`); ``to_json()``
for ``--json``, :func:`format_summary` for the text.

>>> print(format_summary(summarize(load_stats("/tmp/t.jsonl"))))  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from subsume.missions.base import format_metric
from subsume.observe.chatter import chatter_note, find_chatter
from subsume.observe.trace_data import NONE, TraceEvent
from subsume.text import plural

if TYPE_CHECKING:
    from subsume.observe.trace_data import TraceData
    from subsume.observe.trace_stats import TraceStats

__all__ = ["FIRST_EVENTS", "Share", "Summary", "format_summary", "summarize"]

#: Events listed by time in a summary.
FIRST_EVENTS = 10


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


def summarize(data: TraceData | TraceStats, *, first_events: int = FIRST_EVENTS) -> Summary:
    """Control share, hand-overs, longest stretches and events of the whole trace.

    A :class:`~subsume.observe.trace_stats.TraceStats` (``load_stats``) gives the same
    summary as the loaded trace, in memory that does not grow with the run's length.
    """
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
        gated=data.gated_count(),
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


def _event_json(e: TraceEvent | None) -> dict[str, Any] | None:
    if e is None:
        return None
    return {"t": e.t, "kind": e.kind, **e.data}


def _show(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.3f}".rstrip("0").rstrip(".") if math.isfinite(value) else "-"
    if isinstance(value, dict):
        return ", ".join(f"{k} {_show(v)}" for k, v in value.items())
    return str(value)


def _event_line(e: dict[str, Any]) -> str:
    rest = ", ".join(f"{k} {_show(v)}" for k, v in e.items() if k not in ("t", "kind"))
    return f"{e['t']:.2f} s {e['kind']}" + (f" ({rest})" if rest else "")


def _plain(value: Any) -> Any:
    """Tuples as lists, floats rounded to 6 places: JSON-ready."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, float):
        return round(value, 6) if math.isfinite(value) else None
    return value
