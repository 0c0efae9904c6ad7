"""``subsume animate TEAM_TRACE``: every robot of a team trace in one animation.

Each frame shows the arena and every robot at that instant: its disc filled with the colour
of the behaviour in control (one colour per behaviour name, across the team), its heading,
and a short trail of where it has just been. One robot's full view is ``animate --robot``.

>>> info = animate_team("/tmp/team.jsonl", "/tmp/team.gif")  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from subsume.errors import TraceError, UsageError
from subsume.observe.animate import (
    RGBA,
    AnimationInfo,
    _write_gif,
    _write_mp4,
    check_output,
    frame_times,
)
from subsume.observe.plot import draw_arena
from subsume.observe.team_trace import robot_traces
from subsume.observe.trace_data import NONE, TraceData, behaviour_colours, load_trace
from subsume.outputs import FileOutput

__all__ = ["animate_team"]

#: Seconds of trail drawn behind each robot.
TRAIL_S = 3.0


def animate_team(
    trace_path: str | Path,
    out_path: str | Path | FileOutput,
    *,
    start: float | None = None,
    end: float | None = None,
    speed: float = 10.0,
    fps: float = 10.0,
    dpi: float = 80.0,
    progress: Callable[[int, int], None] | None = None,
) -> AnimationInfo:
    """Animate every robot of the team trace at ``trace_path`` (``.gif``, or ``.mp4``)."""
    check_output(out_path.path if isinstance(out_path, FileOutput) else out_path)
    target = FileOutput.of(out_path, what="the animation")
    with robot_traces(trace_path, None) as parts:
        team = [(name or "", load_trace(path)) for name, path in parts]
    team = [(name, data) for name, data in team if data.n and data.pose is not None]
    if not team:
        raise TraceError(f"{trace_path}: no robot of this team has a pose to animate")
    first = team[0][1]
    t_end = max(d.t_end for _, d in team)
    duration = max(d.duration_s for _, d in team)
    t0 = 0.0 if start is None else float(start)
    t1 = duration if end is None else min(float(end), t_end)
    if not 0 <= t0 < t_end:
        raise UsageError(f"--start {t0:g} s is outside the run (0 to {duration:g} s)")
    times = frame_times(t0, t1, speed, fps)
    names = list(dict.fromkeys(n for _, d in team for n in d.names))
    colours = behaviour_colours(names)

    fig = Figure(figsize=(6.0, 6.4), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.08, 0.16, 0.88, 0.78))
    if first.arena is not None:
        draw_arena(ax, first.arena)
    ax.set_aspect("equal")
    bodies: list[tuple[TraceData, Circle, object, object]] = []
    for _, data in team:
        body = Circle((0.0, 0.0), data.body_radius_m or 0.1, edgecolor="black", linewidth=0.8)
        ax.add_patch(body)
        (heading,) = ax.plot([], [], color="black", linewidth=1.0)
        (trail,) = ax.plot([], [], color="grey", linewidth=0.6, alpha=0.6)
        bodies.append((data, body, heading, trail))
    title = ax.set_title("", fontsize=9)
    from matplotlib.patches import Patch

    fig.legend(
        handles=[Patch(facecolor=colours[n], edgecolor="black", label=n) for n in names],
        loc="lower center",
        ncol=min(len(names), 5),
        fontsize=7,
        frameon=False,
        title=f"{len(team)} robots, each coloured by the layer in control",
        title_fontsize=7,
    )

    def render(t: float) -> RGBA:
        for data, body, heading, trail in bodies:
            i = data.index_at(t)
            assert data.pose is not None
            x, y, h = (float(v) for v in data.pose[i])
            if not np.isfinite(x):
                continue
            body.center = (x, y)
            body.set_facecolor(colours.get(data.winners[i] or NONE, colours[NONE]))
            r = data.body_radius_m or 0.1
            heading.set_data([x, x + r * np.cos(h)], [y, y + r * np.sin(h)])  # type: ignore[attr-defined]
            j = data.index_at(max(0.0, t - TRAIL_S))
            trail.set_data(data.pose[j : i + 1, 0], data.pose[j : i + 1, 1])  # type: ignore[attr-defined]
        title.set_text(f"t = {t:6.1f} s")
        canvas.draw()  # type: ignore[no-untyped-call]
        return np.asarray(canvas.buffer_rgba()).copy()  # type: ignore[no-untyped-call]

    def frames() -> Iterator[RGBA]:
        for j, t in enumerate(times):
            yield render(t)
            if progress is not None:
                progress(j + 1, len(times))

    out = target.path
    with target.writing() as tmp:
        if target.format == "gif":
            _write_gif(tmp, frames(), fps, list(colours.values()))
        else:
            _write_mp4(tmp, frames(), fps, out)
    width, height = (round(v) for v in fig.get_size_inches() * dpi)
    indices = [first.index_at(t) for t in times]
    return AnimationInfo(out, len(times), fps, speed, t0, t1, times, indices, (width, height))
