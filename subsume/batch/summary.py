"""Batch results: the per-episode result files (CSV, Parquet) and per-combination statistics.

>>> lo, hi = wilson_interval(8, 10)
>>> round(lo, 4), round(hi, 4)
(0.4902, 0.9433)
"""

from __future__ import annotations

import csv
import importlib
import json
import math
import os
import statistics
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

from subsume.batch.episodes import EpisodeResult
from subsume.batch.overrides import format_value
from subsume.errors import UsageError

__all__ = [
    "Combination",
    "CombinationSummary",
    "ResultWriter",
    "columns",
    "format_table",
    "read_results",
    "result_row",
    "row_result",
    "summarize",
    "wilson_interval",
]

#: The two-sided 95% normal quantile.
Z95 = 1.959963984540054
SHARE_PREFIX = "share_"
FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95% by default).

    Unlike the normal approximation it stays inside [0, 1] and is sensible at 0 or n
    successes out of a few trials. ``n == 0`` gives the uninformative ``(0, 1)``.
    """
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be within [0, {n}], got {successes}")
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    # Exact at the ends (rounding could leave 1e-17 outside).
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


@dataclass(frozen=True)
class Combination:
    """One combination of sweep values and arena: a group of episodes, one per seed."""

    id: int
    #: Every override applied (``--set`` and ``--sweep``) as ``{field.path: value}``.
    overrides: dict[str, Any]
    #: Only the swept ones: what tells this combination from the others.
    swept: dict[str, Any]
    arena: str

    def label(self, with_arena: bool = False) -> str:
        parts = [f"{k}={format_value(v)}" for k, v in self.swept.items()]
        if with_arena:
            parts.append(f"arena={self.arena}")
        return " ".join(parts) or "(as configured)"


@dataclass
class CombinationSummary:
    """Statistics of one combination's episodes (failed episodes are left out of the rates)."""

    combination: Combination
    episodes: int = 0
    errors: int = 0
    successes: int = 0
    success_rate: float | None = None
    success_ci95: tuple[float, float] | None = None
    median_first_bulb_s: float | None = None
    bucket_contact_episodes: int = 0
    bucket_contact_rate: float | None = None
    bucket_contact_ci95: tuple[float, float] | None = None
    mean_bulbs: float | None = None
    mean_stuck_events: float | None = None
    mean_control_share: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        c = self.combination
        return {
            "combination": c.id,
            "overrides": c.overrides,
            "swept": c.swept,
            "arena": c.arena,
            "episodes": self.episodes,
            "errors": self.errors,
            "successes": self.successes,
            "success_rate": _round(self.success_rate),
            "success_ci95": _round_pair(self.success_ci95),
            "median_first_bulb_s": _round(self.median_first_bulb_s),
            "bucket_contact_episodes": self.bucket_contact_episodes,
            "bucket_contact_rate": _round(self.bucket_contact_rate),
            "bucket_contact_ci95": _round_pair(self.bucket_contact_ci95),
            "mean_bulbs": _round(self.mean_bulbs),
            "mean_stuck_events": _round(self.mean_stuck_events),
            "mean_control_share": {k: round(v, 6) for k, v in self.mean_control_share.items()},
        }


def _round(x: float | None) -> float | None:
    return None if x is None else round(x, 6)


def _round_pair(pair: tuple[float, float] | None) -> list[float] | None:
    return None if pair is None else [round(pair[0], 6), round(pair[1], 6)]


