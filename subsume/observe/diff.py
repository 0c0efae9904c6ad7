"""``subsume diff``: where and how two runs part ways.

Two traces are compared iteration by iteration (iteration ``i`` of one against iteration
``i`` of the other): the first instant at which the winners or the motor powers differ,
with every layer's proposal there in both runs; then the change in control share per
behaviour, in every number of the ``end`` records (whatever keys they carry) and in the
event counts. Deterministic virtual time makes this exact: the same robot, arena and seed
give the same trace, so the first difference is the first effect of what was changed.

>>> d = diff_traces(load_trace("/tmp/a.jsonl"), load_trace("/tmp/b.jsonl"))  # doctest: +SKIP
>>> d.identical, d.divergence.t_s if d.divergence else None  # doctest: +SKIP
(False, 12.35)

Only numpy is needed to compare; :func:`plot_diff` imports matplotlib when it draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from subsume.errors import TraceError
from subsume.observe.trace_data import NONE, Command, TraceData, behaviour_colours
from subsume.outputs import PICTURES, FileOutput
from subsume.text import plural

__all__ = [
    "DiffPicture",
    "Divergence",
    "LayerAt",
    "RunAt",
    "TraceDiff",
    "diff_traces",
    "format_diff",
    "plot_diff",
]

#: ``end`` record keys that are not results of the run: who ran it, or shown elsewhere.
_NOT_METRICS = frozenset({"type", "control_share", "seed"})
#: Powers closer than this are equal (traces round them to 5 decimals).
_POWER_TOLERANCE = 1e-9


def _show(command: Command | None) -> str | None:
    if command is None or isinstance(command, str):
        return command
    return f"[{command[0]:g}, {command[1]:g}]"


@dataclass(frozen=True)
class RunAt:
    """One run at the iteration of the divergence (None fields: that run had ended)."""

    t_s: float | None
    winner: str | None
    move: str | None
    motor: tuple[float, float] | None
    gated: bool | None

    def to_json(self) -> dict[str, Any]:
        return {
            "t_s": self.t_s,
            "winner": self.winner,
            "move": self.move,
            "motor": None if self.motor is None else list(self.motor),
            "gated": self.gated,
        }


@dataclass(frozen=True)
class LayerAt:
    """What one behaviour proposed at the divergence in each run (None: silent, or absent)."""

    name: str
    a: str | None
    b: str | None

    @property
    def changed(self) -> bool:
        return self.a != self.b


@dataclass(frozen=True)
class Divergence:
    """The first iteration at which the two runs' winners or motor powers differ."""

    #: Index of the iteration (0-based) and its number ``k`` in the traces.
    index: int
    k: int
    #: Its time in run A (in run B when A had already ended).
    t_s: float
    #: ``winner``, ``motor``, ``length`` (one run ended before the other), as many as apply.
    what: tuple[str, ...]
    a: RunAt
    b: RunAt
    #: Every layer, A's stack order first, then any only B has.
    layers: tuple[LayerAt, ...]

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "k": self.k,
            "t_s": self.t_s,
            "what": list(self.what),
            "a": self.a.to_json(),
            "b": self.b.to_json(),
            "proposals": {layer.name: {"a": layer.a, "b": layer.b} for layer in self.layers},
        }


@dataclass(frozen=True)
class Change:
    """A number in run A and in run B (None: the run has no such number)."""

    name: str
    a: float | None
    b: float | None

    @property
    def delta(self) -> float | None:
        return None if self.a is None or self.b is None else self.b - self.a

    def to_json(self) -> dict[str, Any]:
        # Rounded: 12.5 - 11.82 is 0.6799999999999997 in binary floating point.
        delta = None if self.delta is None else round(self.delta, 9)
        return {"a": self.a, "b": self.b, "delta": delta}


