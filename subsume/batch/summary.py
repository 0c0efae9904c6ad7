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
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, TextIO

from subsume.batch.episodes import EpisodeResult
from subsume.errors import UsageError
from subsume.schema.overrides import format_value

if TYPE_CHECKING:
    from subsume.missions.base import Mission

__all__ = [
    "Combination",
    "CombinationSummary",
    "MetricStats",
    "ResultWriter",
    "Scoring",
    "columns",
    "format_cell",
    "format_table",
    "metric_kinds",
    "metric_stats",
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
class Scoring:
    """What a combination's mission scores: its metrics' kinds, which one is success, aliases.

    Taken from the mission class (:class:`subsume.missions.base.Mission`), so the batch knows
    the metrics before the first episode runs (the result file's columns).
    """

    #: Every metric the mission declares, name -> kind, in the mission's order.
    metrics: dict[str, str] = field(default_factory=dict)
    #: The bool metric that counts as success (None: the mission has none).
    success: str | None = None
    #: Extra JSON keys, each one statistic of one metric: ``{key: (metric, statistic)}``.
    aliases: dict[str, tuple[str, str]] = field(default_factory=dict)

    @classmethod
    def of(cls, mission: Mission) -> Scoring:
        return cls(
            metrics={name: m.kind for name, m in mission.METRICS.items()},
            success=mission.SUCCESS,
            aliases=dict(mission.SUMMARY_ALIASES),
        )


@dataclass(frozen=True)
class Combination:
    """One combination of sweep values and arena: a group of episodes, one per seed."""

    id: int
    #: Every override applied (``--set`` and ``--sweep``) as ``{field.path: value}``.
    overrides: dict[str, Any]
    #: Only the swept ones: what tells this combination from the others.
    swept: dict[str, Any]
    arena: str
    #: What the arena's mission scores (empty: take the kinds from the results).
    scoring: Scoring = field(default_factory=Scoring)

    def label(self, with_arena: bool = False) -> str:
        parts = [f"{k}={format_value(v)}" for k, v in self.swept.items()]
        if with_arena:
            parts.append(f"arena={self.arena}")
        return " ".join(parts) or "(as configured)"


@dataclass(frozen=True)
class MetricStats:
    """One metric over a combination's episodes that did not fail.

    ``n`` episodes had a value and ``none`` had None (a ``first_bulb_s`` where no bulb was
    reached); the statistics are over the ``n``. A ``bool`` metric has ``true`` (how many
    were true), ``rate`` and its 95% Wilson interval ``ci95``; any other kind has ``mean``
    and the quantiles ``p10``, ``p50`` (the median), ``p90``. Each is None without values.

    >>> metric_stats("count", [1, 2, None, 3]).to_json()
    {'kind': 'count', 'n': 3, 'none': 1, 'mean': 2.0, 'p10': 1.2, 'p50': 2.0, 'p90': 2.8}
    """

    kind: str
    n: int = 0
    none: int = 0
    true: int | None = None
    rate: float | None = None
    ci95: tuple[float, float] | None = None
    mean: float | None = None
    p10: float | None = None
    p50: float | None = None
    p90: float | None = None

    def statistic(self, name: str) -> Any:
        """One statistic by name, as :meth:`to_json` writes it."""
        return self.to_json().get(name)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "n": self.n, "none": self.none}
        if self.kind == "bool":
            out.update(true=self.true, rate=_round(self.rate), ci95=_round_pair(self.ci95))
        else:
            out.update(
                mean=_round(self.mean), p10=_round(self.p10), p50=_round(self.p50),
                p90=_round(self.p90),
            )  # fmt: skip
        return out