def summarize(
    results: Iterable[EpisodeResult], combinations: Sequence[Combination]
) -> list[CombinationSummary]:
    """One summary per combination, in combination order (those with no results too)."""
    by_id: dict[int, list[EpisodeResult]] = {c.id: [] for c in combinations}
    for r in results:
        by_id.setdefault(r.combination, []).append(r)
    out = []
    for c in combinations:
        rs = by_id[c.id]
        ok = [r for r in rs if r.error is None]
        s = CombinationSummary(c, episodes=len(rs), errors=len(rs) - len(ok))
        if ok:
            n = len(ok)
            s.successes = sum(1 for r in ok if r.bulbs_reached >= 1)
            s.success_rate = s.successes / n
            s.success_ci95 = wilson_interval(s.successes, n)
            firsts = [r.first_bulb_s for r in ok if r.first_bulb_s is not None]
            s.median_first_bulb_s = statistics.median(firsts) if firsts else None
            s.bucket_contact_episodes = sum(1 for r in ok if r.bucket_contacts >= 1)
            s.bucket_contact_rate = s.bucket_contact_episodes / n
            s.bucket_contact_ci95 = wilson_interval(s.bucket_contact_episodes, n)
            s.mean_bulbs = statistics.fmean(r.bulbs_reached for r in ok)
            s.mean_stuck_events = statistics.fmean(r.stuck_events for r in ok)
            names = sorted({k for r in ok for k in r.control_share})
            s.mean_control_share = {
                k: statistics.fmean(r.control_share.get(k, 0.0) for r in ok) for k in names
            }
        out.append(s)
    return out


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def format_table(summaries: Sequence[CombinationSummary]) -> str:
    """The summaries as an aligned text table, one combination a line."""
    arenas = {s.combination.arena for s in summaries}
    with_arena = len(arenas) > 1
    header = [
        "#",
        "combination",
        "episodes",
        "success",
        "95% CI",
        "1st bulb (median)",
        "bulbs (mean)",
        "bucket contact",
    ]
    if any(s.errors for s in summaries):
        header.append("errors")
    rows = [header]
    for s in summaries:
        ci = (
            "-"
            if s.success_ci95 is None
            else f"{_pct(s.success_ci95[0])}-{_pct(s.success_ci95[1])}"
        )
        first = "-" if s.median_first_bulb_s is None else f"{s.median_first_bulb_s:.1f} s"
        row = [
            str(s.combination.id),
            s.combination.label(with_arena),
            str(s.episodes),
            _pct(s.success_rate),
            ci,
            first,
            "-" if s.mean_bulbs is None else f"{s.mean_bulbs:.2f}",
            _pct(s.bucket_contact_rate),
        ]
        if len(header) > len(row):
            row.append(str(s.errors))
        rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    left = {1}
    lines = []
    for r in rows:
        cells = [
            c.ljust(w) if i in left else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines)


# --- result files -------------------------------------------------------------------------

_FIXED_HEAD = [
    "combination",
    "overrides",
    "seed",
    "arena",
    "bulbs_reached",
    "bucket_contacts",
    "stuck_events",
    "first_bulb_s",
    "sim_time_s",
]
_FIXED_TAIL = ["behaviour_failures", "wall_time_s", "error"]
_INT = {"combination", "seed", "bulbs_reached", "bucket_contacts", "stuck_events"}
_FLOAT = {"first_bulb_s", "sim_time_s", "wall_time_s"}


def columns(behaviours: Sequence[str]) -> list[str]:
    """The result columns for a batch whose stacks have these behaviour names."""
    names = [*dict.fromkeys([*behaviours, "none"])]
    return [*_FIXED_HEAD, *(SHARE_PREFIX + n for n in names), *_FIXED_TAIL]


def result_row(r: EpisodeResult, cols: Sequence[str]) -> dict[str, Any]:
    """A result as one row: ``overrides`` and ``behaviour_failures`` as JSON text."""
    row: dict[str, Any] = {
        "combination": r.combination,
        "overrides": json.dumps(r.overrides, sort_keys=False, default=str),
        "seed": r.seed,
        "arena": r.arena,
        "bulbs_reached": r.bulbs_reached,
        "bucket_contacts": r.bucket_contacts,
        "stuck_events": r.stuck_events,
        "first_bulb_s": r.first_bulb_s,
        "sim_time_s": r.sim_time_s,
        "behaviour_failures": json.dumps(r.behaviour_failures) if r.behaviour_failures else "",
        "wall_time_s": round(r.wall_time_s, 6),
        "error": r.error,
    }
    for c in cols:
        if c.startswith(SHARE_PREFIX):
            row[c] = r.control_share.get(c.removeprefix(SHARE_PREFIX))
    return row