@dataclass
class TraceDiff:
    """The comparison of two traces (see :func:`diff_traces`)."""

    a: Path
    b: Path
    iterations: tuple[int, int]
    #: Where winners or powers first differ; None when they never do.
    divergence: Divergence | None
    #: The first iteration whose record differs in any field (poses, sensors too); None if
    #: every iteration record and every event is the same.
    first_record_difference: int | None
    #: Per behaviour (and ``none``), only those that changed.
    control_share: list[Change] = field(default_factory=list)
    #: Every number of the ``end`` records that changed (nested keys dotted).
    metrics: list[Change] = field(default_factory=list)
    #: Event counts by kind, only those that changed.
    events: list[Change] = field(default_factory=list)
    #: Header facts that differ (seed, robot, arena, backend): what the runs were.
    setup: list[tuple[str, Any, Any]] = field(default_factory=list)
    #: ``(from_s, to_s)`` when only that stretch of the runs was compared (the traces were
    #: loaded with a ``window``); iterations before it are not counted.
    window: tuple[float, float] | None = None
    #: Iterations before the window, to number the compared ones as the traces do.
    skipped: int = 0

    @property
    def identical(self) -> bool:
        """Same iterations, events and results: nothing to tell the runs apart by."""
        return (
            self.divergence is None
            and self.first_record_difference is None
            and not (self.control_share or self.metrics or self.events)
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "a": str(self.a),
            "b": str(self.b),
            "identical": self.identical,
            "iterations": list(self.iterations),
            "divergence": None if self.divergence is None else self.divergence.to_json(),
            "first_record_difference": self.first_record_difference,
            "control_share": {c.name: c.to_json() for c in self.control_share},
            "metrics": {c.name: c.to_json() for c in self.metrics},
            "events": {c.name: c.to_json() for c in self.events},
            "setup": {name: {"a": va, "b": vb} for name, va, vb in self.setup},
            "window": None
            if self.window is None
            # An open end is null: JSON has no infinity.
            else [self.window[0], None if math.isinf(self.window[1]) else self.window[1]],
        }


def _run_at(data: TraceData, i: int) -> RunAt:
    if i >= data.n:
        return RunAt(None, None, None, None, None)
    left, right = (float(v) for v in data.motor[i])
    return RunAt(
        float(data.t[i]), data.winners[i], data.moves[i], (left, right), bool(data.gated[i])
    )


def _first_divergence(a: TraceData, b: TraceData) -> Divergence | None:
    n = min(a.n, b.n)
    winners_differ = np.fromiter(
        (wa != wb for wa, wb in zip(a.winners[:n], b.winners[:n], strict=True)),
        dtype=np.bool_,
        count=n,
    )
    motor_differs = np.abs(a.motor[:n] - b.motor[:n]).max(axis=1, initial=0.0) > _POWER_TOLERANCE
    differs = np.flatnonzero(winners_differ | motor_differs)
    if differs.size:
        i = int(differs[0])
        what = tuple(
            name
            for name, flag in (("winner", winners_differ[i]), ("motor", motor_differs[i]))
            if flag
        )
    elif a.n != b.n:
        i, what = n, ("length",)
    else:
        return None
    longer = a if i < a.n else b
    names = list(a.names) + [name for name in b.names if name not in a.names]
    layers = tuple(
        LayerAt(
            name,
            _show(a.proposals[name][i]) if name in a.proposals and i < a.n else None,
            _show(b.proposals[name][i]) if name in b.proposals and i < b.n else None,
        )
        for name in names
    )
    return Divergence(
        index=i,
        k=int(longer.k[i]),
        t_s=float(longer.t[i]),
        what=what,
        a=_run_at(a, i),
        b=_run_at(b, i),
        layers=layers,
    )