def metric_stats(kind: str, values: Iterable[Any]) -> MetricStats:
    """The statistics of one metric's values (None values are counted, not used)."""
    given = list(values)
    present = [v for v in given if v is not None]
    n, none = len(present), len(given) - len(present)
    if kind == "bool":
        true = sum(1 for v in present if v)
        if not n:
            return MetricStats(kind, n, none, true=0)
        return MetricStats(kind, n, none, true=true, rate=true / n, ci95=wilson_interval(true, n))
    if not n:
        return MetricStats(kind, n, none)
    xs = [float(v) for v in present]
    # "inclusive": linear between the order statistics (numpy's default); p50 is the median.
    q = statistics.quantiles(xs, n=10, method="inclusive") if n > 1 else [xs[0]] * 9
    return MetricStats(kind, n, none, mean=statistics.fmean(xs), p10=q[0], p50=q[4], p90=q[8])


@dataclass
class CombinationSummary:
    """Statistics of one combination's episodes (failed episodes are left out of them)."""

    combination: Combination
    episodes: int = 0
    errors: int = 0
    #: Every metric of the mission (and any other the results carry), in order.
    metrics: dict[str, MetricStats] = field(default_factory=dict)
    mean_control_share: dict[str, float] = field(default_factory=dict)

    @property
    def success(self) -> MetricStats | None:
        """The statistics of the mission's success metric, if it declares one."""
        name = self.combination.scoring.success
        return None if name is None else self.metrics.get(name)

    def to_json(self) -> dict[str, Any]:
        c = self.combination
        success = self.success
        out: dict[str, Any] = {
            "combination": c.id,
            "overrides": c.overrides,
            "swept": c.swept,
            "arena": c.arena,
            "episodes": self.episodes,
            "errors": self.errors,
            "success_metric": c.scoring.success,
            "successes": None if success is None else success.true,
            "success_rate": None if success is None else _round(success.rate),
            "success_ci95": None if success is None else _round_pair(success.ci95),
            "metrics": {name: m.to_json() for name, m in self.metrics.items()},
        }
        for key, (metric, stat) in c.scoring.aliases.items():
            if key not in out:
                m = self.metrics.get(metric)
                out[key] = None if m is None else m.statistic(stat)
        out["mean_control_share"] = {k: round(v, 6) for k, v in self.mean_control_share.items()}
        return out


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
        kinds = dict(c.scoring.metrics)
        for r in ok:
            for name, kind in r.metric_kinds.items():
                kinds.setdefault(name, kind)
        s = CombinationSummary(c, episodes=len(rs), errors=len(rs) - len(ok))
        s.metrics = {
            name: metric_stats(kind, (r.metrics.get(name) for r in ok))
            for name, kind in kinds.items()
        }
        if ok:
            names = sorted({k for r in ok for k in r.control_share})
            s.mean_control_share = {
                k: statistics.fmean(r.control_share.get(k, 0.0) for r in ok) for k in names
            }
        out.append(s)
    return out


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def format_cell(m: MetricStats | None) -> str:
    """One metric of one combination as the table shows it.

    ``bool``: the rate and its 95% interval, ``65% (43-82%)``; other kinds: the mean
    (``3.20``, ``14.1 s``, ``41%`` for a fraction), with ``n=K`` when only K episodes had a
    value. The quantiles are in the ``--json`` summary (the table stays narrow enough to read).

    >>> format_cell(metric_stats("seconds", [10.0, 20.0, None]))
    '15.0 s n=2'
    """
    if m is None or not m.n:
        return "-"
    if m.kind == "bool":
        assert m.ci95 is not None
        cell = f"{_pct(m.rate)} ({_pct(m.ci95[0]).rstrip('%')}-{_pct(m.ci95[1])})"
    else:
        assert m.mean is not None
        if m.kind == "fraction":
            cell = _pct(m.mean)
        elif m.kind == "seconds":
            cell = f"{m.mean:.1f} s"
        else:
            cell = f"{m.mean:.2f}"
    return f"{cell} n={m.n}" if m.none else cell


