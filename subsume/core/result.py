"""What a run did: :class:`RunResult`, for summaries, ``--json`` output and tests."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from subsume.core.backend import BackendEvent

__all__ = ["MAX_DURATION_S", "MAX_KEPT_EVENTS", "RECENT_EVENTS", "RunResult"]

#: The longest run, seconds (about 32 years): beyond it an iteration count no longer fits
#: a float's exact integers at any sane control rate.
MAX_DURATION_S = 1e9
#: Events a run keeps in memory in full (the trace records every one).
MAX_KEPT_EVENTS = 5000
#: The latest events kept for live views.
RECENT_EVENTS = 32


@dataclass
class RunResult:
    """What a run did, for summaries, ``--json`` output and tests."""

    seed: int
    sim_time_s: float
    wall_time_s: float
    iterations: int
    wins: dict[str, int]
    events: list[BackendEvent]
    failures: dict[str, str]
    stopped_by: str
    backend: dict[str, Any] = field(default_factory=dict)
    #: What the mission scored (see :mod:`subsume.missions`), by metric name.
    metrics: dict[str, Any] = field(default_factory=dict)
    #: The mission's metric descriptions (name -> kind), for summaries.
    metric_kinds: dict[str, str] = field(default_factory=dict)
    #: Every event kind and how often it happened; ``events`` keeps only the first
    #: :data:`MAX_KEPT_EVENTS` (the trace has them all), so a long run's memory stays flat.
    event_counts: dict[str, int] = field(default_factory=dict)
    first_event_s: dict[str, float] = field(default_factory=dict)
    trace: str | None = None
    trace_sha256: str | None = None

    @property
    def control_share(self) -> dict[str, float]:
        """Fraction of control iterations each behaviour won (``none``: nobody proposed)."""
        n = max(self.iterations, 1)
        return {name: count / n for name, count in self.wins.items()}

    def count(self, kind: str) -> int:
        """How many events of ``kind`` the run had (all of them, not only those kept)."""
        return self.event_counts.get(kind, 0)

    def first(self, kind: str) -> float | None:
        """When the first event of ``kind`` happened, or None."""
        return self.first_event_s.get(kind)

    def to_json(self) -> dict[str, Any]:
        """The result as one JSON object.

        ``metrics`` holds the mission's figures; each is also a top-level key (unless the name
        is one of the keys below), so scripts written before ``metrics`` existed, which read
        the figures at the top level, keep working (docs/configuration.md, missions).
        """
        out: dict[str, Any] = {
            "seed": self.seed,
            "sim_time_s": round(self.sim_time_s, 6),
            "wall_time_s": round(self.wall_time_s, 6),
            "iterations": self.iterations,
            "metrics": dict(self.metrics),
            "control_share": {k: round(v, 6) for k, v in self.control_share.items()},
            "failures": self.failures,
            "stopped_by": self.stopped_by,
            "trace": self.trace,
            "trace_sha256": self.trace_sha256,
        }
        for source in (self.metrics, self.backend):
            out.update({k: v for k, v in source.items() if k not in out})
        return out