def _first_record_difference(a: TraceData, b: TraceData) -> int | None:
    n = min(a.n, b.n)
    # In step through both files: the records are read from them (TraceData.records).
    for i, (ra, rb) in enumerate(zip(a.records, b.records, strict=False)):
        if ra != rb:
            return i
    if a.n != b.n:
        return n
    if [(e.t, e.kind, e.data) for e in a.events] != [(e.t, e.kind, e.data) for e in b.events]:
        # Same iterations, different events: point at the first event that differs.
        for ea, eb in zip(a.events, b.events, strict=False):
            if (ea.t, ea.kind, ea.data) != (eb.t, eb.kind, eb.data):
                return min(ea.index, eb.index, n - 1) if n else 0
        shorter = min(len(a.events), len(b.events))
        longer_events = a.events if len(a.events) > shorter else b.events
        return min(longer_events[shorter].index, n - 1) if n else 0
    return None


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def _numbers(record: dict[str, Any] | None, prefix: str = "") -> dict[str, float]:
    """Every number in ``record``, nested mappings flattened with dotted keys.

    The ``end`` record repeats each of ``metrics`` at the top level (for scripts written
    before missions): the copy is left out, the dotted name kept.
    """
    out: dict[str, float] = {}
    record = record or {}
    nested = record.get("metrics") if not prefix else None
    repeated = set(nested) if isinstance(nested, dict) else set()
    for key, value in record.items():
        if not prefix and (key in _NOT_METRICS or key in repeated):
            continue
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_numbers(value, f"{name}."))
        else:
            number = _number(value)
            if number is not None:
                out[name] = number
    return out


def _changes(a: dict[str, float], b: dict[str, float], order: list[str]) -> list[Change]:
    names = [*order, *sorted(k for k in (a.keys() | b.keys()) if k not in order)]
    return [
        Change(name, a.get(name), b.get(name))
        for name in dict.fromkeys(names)
        if (name in a or name in b) and a.get(name) != b.get(name)
    ]


def _setup(a: TraceData, b: TraceData) -> list[tuple[str, Any, Any]]:
    def facts(d: TraceData) -> dict[str, Any]:
        return {
            "robot": d.header.get("robot"),
            "seed": d.header.get("seed"),
            "backend": d.backend_type,
            "arena": None if d.arena is None else d.arena.name,
            "control_period_s": d.period_s,
        }

    fa, fb = facts(a), facts(b)
    return [(name, fa[name], fb[name]) for name in fa if fa[name] != fb[name]]


def diff_traces(a: TraceData, b: TraceData) -> TraceDiff:
    """Compare run ``a`` with run ``b`` (B's numbers minus A's in every change).

    Traces loaded with a ``window`` (:func:`~subsume.observe.trace_data.load_trace`) are
    compared over that stretch only: its iterations, events and control shares (the
    ``end`` records are the runs' as they ended)."""
    names = [*a.names, *(n for n in b.names if n not in a.names), NONE]
    share_a, share_b = a.control_share(), b.control_share()
    counts_a, counts_b = a.event_counts(), b.event_counts()
    kinds = [*counts_a, *(k for k in counts_b if k not in counts_a)]
    return TraceDiff(
        a=a.path,
        b=b.path,
        iterations=(a.n, b.n),
        divergence=_first_divergence(a, b),
        first_record_difference=_first_record_difference(a, b),
        control_share=_changes(share_a, share_b, names),
        metrics=_changes(_numbers(a.end), _numbers(b.end), []),
        events=_changes(
            # An event kind one run never had happened 0 times there.
            {k: float(counts_a.get(k, 0)) for k in kinds},
            {k: float(counts_b.get(k, 0)) for k in kinds},
            kinds,
        ),
        setup=_setup(a, b),
        window=a.window or b.window,
        skipped=int(a.k[0]) - 1 if a.window is not None and a.n else 0,
    )


# -- text ------------------------------------------------------------------------------------


def _num(value: float | None) -> str:
    if value is None:
        return "-"
    return f"{value:g}" if value == int(value) else f"{value:.4g}"


def _signed(value: float | None, percent: bool = False) -> str:
    if value is None:
        return ""
    if percent:
        return f"{value * 100:+.1f} pp"
    return f"{value:+g}" if value == int(value) else f"{value:+.4g}"


def _motor(run: RunAt) -> str:
    if run.motor is None:
        return "(run ended)"
    gated = " gated" if run.gated else ""
    return f"{run.winner or 'nobody'} {run.move} [{run.motor[0]:.2f}, {run.motor[1]:.2f}]{gated}"