def format_table(summaries: Sequence[CombinationSummary]) -> str:
    """The summaries as an aligned text table: one combination a line, one metric a column."""
    arenas = {s.combination.arena for s in summaries}
    with_arena = len(arenas) > 1
    metrics = [*dict.fromkeys(name for s in summaries for name in s.metrics)]
    header = ["#", "combination", "episodes", *metrics]
    if any(s.errors for s in summaries):
        header.append("errors")
    rows = [header]
    for s in summaries:
        row = [
            str(s.combination.id),
            s.combination.label(with_arena),
            str(s.episodes),
            *(format_cell(s.metrics.get(name)) for name in metrics),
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

_FIXED_HEAD = ["combination", "overrides", "seed", "arena"]
_FIXED_TAIL = ["sim_time_s"]
_FIXED_END = ["metric_kinds", "behaviour_failures", "wall_time_s", "error"]
#: Column names a metric may not take (nor may it start with SHARE_PREFIX).
RESERVED_COLUMNS = frozenset([*_FIXED_HEAD, *_FIXED_TAIL, *_FIXED_END])
_INT = {"combination", "seed"}
_FLOAT = {"sim_time_s", "wall_time_s"}
_TEXT = {"overrides", "arena", "metric_kinds", "behaviour_failures"}


def reserved_metric_name(name: str) -> bool:
    """Whether a metric of this name would clash with a result file's own columns."""
    return name in RESERVED_COLUMNS or name.startswith(SHARE_PREFIX)


def columns(behaviours: Sequence[str], metrics: Iterable[str] = ()) -> list[str]:
    """The result columns for a batch whose stacks have these behaviour names and whose
    missions report these metrics (one plain-named column each)."""
    names = [*dict.fromkeys([*behaviours, "none"])]
    clash = [m for m in metrics if reserved_metric_name(m)]
    if clash:
        raise ValueError(f"metric names clash with result columns: {', '.join(clash)}")
    return [
        *_FIXED_HEAD,
        *dict.fromkeys(metrics),
        *_FIXED_TAIL,
        *(SHARE_PREFIX + n for n in names),
        *_FIXED_END,
    ]


def result_row(r: EpisodeResult, cols: Sequence[str]) -> dict[str, Any]:
    """A result as one row: ``overrides``, ``metric_kinds`` and ``behaviour_failures`` as
    JSON text, each metric in its own column (empty where this episode's mission has none)."""
    row: dict[str, Any] = {c: None for c in cols}
    row.update(
        combination=r.combination,
        overrides=json.dumps(r.overrides, sort_keys=False, default=str),
        seed=r.seed,
        arena=r.arena,
        sim_time_s=r.sim_time_s,
        metric_kinds=json.dumps(r.metric_kinds) if r.metric_kinds else "",
        behaviour_failures=json.dumps(r.behaviour_failures) if r.behaviour_failures else "",
        wall_time_s=round(r.wall_time_s, 6),
        error=r.error,
    )
    for c in cols:
        if c.startswith(SHARE_PREFIX):
            row[c] = r.control_share.get(c.removeprefix(SHARE_PREFIX))
    for name, value in r.metrics.items():
        if name in row:
            row[name] = value
    return row


def _metric_value(kind: str, value: Any) -> Any:
    """A metric as read back: typed already (Parquet) or the text of a CSV cell."""
    if value is None or not isinstance(value, str):
        return value
    if kind == "bool":
        return value == "True"
    if kind == "count":
        return int(value)
    return float(value)


def row_result(row: dict[str, Any]) -> EpisodeResult:
    """The inverse of :func:`result_row` (for rows read back from a file)."""
    shares = {
        k.removeprefix(SHARE_PREFIX): float(v)
        for k, v in row.items()
        if k.startswith(SHARE_PREFIX) and v is not None
    }
    failures = row.get("behaviour_failures") or ""
    if "metric_kinds" in row:
        kinds: dict[str, str] = json.loads(row["metric_kinds"] or "{}")
    else:
        kinds = _guessed_kinds(row)
    return EpisodeResult(
        combination=int(row["combination"]),
        seed=int(row["seed"]),
        arena=str(row["arena"]),
        overrides=json.loads(row["overrides"] or "{}"),
        metrics={name: _metric_value(kind, row.get(name)) for name, kind in kinds.items()},
        metric_kinds=kinds,
        sim_time_s=float(row["sim_time_s"]),
        control_share=shares,
        behaviour_failures=json.loads(failures) if failures else {},
        wall_time_s=float(row["wall_time_s"]),
        error=row["error"],
    )


def _guessed_kinds(row: Mapping[str, Any]) -> dict[str, str]:
    """The metrics of a row from a file written before ``metric_kinds`` was a column: every
    other column, its kind guessed from its value (a float is a ``number``; an empty cell
    says nothing, and the summary counts the episode as having none)."""
    kinds: dict[str, str] = {}
    for name, value in row.items():
        if name in RESERVED_COLUMNS or name.startswith(SHARE_PREFIX) or value in (None, ""):
            continue
        if isinstance(value, bool) or value in ("True", "False"):
            kinds[name] = "bool"
        elif isinstance(value, int) or (isinstance(value, str) and value.lstrip("-").isdigit()):
            kinds[name] = "count"
        else:
            kinds[name] = "number"
    return kinds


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
    if text == "" and col not in _TEXT:
        return None
    if col in _INT:
        return int(text)
    if col in _FLOAT or col.startswith(SHARE_PREFIX):
        return float(text)
    return text


def _pyarrow() -> tuple[Any, Any]:
    """``pyarrow`` and ``pyarrow.parquet``, imported on first use (the ``cluster`` extra)."""
    return importlib.import_module("pyarrow"), importlib.import_module("pyarrow.parquet")


def _arrow_schema(cols: Sequence[str], metrics: Mapping[str, str]) -> Any:
    pa, _ = _pyarrow()
    by_kind = {"bool": pa.bool_(), "count": pa.int64()}

    def kind(c: str) -> Any:
        if c in _INT:
            return pa.int64()
        if c in _FLOAT or c.startswith(SHARE_PREFIX):
            return pa.float64()
        if c in metrics:
            return by_kind.get(metrics[c], pa.float64())
        return pa.string()

    return pa.schema([pa.field(c, kind(c)) for c in cols])


def metric_kinds(results: Iterable[EpisodeResult]) -> dict[str, str]:
    """Every metric the results carry, name -> kind, in first-seen order."""
    kinds: dict[str, str] = {}
    for r in results:
        for name, kind in r.metric_kinds.items():
            kinds.setdefault(name, kind)
    return kinds


def write_results(
    path: Path,
    results: Sequence[EpisodeResult],
    cols: Sequence[str],
    metrics: Mapping[str, str] | None = None,
) -> None:
    """Write ``results`` to ``path`` (CSV or Parquet by extension), atomically.

    ``metrics`` (name -> kind) types a Parquet file's metric columns; by default the kinds
    the results carry.
    """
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
            kinds = metric_kinds(results) if metrics is None else metrics
            rows = [result_row(r, cols) for r in results]
            table = pa.Table.from_pylist(rows, schema=_arrow_schema(cols, kinds))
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

    def __init__(
        self, path: Path, cols: Sequence[str], metrics: Mapping[str, str] | None = None
    ) -> None:
        self.path = path
        self.cols = list(cols)
        self.metrics = None if metrics is None else dict(metrics)
        self.format = output_format(path)
        self._file: TextIO | None = None
        self._csv: Any = None
        self._growing = path

    def __enter__(self) -> ResultWriter:
        if self.format == "csv":
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # A new file grows in place; one that replaces earlier results grows beside them
            # until the batch ends (a batch killed outright leaves both: docs/outputs.md).
            if os.path.lexists(self.path):
                self._growing = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
            self._file = self._growing.open("w", newline="", encoding="utf-8")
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
        write_results(self.path, sorted(results, key=lambda r: r.key), self.cols, self.metrics)
        if self._growing != self.path:
            self._growing.unlink(missing_ok=True)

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
