"""``subsume plot``: a picture of a run, from its trace.

The arena (tape, walls, buckets, rocks, lamps with the one lit at the start marked), the
robot's path coloured by the behaviour in control, markers for bulbs reached, bucket contacts,
other contacts and stuck events, and beneath it a timeline strip with the winner of every
control iteration, one fixed colour per behaviour (:func:`subsume.observe.trace_data.
behaviour_colours`).

Drawn headless with matplotlib's Agg canvas (no pyplot, no display needed):

>>> data = plot_trace("/tmp/t.jsonl", "/tmp/t.png")  # doctest: +SKIP
>>> data.winners[:3], data.colours["random_walk"]  # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Rectangle

from subsume.errors import TraceError
from subsume.observe.trace_data import NONE, Arena, TraceData, load_trace
from subsume.outputs import PICTURES, FileOutput

__all__ = [
    "MARKERS",
    "ArenaArtists",
    "PlotData",
    "draw_arena",
    "draw_path",
    "path_lines",
    "plot_data",
    "plot_trace",
    "timeline_rgb",
]

#: How each marked event kind is drawn: (label, marker, face colour, size).
MARKERS: dict[str, tuple[str, str, str, float]] = {
    "bulb_reached": ("bulb reached", "*", "#ffd700", 15.0),
    "bucket_contact": ("bucket contact", "X", "#e41a1c", 10.0),
    "stuck": ("stuck", "v", "#f0f0f0", 8.0),
    "contact": ("wall/rock/lamp contact", "x", "#000000", 6.0),
}
_CONTACTS = ("wall_contact", "rock_contact", "lamp_contact")

#: Most layers the legend names (those that were in control first, then by priority).
LEGEND_LAYERS = 24
BUCKET_COLOUR = "#9ecae1"
ROCK_COLOUR = "#a68a64"
TAPE_COLOUR = "#555555"
LAMP_COLOUR = "#d9d9d9"
LIT_COLOUR = "#ffd700"


@dataclass
class PlotData:
    """What :func:`plot_trace` drew, for tests and callers."""

    out_path: Path
    #: The winner of each control iteration, as the timeline shows it (None: nobody).
    winners: list[str | None]
    #: Iteration times, seconds.
    t: np.ndarray[Any, np.dtype[np.float64]]
    #: The colour of each behaviour and of ``"none"`` (hex RGB).
    colours: dict[str, str]
    #: The timeline strip's time range, seconds: ``(t_first, t_last + period)``.
    time_range: tuple[float, float]
    #: The strip's box in the saved image, pixels from the top left: ``(x0, y0, x1, y1)``.
    timeline_px: tuple[float, float, float, float]
    #: The saved image's size in pixels (raster formats).
    image_size: tuple[int, int]
    #: Markers drawn, by kind (``bulb_reached``, ``bucket_contact``, ``stuck``, ``contact``).
    markers: dict[str, int] = field(default_factory=dict)
    #: Whether the arena and the path could be drawn (sim traces).
    has_arena: bool = False
    has_path: bool = False

    def colour_at(self, i: int) -> str:
        """The timeline colour of iteration ``i``."""
        return self.colours[self.winners[i] or NONE]

    def timeline_xy(self, t: float) -> tuple[float, float]:
        """The pixel (x, y) of time ``t`` in the middle of the timeline strip."""
        x0, y0, x1, y1 = self.timeline_px
        t0, t1 = self.time_range
        return (x0 + (t - t0) / (t1 - t0) * (x1 - x0), (y0 + y1) / 2)


def timeline_rgb(data: TraceData) -> np.ndarray[Any, np.dtype[np.uint8]]:
    """The timeline as a ``(1, n, 3)`` image: the winner's colour for every iteration."""
    colours = data.colours
    table = np.array(
        [_rgb255(colours[NONE]), *(_rgb255(colours[name]) for name in data.names)],
        dtype=np.uint8,
    )
    return table[data.winner_index + 1][np.newaxis, :, :]


def _rgb255(colour: str) -> tuple[int, int, int]:
    r, g, b = to_rgb(colour)
    return (round(r * 255), round(g * 255), round(b * 255))