def format_diff(diff: TraceDiff, *, labels: tuple[str, str] = ("A", "B")) -> str:
    """The comparison as text, for the terminal."""
    la, lb = labels
    lines = [f"{la}: {diff.a} ({plural(diff.iterations[0], 'iteration')})"]
    lines.append(f"{lb}: {diff.b} ({plural(diff.iterations[1], 'iteration')})")
    for name, va, vb in diff.setup:
        lines.append(f"note: {name} differs: {va} in {la}, {vb} in {lb}")
    if diff.window is not None:
        w0, w1 = diff.window
        span = f"{w0:.2f} s on" if math.isinf(w1) else f"{w0:.2f}-{w1:.2f} s"
        lines.append(f"compared: {span} only")
    if diff.identical:
        lines.append("identical: the same iterations, events and results")
        return "\n".join(lines)
    d = diff.divergence
    if d is None:
        lines.append("same winners and motor powers at every iteration")
        if diff.first_record_difference is not None:
            lines.append(
                "but the records first differ at iteration"
                f" {diff.first_record_difference + diff.skipped + 1}"
                " (poses, sensors or events)"
            )
    else:
        because = {
            "winner": "the winners differ",
            "motor": "the motor powers differ",
            "length": "one run ended",
        }
        lines.append("")
        lines.append(
            f"first divergence at {d.t_s:.2f} s (iteration {d.k}):"
            f" {', '.join(because[w] for w in d.what)}"
        )
        lines.append(f"  {la}: {_motor(d.a)}")
        lines.append(f"  {lb}: {_motor(d.b)}")
        width = max((len(layer.name) for layer in d.layers), default=0)
        column = max(14, len(la) + 2, *(len(layer.a or "silent") + 2 for layer in d.layers))
        lines.append("  proposals there (* where they differ):")
        lines.append(f"    {'':<{width}}  {la:<{column}}{lb}")
        for layer in d.layers:
            mark = "*" if layer.changed else " "
            lines.append(
                f"  {mark} {layer.name:<{width}}  {layer.a or 'silent':<{column}}"
                f"{layer.b or 'silent'}"
            )
    if diff.control_share:
        lines.append("")
        lines.append(f"control share ({la} -> {lb}):")
        width = max(len(c.name) for c in diff.control_share)
        for c in diff.control_share:
            lines.append(
                f"  {c.name:<{width}}  {(c.a or 0) * 100:5.1f}% -> {(c.b or 0) * 100:5.1f}%"
                f"  {_signed(c.delta, percent=True)}"
            )
    for title, changes in (("metrics", diff.metrics), ("events", diff.events)):
        if not changes:
            continue
        lines.append("")
        lines.append(f"{title} ({la} -> {lb}):")
        width = max(len(c.name) for c in changes)
        for c in changes:
            lines.append(f"  {c.name:<{width}}  {_num(c.a)} -> {_num(c.b)}  {_signed(c.delta)}")
    return "\n".join(lines)


# -- picture ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class DiffPicture:
    """What :func:`plot_diff` drew: where, in which colours, and the strips' boxes."""

    out_path: Path
    #: The colour of each behaviour of both stacks and of ``"none"`` (hex RGB).
    colours: dict[str, str]
    #: The time axis of both strips, seconds.
    time_range: tuple[float, float]
    #: Each strip's box in the image, pixels from the top left: ``(x0, y0, x1, y1)``.
    a_px: tuple[float, float, float, float]
    b_px: tuple[float, float, float, float]

    def pixel(self, strip: str, t: float) -> tuple[int, int]:
        """The pixel in the middle of strip ``"a"`` or ``"b"`` at time ``t``."""
        x0, y0, x1, y1 = self.a_px if strip == "a" else self.b_px
        t0, t1 = self.time_range
        return (round(x0 + (t - t0) / (t1 - t0) * (x1 - x0)), round((y0 + y1) / 2))


