"""``subsume timeline``: who proposed and who won, layer by layer, over a stretch of a run.

One row per behaviour, highest priority at the top: a pale bar while it proposes, a solid
bar while it drives the motors. In a trace of wired arbitration, a win on a *held* command
(a suppressor's hold after its release) is hatched, a win kept by commitment
(``min_hold_s``) is outlined and a proposal blocked by an inhibitor is cross-hatched, so
wires and commitment can be seen at work.

>>> data = timeline_trace("/tmp/t.jsonl", "/tmp/timeline.png", t_from=58, t_to=66)  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from subsume.errors import UsageError
from subsume.observe.trace_data import TraceData, load_trace
from subsume.outputs import PNG_OR_SVG, FileOutput

__all__ = ["draw_timeline", "timeline_trace"]


def _runs(flags: list[bool]) -> list[tuple[int, int]]:
    """``[start, stop)`` index ranges where ``flags`` is true."""
    out: list[tuple[int, int]] = []
    start: int | None = None
    for i, flag in enumerate(flags):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, len(flags)))
    return out


def draw_timeline(
    data: TraceData,
    out_path: str | Path | FileOutput,
    *,
    t_from: float | None = None,
    t_to: float | None = None,
    dpi: int = 100,
) -> int:
    """Draw iterations from ``t_from`` to ``t_to`` to ``out_path``; returns how many."""
    target = FileOutput.of(out_path, what="the timeline", formats=PNG_OR_SVG, kind="image")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.backends.backend_svg import FigureCanvasSVG
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    lo = data.t_start if t_from is None else t_from
    hi = data.t_end if t_to is None else t_to
    if hi <= lo:
        raise UsageError(f"--to ({hi:g}) must be after --from ({lo:g})")
    idx = [i for i in range(data.n) if lo - 1e-9 <= float(data.t[i]) < hi - 1e-9]
    if not idx:
        raise UsageError(f"the trace has no control iterations between {lo:g} s and {hi:g} s")
    times = [float(data.t[i]) for i in idx]
    # Iterations end where the next one starts (on_change runs some between the ticks).
    ends = [*times[1:], min(times[-1] + data.period_s, hi)]
    arb: list[dict[str, Any] | None] = [data.records[i].get("arb") for i in idx]
    names = list(data.names)
    colours = data.colours
    fig = Figure(figsize=(9, 0.55 * len(names) + 1.2))
    ax = fig.add_subplot()
    for row, name in enumerate(names):
        y = len(names) - 1 - row
        j = names.index(name)
        proposing = [bool(data.proposing[i, j]) for i in idx]
        winning = [data.winners[i] == name for i in idx]
        held = [
            w and a is not None and bool(a.get("held")) for w, a in zip(winning, arb, strict=True)
        ]
        kept = [
            w and a is not None and bool(a.get("committed"))
            for w, a in zip(winning, arb, strict=True)
        ]
        blocked = [
            p and a is not None and name in a.get("inhibited", ())
            for p, a in zip(proposing, arb, strict=True)
        ]
        colour = colours[name]
        for flags, style in (
            (proposing, {"alpha": 0.3, "height": 0.5}),
            (blocked, {"alpha": 0.5, "height": 0.5, "hatch": "xx", "edgecolor": "black"}),
            (winning, {"alpha": 1.0, "height": 0.8}),
            (held, {"alpha": 1.0, "height": 0.8, "hatch": "///", "edgecolor": "white"}),
            (kept, {"alpha": 1.0, "height": 0.8, "edgecolor": "black", "linewidth": 1.2}),
        ):
            for a, b in _runs(flags):
                ax.barh(
                    y,
                    ends[b - 1] - times[a],
                    left=times[a],
                    color=colour,
                    align="center",
                    **style,
                )
    ax.set_yticks(range(len(names)), list(reversed(names)))
    ax.set_xlim(lo, hi)
    ax.set_xlabel("time (s)")
    ax.set_title(
        f"{data.header.get('robot', '?')}: pale = proposing, solid = in control", fontsize=9
    )
    legend = [
        Patch(facecolor="grey", alpha=0.3, label="proposing"),
        Patch(facecolor="grey", label="in control"),
        Patch(facecolor="grey", hatch="///", edgecolor="white", label="held by a suppressor"),
        Patch(facecolor="grey", edgecolor="black", label="kept by min_hold_s"),
        Patch(facecolor="grey", alpha=0.5, hatch="xx", edgecolor="black", label="inhibited"),
    ]
    ax.legend(handles=legend, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=5, fontsize=8)
    fig.tight_layout()
    canvas = FigureCanvasSVG(fig) if target.format == "svg" else FigureCanvasAgg(fig)
    with target.writing() as tmp:
        canvas.print_figure(str(tmp), dpi=dpi, format=target.format)
    return len(idx)


def timeline_trace(
    trace_path: str | Path,
    out_path: str | Path | FileOutput,
    *,
    t_from: float | None = None,
    t_to: float | None = None,
    dpi: int = 100,
) -> int:
    """Load the trace at ``trace_path`` and draw its timeline (see :func:`draw_timeline`)."""
    return draw_timeline(load_trace(trace_path), out_path, t_from=t_from, t_to=t_to, dpi=dpi)
