"""``subsume plot TEAM_TRACE``: every robot's path of a team trace in one picture.

The arena, then each robot's path, each step in the colour of the layer that drove it (one
colour per behaviour name across the team), a dot where it started and its body where it
ended. One robot's full picture (with its timeline) is ``plot --robot NAME``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Patch

from subsume.errors import TraceError
from subsume.observe.plot import draw_arena
from subsume.observe.team_trace import robot_traces
from subsume.observe.trace_data import NONE, behaviour_colours, load_trace
from subsume.outputs import PICTURES, FileOutput

__all__ = ["plot_team"]


def plot_team(trace_path: str | Path, out_path: str | Path | FileOutput, *, dpi: int = 100) -> int:
    """Draw every robot of the team trace at ``trace_path``; returns how many were drawn."""
    target = FileOutput.of(out_path, what="the picture", formats=PICTURES, kind="image")
    fig = Figure(figsize=(7.0, 7.4), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.08, 0.16, 0.88, 0.78))
    drawn = 0
    names: list[str] = []
    with robot_traces(trace_path, None) as parts:
        team = [load_trace(path) for _, path in parts]
        for data in team:
            names.extend(n for n in data.names if n not in names)
        colours = behaviour_colours(names)
        for i, data in enumerate(team):
            if not data.n or data.pose is None:
                continue
            if i == 0 and data.arena is not None:
                draw_arena(ax, data.arena)
            # As plot's path_lines, in the team's colours, not each robot's own palette.
            lines: list[Any] = []
            line_colours: list[str] = []
            for s in data.stretches():
                xy = data.pose[s.start : s.stop + 1, :2]
                xy = xy[np.isfinite(xy).all(axis=1)]
                if len(xy) > 1:
                    lines.append(xy)
                    line_colours.append(colours[s.winner or NONE])
            ax.add_collection(LineCollection(lines, colors=line_colours, linewidths=1.0))
            x0, y0 = data.pose[0, :2]
            x1, y1 = data.pose[-1, :2]
            ax.plot([x0], [y0], marker="o", markersize=2, color="black")
            ax.add_patch(
                Circle((x1, y1), data.body_radius_m or 0.1, facecolor="white", edgecolor="black")
            )
            drawn += 1
    if not drawn:
        raise TraceError(f"{trace_path}: no robot of this team has a pose to draw")
    ax.set_aspect("equal")
    ax.set_title(f"{drawn} robots: paths coloured by the layer in control", fontsize=9)
    fig.legend(
        handles=[Patch(facecolor=colours[n], edgecolor="black", label=n) for n in names],
        loc="lower center",
        ncol=min(len(names), 5),
        fontsize=7,
        frameon=False,
    )
    with target.writing() as tmp:
        fig.savefig(tmp, format=target.format)
    return drawn