def plot_diff(
    a: TraceData,
    b: TraceData,
    diff: TraceDiff,
    out_path: str | Path | FileOutput,
    *,
    labels: tuple[str, str] = ("A", "B"),
    dpi: int = 100,
) -> DiffPicture:
    """Draw both runs' winners as two timelines, one above the other, to ``out_path``.

    Each strip has one column per control iteration in the colour of its winner (the
    colours of :func:`~subsume.observe.trace_data.behaviour_colours`, over both stacks); a
    thin strip between them marks the iterations whose winner differs, and a line marks the
    first divergence.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import to_rgb
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    target = FileOutput.of(out_path, what="the picture", formats=PICTURES, kind="image")
    out = target.path
    if not a.n or not b.n:
        empty = a if not a.n else b
        raise TraceError(f"{empty.path}: the trace has no control iterations, nothing to draw")
    names = [*a.names, *(n for n in b.names if n not in a.names)]
    colours = behaviour_colours(names)
    table = np.array([to_rgb(colours[NONE]), *(to_rgb(colours[n]) for n in names)])
    position = {name: j + 1 for j, name in enumerate(names)}

    def strip(data: TraceData) -> np.ndarray[Any, np.dtype[np.float64]]:
        idx = np.fromiter(
            (0 if w is None else position[w] for w in data.winners), dtype=np.int64, count=data.n
        )
        return table[idx][np.newaxis, :, :]

    t0 = min(a.t_start, b.t_start)
    t1 = max(a.t_end, b.t_end)
    fig = Figure(figsize=(9.0, 2.6), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = [
        fig.add_axes((0.1, 0.63, 0.86, 0.2)),
        fig.add_axes((0.1, 0.56, 0.86, 0.05)),
        fig.add_axes((0.1, 0.34, 0.86, 0.2)),
    ]
    for ax, data, label in ((axes[0], a, labels[0]), (axes[2], b, labels[1])):
        ax.imshow(
            strip(data),
            aspect="auto",
            interpolation="nearest",
            extent=(data.t_start, data.t_end, 0.0, 1.0),
            origin="lower",
        )
        ax.set_yticks([0.5], [label])
    n = min(a.n, b.n)
    differs = np.array([wa != wb for wa, wb in zip(a.winners[:n], b.winners[:n], strict=True)])
    marks = np.where(differs[:, np.newaxis], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0])[np.newaxis]
    axes[1].imshow(
        marks,
        aspect="auto",
        interpolation="nearest",
        extent=(a.t_start, a.t_start + n * a.period_s, 0.0, 1.0),
        origin="lower",
    )
    axes[1].set_yticks([0.5], ["differs"], fontsize=7)
    for ax in axes:
        ax.set_xlim(t0, t1)
        if ax is not axes[2]:
            ax.set_xticks([])
        if diff.divergence is not None:
            ax.axvline(diff.divergence.t_s, color="black", linewidth=1.5)
    if diff.divergence is not None:
        axes[0].annotate(
            f"{diff.divergence.t_s:.2f} s",
            xy=(diff.divergence.t_s, 1.0),
            xytext=(3, 3),
            textcoords="offset points",
            fontsize=8,
            annotation_clip=False,
        )
    axes[2].set_xlabel("time (s): the behaviour in control at each control iteration")
    d = diff.divergence
    if d is None:
        title = "identical winners and powers" if diff.identical else "same winners and powers"
    else:
        title = f"first divergence at {d.t_s:.2f} s (iteration {d.k})"
    fig.suptitle(f"{labels[0]} vs {labels[1]}: {title}", fontsize=11, y=0.95)
    handles = [Patch(facecolor=colours[name], label=name) for name in names]
    handles.append(Patch(facecolor=colours[NONE], label="nobody"))
    fig.legend(
        handles=handles,
        loc="lower center",
        ncol=min(len(handles), 5),
        fontsize=8,
        frameon=False,
        bbox_to_anchor=(0.53, 0.0),
    )
    with target.writing() as tmp:
        fig.savefig(tmp, dpi=dpi, format=target.format)
    height = round(fig.get_size_inches()[1] * dpi)

    def box(ax: Any) -> tuple[float, float, float, float]:
        e = ax.get_window_extent()
        return (float(e.x0), float(height - e.y1), float(e.x1), float(height - e.y0))

    return DiffPicture(out, colours, (t0, t1), box(axes[0]), box(axes[2]))