@dataclass
class ArenaArtists:
    """The patches of :func:`draw_arena` that change as a run goes on."""

    #: One per lamp, in the arena's order.
    lamps: list[Circle]
    #: The dashed circle around the lit lamp within which a bulb counts as reached.
    reach: Circle
    #: The lamps' positions, metres.
    positions: list[tuple[float, float]]
    #: The lamps' index labels, drawn over them.
    labels: list[Any] = field(default_factory=list)

    def artists(self) -> list[Any]:
        """Everything :meth:`light` changes, in drawing order."""
        return [self.reach, *self.lamps, *self.labels]

    def light(self, lamp: int | None) -> None:
        """Draw lamp ``lamp`` lit (None or -1: none lit)."""
        for j, patch in enumerate(self.lamps):
            lit = j == lamp
            patch.set_facecolor(LIT_COLOUR if lit else LAMP_COLOUR)
            patch.set_edgecolor("#8a6d00" if lit else "#777777")
        if lamp is not None and 0 <= lamp < len(self.lamps):
            self.reach.set_center(self.positions[lamp])
            self.reach.set_visible(True)
        else:
            self.reach.set_visible(False)


def draw_arena(ax: Axes, arena: Arena, *, lit_lamp: int | None = None) -> ArenaArtists:
    """Walls, buckets, rocks and lamps on ``ax`` (metres, equal aspect).

    ``lit_lamp`` is the lamp drawn lit, with its reach radius (default: the one lit at the
    start). Returns the lamp patches, to light another lamp later.
    """
    lit = arena.lit_lamp if lit_lamp is None else lit_lamp
    width, height = arena.size_m
    ax.set_facecolor("#fbfbf7")
    # Tape on the floor, under everything else; its width to scale would be a hairline.
    for tape in arena.tape:
        xs, ys = zip(*tape.points_m, strict=True)
        ax.plot(xs, ys, color=TAPE_COLOUR, linewidth=2, zorder=1, gid="tape")
    for wall in arena.walls:
        ax.plot(
            [wall.from_m[0], wall.to_m[0]],
            [wall.from_m[1], wall.to_m[1]],
            color="#222222",
            linewidth=3,
            solid_capstyle="projecting",
            zorder=2,
        )
    for bucket in arena.buckets:
        ax.add_patch(
            Circle(
                bucket.position_m,
                bucket.radius_m,
                facecolor=BUCKET_COLOUR,
                edgecolor="#3182bd",
                linewidth=1,
                zorder=2,
            )
        )
    for rock in arena.rocks:
        if rock.size_m is not None:
            w, h = rock.size_m
            x, y = rock.position_m
            patch: Circle | Rectangle = Rectangle(
                (x - w / 2, y - h / 2),
                w,
                h,
                angle=rock.angle_deg,
                rotation_point="center",
                facecolor=ROCK_COLOUR,
                edgecolor="#5c4a32",
                linewidth=1,
                zorder=2,
            )
        else:
            patch = Circle(
                rock.position_m,
                rock.radius_m or 0.05,
                facecolor=ROCK_COLOUR,
                edgecolor="#5c4a32",
                linewidth=1,
                zorder=2,
            )
        ax.add_patch(patch)
    lamps: list[Circle] = []
    labels: list[Any] = []
    for j, lamp in enumerate(arena.lamps):
        patch = Circle(lamp.position_m, max(lamp.base_radius_m, 0.04), linewidth=1.2, zorder=3)
        ax.add_patch(patch)
        lamps.append(patch)
        labels.append(
            ax.annotate(str(j), lamp.position_m, ha="center", va="center", fontsize=7, zorder=4)
        )
    reach = Circle(
        (0.0, 0.0),
        arena.reach_radius_m,
        fill=False,
        edgecolor="#d4a000",
        linestyle="--",
        linewidth=1,
        zorder=2,
    )
    ax.add_patch(reach)
    artists = ArenaArtists(lamps, reach, [lp.position_m for lp in arena.lamps], labels)
    artists.light(lit)
    margin = 0.05
    ax.set_xlim(-margin, width + margin)
    ax.set_ylim(-margin, height + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return artists


def path_lines(data: TraceData, upto: int | None = None) -> tuple[list[Any], list[str]]:
    """The path through iteration ``upto`` (default: the last) as polylines and colours.

    One polyline per stretch of control, from the pose where it began to the pose where
    the next began: the motors of iteration ``i`` move the robot from pose ``i`` to
    pose ``i + 1``, so each step is coloured by the behaviour that drove it.
    """
    assert data.pose is not None
    colours = data.colours
    last = data.n - 1 if upto is None else upto
    lines: list[Any] = []
    line_colours: list[str] = []
    for s in data.stretches():
        if s.start > last:
            break
        xy = data.pose[s.start : min(s.stop, last) + 1, :2]
        xy = xy[np.isfinite(xy).all(axis=1)]
        if len(xy) > 1:
            lines.append(xy)
            line_colours.append(colours[s.winner or NONE])
    return lines, line_colours


def draw_path(ax: Axes, data: TraceData, upto: int | None = None) -> LineCollection:
    """The path through iteration ``upto`` (default: all), in the colours of the winners."""
    lines, line_colours = path_lines(data, upto)
    collection = LineCollection(
        lines, colors=line_colours, linewidths=1.8, zorder=5, capstyle="round", joinstyle="round"
    )
    ax.add_collection(collection)
    return collection


def _marker_points(data: TraceData) -> dict[str, list[tuple[float, float, str]]]:
    """Where each marked event happened: (x, y, label), at the robot's pose then."""
    out: dict[str, list[tuple[float, float, str]]] = {kind: [] for kind in MARKERS}
    if data.pose is None or not data.n:
        return out
    for e in data.events:
        kind = "contact" if e.kind in _CONTACTS else e.kind
        if kind not in out:
            continue
        i = min(e.index, data.n - 1)
        x, y = float(data.pose[i, 0]), float(data.pose[i, 1])
        if math.isnan(x) or math.isnan(y):
            continue
        label = str(e.data.get("count", "")) if kind == "bulb_reached" else ""
        out[kind].append((x, y, label))
    return out


def _draw_handovers(ax: Axes, data: TraceData) -> None:
    """A dot where each stretch of control began, in its winner's colour.

    Spins in place leave no path; the dots show where such a behaviour took over.
    """
    assert data.pose is not None
    colours = data.colours
    starts = [s for s in data.stretches()[1:]]
    if not starts:
        return
    xy = data.pose[[s.start for s in starts], :2]
    ax.scatter(
        xy[:, 0],
        xy[:, 1],
        s=16,
        c=[colours[s.winner or NONE] for s in starts],
        edgecolors="none",
        zorder=6,
    )


def _draw_event_ticks(timeline: Axes, data: TraceData) -> None:
    """Small marks just above the strip at the times of the marked events."""
    for kind in ("bulb_reached", "bucket_contact", "stuck"):
        times = [e.t for e in data.events if e.kind == kind]
        if not times:
            continue
        _label, marker, face, size = MARKERS[kind]
        timeline.plot(
            times,
            [1.35] * len(times),
            linestyle="none",
            marker=marker,
            markersize=min(size, 9) * 0.8,
            markerfacecolor=face,
            markeredgecolor="black",
            markeredgewidth=0.6,
            clip_on=False,
            zorder=5,
        )


def plot_data(data: TraceData, out_path: str | Path | FileOutput, *, dpi: int = 100) -> PlotData:
    """Draw ``data`` to ``out_path`` (PNG, SVG, PDF or JPEG by suffix) and say what was drawn.

    A path is written as :mod:`subsume.outputs` writes (replaced whole, or left as it was).
    """
    target = FileOutput.of(out_path, what="the picture", formats=PICTURES, kind="image")
    out = target.path
    if not data.n:
        raise TraceError(f"{data.path}: the trace has no control iterations, nothing to plot")
    colours = data.colours
    fig = Figure(figsize=(8.0, 6.6), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.08, 0.2, 0.58, 0.72))
    timeline = fig.add_axes((0.08, 0.075, 0.87, 0.055))

    has_path = data.pose is not None and bool(np.isfinite(data.pose[:, :2]).any())
    markers: dict[str, int] = {}
    if data.arena is not None:
        draw_arena(ax, data.arena)
    if has_path:
        draw_path(ax, data)
        assert data.pose is not None
        _draw_handovers(ax, data)
        x0, y0 = data.pose[0, 0], data.pose[0, 1]
        ax.plot(
            [x0], [y0], marker="o", markersize=7, color="white", markeredgecolor="black", zorder=6
        )
        last = data.pose[np.isfinite(data.pose[:, 0])][-1]
        radius = data.body_radius_m or 0.1
        ax.add_patch(
            Circle((last[0], last[1]), radius, fill=False, edgecolor="black", linewidth=1, zorder=6)
        )
        ax.plot(
            [last[0], last[0] + radius * math.cos(last[2])],
            [last[1], last[1] + radius * math.sin(last[2])],
            color="black",
            linewidth=1,
            zorder=6,
        )
        for kind, points in _marker_points(data).items():
            label, marker, face, size = MARKERS[kind]
            markers[kind] = len(points)
            if not points:
                continue
            ax.plot(
                [p[0] for p in points],
                [p[1] for p in points],
                linestyle="none",
                marker=marker,
                markersize=size,
                markerfacecolor=face,
                markeredgecolor="black",
                markeredgewidth=0.8,
                zorder=7,
            )
            for x, y, text in points:
                if text:
                    ax.annotate(
                        text,
                        (x, y),
                        xytext=(6, 4),
                        textcoords="offset points",
                        fontsize=8,
                        zorder=8,
                    )
        if data.arena is None:
            ax.set_aspect("equal")
            ax.autoscale_view()
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
    else:
        ax.set_axis_off()
        ax.text(
            0.5,
            0.5,
            f"no pose in this trace ({data.backend_type} backend):\nonly the timeline is drawn",
            ha="center",
            va="center",
            transform=ax.transAxes,
            fontsize=11,
        )

    shares = data.control_share()
    # The layers that were in control first: a legend of thousands of entries took most of
    # a minute to lay out (a trace of 10,000 layers, 90 s).
    shown = sorted(data.behaviours, key=lambda b: shares[b.name] <= 0)[:LEGEND_LAYERS]
    shown.sort(key=lambda b: -b.priority)
    handles: list[Any] = [
        Patch(
            facecolor=colours[b.name], label=f"{b.name} ({b.priority}) {shares[b.name] * 100:.1f}%"
        )
        for b in shown
    ]
    if len(data.behaviours) > len(shown):
        rest = len(data.behaviours) - len(shown)
        handles.append(Patch(facecolor="none", label=f"and {rest} more layers"))
    if shares[NONE] > 0:
        handles.append(Patch(facecolor=colours[NONE], label=f"nobody {shares[NONE] * 100:.1f}%"))
    if has_path:
        for kind, (label, marker, face, size) in MARKERS.items():
            if markers.get(kind):
                handles.append(
                    Line2D(
                        [],
                        [],
                        linestyle="none",
                        marker=marker,
                        markersize=min(size, 11),
                        markerfacecolor=face,
                        markeredgecolor="black",
                        label=f"{label} ({markers[kind]})",
                    )
                )
        handles.append(
            Line2D(
                [],
                [],
                linestyle="none",
                marker="o",
                markerfacecolor="white",
                markeredgecolor="black",
                label="start",
            )
        )
    if data.arena is not None and data.arena.lamps:
        handles.append(Patch(facecolor=LIT_COLOUR, edgecolor="#8a6d00", label="lamp lit at start"))
        handles.append(Patch(facecolor=BUCKET_COLOUR, edgecolor="#3182bd", label="bucket"))
        if data.arena.rocks:
            handles.append(Patch(facecolor=ROCK_COLOUR, edgecolor="#5c4a32", label="rock"))
    fig.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(0.68, 0.92),
        fontsize=8,
        frameon=False,
        title="in control",
        title_fontsize=9,
        alignment="left",
    )

    t0, t1 = data.t_start, data.t_end
    timeline.imshow(
        timeline_rgb(data),
        aspect="auto",
        interpolation="nearest",
        extent=(t0, t1, 0.0, 1.0),
        origin="lower",
    )
    timeline.set_xlim(t0, t1)
    timeline.set_yticks([])
    _draw_event_ticks(timeline, data)
    timeline.set_xlabel("time (s): the behaviour in control at each control iteration")

    title = f"{data.header.get('robot', '?')}, seed {data.header.get('seed', '?')}"
    if data.arena is not None:
        title += f", arena '{data.arena.name}'"
    title += f": {data.duration_s:g} s, {data.n} iterations"
    # What the mission scored is left to `subsume explain` (a trace keeps the metrics in
    # name order, not the mission's, so there is no headline figure to pick here).
    if data.end is None:
        title += " (cut off: no end record)"
    fig.suptitle(title, fontsize=11, y=0.975)

    with target.writing() as tmp:
        fig.savefig(tmp, dpi=dpi, format=target.format)
    width_px, height_px = (round(v) for v in fig.get_size_inches() * dpi)
    box = timeline.get_window_extent()
    return PlotData(
        out_path=out,
        winners=list(data.winners),
        t=data.t,
        colours=colours,
        time_range=(t0, t1),
        timeline_px=(
            float(box.x0),
            float(height_px - box.y1),
            float(box.x1),
            float(height_px - box.y0),
        ),
        image_size=(width_px, height_px),
        markers=markers,
        has_arena=data.arena is not None,
        has_path=has_path,
    )


def plot_trace(
    trace_path: str | Path, out_path: str | Path | FileOutput, *, dpi: int = 100
) -> PlotData:
    """Load the trace at ``trace_path`` and draw it to ``out_path`` (see :func:`plot_data`).

    Raises :class:`~subsume.errors.TraceError` for a missing, truncated or non-trace file.
    """
    return plot_data(load_trace(trace_path), out_path, dpi=dpi)