def row_result(row: dict[str, Any]) -> EpisodeResult:
    """The inverse of :func:`result_row` (for rows read back from a file)."""
    shares = {
        k.removeprefix(SHARE_PREFIX): float(v)
        for k, v in row.items()
        if k.startswith(SHARE_PREFIX) and v is not None
    }
    failures = row.get("behaviour_failures") or ""
    return EpisodeResult(
        combination=int(row["combination"]),
        seed=int(row["seed"]),
        arena=str(row["arena"]),
        overrides=json.loads(row["overrides"] or "{}"),
        bulbs_reached=int(row["bulbs_reached"]),
        bucket_contacts=int(row["bucket_contacts"]),
        stuck_events=int(row["stuck_events"]),
        first_bulb_s=None if row["first_bulb_s"] is None else float(row["first_bulb_s"]),
        sim_time_s=float(row["sim_time_s"]),
        control_share=shares,
        behaviour_failures=json.loads(failures) if failures else {},
        wall_time_s=float(row["wall_time_s"]),
        error=row["error"],
    )


def output_format(path: Path) -> str:
    """``csv`` or ``parquet``, from the file's extension."""
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        known = ", ".join(FORMATS)
        raise UsageError(f"--out {path}: unknown output format (use one of {known})")
    return fmt


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    return repr(v) if isinstance(v, float) else str(v)


def _from_csv(col: str, text: str) -> Any:
    if text == "" and col not in ("overrides", "arena", "behaviour_failures"):
        return None
    if col in _INT:
        return int(text)
    if col in _FLOAT or col.startswith(SHARE_PREFIX):
        return float(text)
    return text


def _pyarrow() -> tuple[Any, Any]:
    """``pyarrow`` and ``pyarrow.parquet``, imported on first use (the ``cluster`` extra)."""
    return importlib.import_module("pyarrow"), importlib.import_module("pyarrow.parquet")


def _arrow_schema(cols: Sequence[str]) -> Any:
    pa, _ = _pyarrow()

    def kind(c: str) -> Any:
        if c in _INT:
            return pa.int64()
        if c in _FLOAT or c.startswith(SHARE_PREFIX):
            return pa.float64()
        return pa.string()

    return pa.schema([pa.field(c, kind(c)) for c in cols])


def write_results(path: Path, results: Sequence[EpisodeResult], cols: Sequence[str]) -> None:
    """Write ``results`` to ``path`` (CSV or Parquet by extension), atomically."""
    fmt = output_format(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        if fmt == "csv":
            with os.fdopen(fd, "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(cols)
                for r in results:
                    row = result_row(r, cols)
                    w.writerow([_csv_value(row[c]) for c in cols])
        else:
            os.close(fd)
            pa, pq = _pyarrow()
            rows = [result_row(r, cols) for r in results]
            table = pa.Table.from_pylist(rows, schema=_arrow_schema(cols))
            pq.write_table(table, tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def read_results(path: str | Path) -> list[EpisodeResult]:
    """Read a result file written by ``subsume batch`` (CSV or Parquet)."""
    p = Path(path)
    if output_format(p) == "csv":
        with p.open(newline="", encoding="utf-8") as f:
            return [
                row_result({k: _from_csv(k, v) for k, v in row.items()})
                for row in csv.DictReader(f)
            ]
    _, pq = _pyarrow()
    return [row_result(row) for row in pq.read_table(p).to_pylist()]


class ResultWriter:
    """Writes results as they complete, then the whole file sorted when the batch ends.

    CSV rows are appended and flushed one by one, so that even a batch killed outright
    leaves every finished episode in the file. A Parquet file is only readable once
    closed: it is written whole by :meth:`finish` (also when the batch is interrupted).
    """

    def __init__(self, path: Path, cols: Sequence[str]) -> None:
        self.path = path
        self.cols = list(cols)
        self.format = output_format(path)
        self._file: TextIO | None = None
        self._csv: Any = None

    def __enter__(self) -> ResultWriter:
        if self.format == "csv":
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.path.open("w", newline="", encoding="utf-8")
            self._csv = csv.writer(self._file)
            self._csv.writerow(self.cols)
            self._file.flush()
        else:
            _pyarrow()  # fail before any episode runs
        return self

    def write(self, result: EpisodeResult) -> None:
        if self._file is not None:
            row = result_row(result, self.cols)
            self._csv.writerow([_csv_value(row[c]) for c in self.cols])
            self._file.flush()

    def finish(self, results: Sequence[EpisodeResult]) -> None:
        """Replace the file with ``results`` in (combination, seed) order."""
        self._close()
        write_results(self.path, sorted(results, key=lambda r: r.key), self.cols)

    def _close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._close()
