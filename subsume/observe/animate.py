"""``subsume animate``: the run as an animation (GIF, or MP4 with ffmpeg), from its trace.

Each frame shows the arena with the path so far (coloured by the behaviour in control), the
robot and its rangefinder beams, the lit lamp, and a panel with the time, the winner and its
move, every behaviour's proposal, the sensor readings (bars and numbers) and the motor
powers.

The animation covers ``[start, end]`` seconds of the run, sped up ``speed`` times, at
``fps`` frames a second: ``round((end - start) / speed * fps)`` frames, frame ``j`` showing
the iteration in effect at ``start + j * speed / fps`` (:func:`frame_times`).

Frames are drawn with matplotlib on an Agg canvas, headless: the still parts once, the
moving parts blitted over them for every frame. GIFs are written by Pillow with one
palette for all frames, MP4s by piping the frames to ``ffmpeg``.

>>> info = animate_trace("/tmp/t.jsonl", "/tmp/t.gif", speed=10, fps=10)  # doctest: +SKIP
>>> info.frames  # doctest: +SKIP
120
"""

from __future__ import annotations

import itertools
import math
import shutil
import subprocess
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle
from matplotlib.text import Text

if TYPE_CHECKING:
    from PIL import Image

from subsume.errors import SubsumeError, TraceError, UsageError
from subsume.observe.plot import (
    BUCKET_COLOUR,
    LAMP_COLOUR,
    LIT_COLOUR,
    ROCK_COLOUR,
    draw_arena,
    path_lines,
)
from subsume.observe.sensor_views import sensor_views
from subsume.observe.trace_data import NONE, TraceData, load_trace
from subsume.outputs import FileOutput
from subsume.schema.sensor import ElementPose

__all__ = [
    "FORMATS",
    "AnimationInfo",
    "animate_data",
    "animate_trace",
    "check_output",
    "frame_times",
]

#: Output formats by file suffix.
FORMATS = (".gif", ".mp4")
RGBA = npt.NDArray[np.uint8]


@dataclass(frozen=True)
class AnimationInfo:
    """What :func:`animate_trace` wrote."""

    out_path: Path
    frames: int
    fps: float
    speed: float
    start_s: float
    end_s: float
    #: The run time shown in each frame, and the iteration it shows.
    times: list[float]
    indices: list[int]
    #: Frame size in pixels.
    size: tuple[int, int]


#: The most frames one animation may have: 1000 s of GIF at 10 fps, about 1.5 GB of RGBA
#: frames at the default size before palette compression.
MAX_FRAMES = 10_000


def frame_times(start_s: float, end_s: float, speed: float, fps: float) -> list[float]:
    """The run time shown in each frame: ``round((end - start) / speed * fps)`` frames."""
    if not (speed > 0 and math.isfinite(speed)) or not (fps > 0 and math.isfinite(fps)):
        raise UsageError(f"speed and fps must be > 0 (got speed {speed:g}, fps {fps:g})")
    if not end_s > start_s:
        raise UsageError(f"the time range is empty: start {start_s:g} s, end {end_s:g} s")
    frames = (end_s - start_s) / speed * fps
    if not frames <= MAX_FRAMES:
        raise UsageError(
            f"that is {frames:.3g} frames, more than {MAX_FRAMES:,} (a GIF holds them all in"
            " memory): raise --speed, lower --fps, or narrow --start/--end"
        )
    count = max(1, round(frames))
    step = speed / fps
    return [start_s + j * step for j in range(count)]


def check_output(out_path: str | Path) -> None:
    """Raise :class:`UsageError` for an unknown suffix, or ``.mp4`` without ffmpeg on PATH."""
    out = Path(out_path)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise UsageError(f"{out}: unknown animation format '{out.suffix}' (use .gif or .mp4)")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise UsageError(
            f"{out}: writing .mp4 needs ffmpeg on PATH, and there is none; "
            "install ffmpeg or write a .gif"
        )


# -- the frame ---------------------------------------------------------------------------------


class _Frame:
    """The figure: still parts drawn once, moving parts (``self.moving``) per frame."""

    def __init__(self, data: TraceData, dpi: float) -> None:
        self.data = data
        self.colours = data.colours
        #: How each sensor's readings are printed, asked of its kind (switches: off/on).
        self.views = sensor_views(data.header)
        self.fig = Figure(figsize=(7.2, 4.2), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.moving: list[Artist] = []
        self._arena_view()
        self._panel()
        for artist in self.moving:
            artist.set_animated(True)
        self.canvas.draw()  # type: ignore[no-untyped-call]
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)  # type: ignore[no-untyped-call]

    # Building ------------------------------------------------------------------------------

    def _arena_view(self) -> None:
        data = self.data
        ax = self.fig.add_axes((0.02, 0.08, 0.52, 0.84))
        self.arena = None
        if data.arena is not None:
            self.arena = draw_arena(ax, data.arena)
            ax.set_xlabel("")
            ax.set_ylabel("")
            ax.tick_params(labelsize=6)
            self.moving += self.arena.artists()
        self.path: LineCollection | None = None
        self.body: Circle | None = None
        self.beams: list[tuple[Line2D, str, int, ElementPose]] = []
        if data.pose is None:
            ax.set_axis_off()
            ax.text(
                0.5,
                0.5,
                f"no pose in this trace\n({data.backend_type} backend)",
                ha="center",
                va="center",
                transform=ax.transAxes,
                fontsize=9,
            )
            return
        for name, j, angle in self._beam_poses():
            (beam,) = ax.plot([], [], linewidth=0.9, zorder=4)
            self.beams.append((beam, name, j, angle))
        self.path = LineCollection(
            [], linewidths=1.6, zorder=5, capstyle="round", joinstyle="round"
        )
        ax.add_collection(self.path)
        self.body = Circle(
            (0.0, 0.0),
            data.body_radius_m or 0.1,
            facecolor="white",
            edgecolor="black",
            linewidth=1.4,
            alpha=0.9,
            zorder=6,
        )
        ax.add_patch(self.body)
        (self.heading,) = ax.plot([], [], color="black", linewidth=1.5, zorder=7)
        self.moving += [b[0] for b in self.beams] + [self.path, self.body, self.heading]
        if data.arena is None:
            finite = data.pose[np.isfinite(data.pose[:, 0])]
            ax.set_aspect("equal")
            ax.set_xlim(float(finite[:, 0].min()) - 0.3, float(finite[:, 0].max()) + 0.3)
            ax.set_ylim(float(finite[:, 1].min()) - 0.3, float(finite[:, 1].max()) + 0.3)

    def _beam_poses(self) -> list[tuple[str, int, ElementPose]]:
        """(signal, index, pose on the body) of every beam a sensor's kind draws."""
        views = sensor_views(self.data.header)
        out: list[tuple[str, int, ElementPose]] = []
        self.range_max: dict[str, float] = {}
        for name, view in views.items():
            if view.rays is None or name not in self.data.sensors:
                continue
            self.range_max[name] = max(view.rays, default=math.inf)
            out.extend((name, j, pose) for j, pose in enumerate(view.poses))
        return out

    def _panel(self) -> None:
        data, fig = self.data, self.fig
        self.clock = fig.text(0.02, 0.95, "", fontsize=9, family="monospace", weight="bold")
        self.counter = fig.text(0.98, 0.015, "", fontsize=6, color="#888888", ha="right")
        fig.text(0.58, 0.89, "behaviours (priority): proposal", fontsize=7, color="#555555")
        self.rows: list[Text] = []
        top = 0.83
        for j, b in enumerate(data.behaviours):
            y = top - j * 0.05
            fig.add_artist(
                Rectangle(
                    (0.58, y),
                    0.016,
                    0.03,
                    transform=fig.transFigure,
                    facecolor=self.colours[b.name],
                    edgecolor="none",
                )
            )
            fig.text(0.60, y, f"{b.name[:17]} ({b.priority})", fontsize=7, family="monospace")
            self.rows.append(fig.text(0.84, y, "", fontsize=7, family="monospace"))
        self.moving += [self.clock, self.counter, *self.rows]

        groups: list[tuple[str, int, float, float]] = []
        views = sensor_views(data.header)
        for name, values in data.sensors.items():
            if values.ndim != 2:
                continue
            bar = views[name].bar if name in views else None
            if bar is not None and bar[1] > 0:
                hi = float(bar[1])
            else:
                finite = values[np.isfinite(values)]
                hi = float(finite.max()) * 1.05 if finite.size else 1.0
            groups.append((name, values.shape[1], 0.0, hi if hi > 0 else 1.0))
        groups.append(("motor", 2, -1.0, 1.0))
        bottom, height = 0.2, max(0.12, top - len(data.behaviours) * 0.05 - 0.32)
        width = 0.4 / len(groups)
        self.bars: list[tuple[str, list[Rectangle]]] = []
        for g, (name, count, lo, hi) in enumerate(groups):
            ax = fig.add_axes((0.58 + g * width + 0.008, bottom, width - 0.02, height))
            bars = list(ax.bar(range(count), [0.0] * count, color="#5b8db8", width=0.7))
            ax.set_ylim(lo, hi)
            ax.set_xlim(-0.6, count - 0.4)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(name, fontsize=7, pad=2)
            if lo < 0:
                ax.axhline(0.0, color="black", linewidth=0.5)
            self.bars.append((name, bars))
            self.moving += bars
        self.values = fig.text(0.58, 0.035, "", fontsize=6.5, family="monospace", va="bottom")
        self.moving.append(self.values)

    # Drawing -------------------------------------------------------------------------------

    def _text(self, name: str, v: float) -> str:
        if name == "motor":
            return _number(v)
        view = self.views.get(name)
        return _number(v) if view is None else view.element_text(v, digits=2)

    def render(self, i: int, t: float, frame: int, frames: int) -> RGBA:
        """The frame for iteration ``i`` shown at run time ``t``, as an RGBA array."""
        self._update(i, t, frame, frames)
        self.canvas.restore_region(self.background)  # type: ignore[no-untyped-call]
        for artist in self.moving:
            self.fig.draw_artist(artist)
        return np.array(self.canvas.buffer_rgba(), dtype=np.uint8)  # type: ignore[no-untyped-call]

    def _update(self, i: int, t: float, frame: int, frames: int) -> None:
        data = self.data
        winner = data.winners[i]
        colour = self.colours[winner or NONE]
        gated = " (gated)" if data.gated[i] else ""
        self.clock.set_text(f"t {t:7.2f} s  {winner or 'nobody'}: {data.moves[i]}{gated}")
        self.clock.set_color(colour)
        self.counter.set_text(f"frame {frame + 1}/{frames}, iteration {int(data.k[i])}")
        for j, name in enumerate(data.names):
            proposal = data.proposals[name][i]
            self.rows[j].set_text("-" if proposal is None else _short(proposal))
            self.rows[j].set_fontweight("bold" if name == winner else "normal")
            self.rows[j].set_color(colour if name == winner else "#444444")
        lines = []
        for name, bars in self.bars:
            values = data.motor[i] if name == "motor" else data.sensors[name][i]
            for bar, value in zip(bars, values, strict=False):
                v = float(value)
                bar.set_height(v if math.isfinite(v) else 0.0)
                if name == "motor":
                    bar.set_color(colour)
            shown = (self._text(name, float(v)) for v in values)
            lines.append(f"{name:<7} " + " ".join(shown))
        for name, values in data.sensors.items():
            if values.ndim == 1:
                lines.append(f"{name:<7} {self._text(name, float(values[i]))}")
        self.values.set_text("\n".join(lines))
        if self.arena is not None:
            self.arena.light(int(data.lit_lamp[i]))
        if self.path is None or self.body is None or data.pose is None:
            return
        lines, line_colours = path_lines(data, i)
        self.path.set_segments(lines)
        self.path.set_color(line_colours)
        x, y, heading = (float(v) for v in data.pose[i])
        if not math.isfinite(x):
            return
        r = self.body.get_radius()
        self.body.set_center((x, y))
        self.body.set_edgecolor(colour)
        self.heading.set_data([x, x + r * math.cos(heading)], [y, y + r * math.sin(heading)])
        ch, sh = math.cos(heading), math.sin(heading)
        for beam, name, j, pose in self.beams:
            reach = float(data.sensors[name][i, j])
            if not math.isfinite(reach):
                beam.set_data([], [])
                continue
            a = heading + pose.heading_rad
            sx = x + ch * pose.x_m - sh * pose.y_m
            sy = y + sh * pose.x_m + ch * pose.y_m
            beam.set_data([sx, sx + reach * math.cos(a)], [sy, sy + reach * math.sin(a)])
            near = reach < self.range_max.get(name, math.inf) - 1e-6
            beam.set_color("#e41a1c" if near else "#bbbbbb")


def _short(proposal: str | tuple[float, float]) -> str:
    if isinstance(proposal, str):
        return proposal
    return f"[{proposal[0]:.2f}, {proposal[1]:.2f}]"


def _number(v: float) -> str:
    if not math.isfinite(v):
        return "-"
    return str(int(v)) if v.is_integer() and abs(v) >= 2 else f"{v:.2f}"


# -- writing -----------------------------------------------------------------------------------


#: Colours every GIF palette keeps exactly, besides the behaviours' own.
_KEEP = (
    "#000000", "#ffffff", "#222222", "#444444", "#555555", "#777777", "#888888", "#bbbbbb",
    "#e41a1c", "#5b8db8", "#fbfbf7", "#d9d9d9", "#d4a000", "#8a6d00",
)  # fmt: skip


#: The palette index of "unchanged since the last frame" (transparent), never a colour.
_CLEAR = 255


def _palette(first: RGBA, keep: list[str], size: int = 128) -> Image.Image:
    """A palette image: the ``keep`` colours exactly, the rest adapted to the first frame."""
    from PIL import Image

    fixed = [int(c[i : i + 2], 16) for c in dict.fromkeys(keep) for i in (1, 3, 5)]
    free = size - len(fixed) // 3
    adaptive = Image.fromarray(first[:, :, :3]).quantize(colors=free, dither=Image.Dither.NONE)
    extra = (adaptive.getpalette() or [])[: 3 * free]
    palette = Image.new("P", (1, 1))
    palette.putpalette(fixed + extra + [0] * (768 - len(fixed) - len(extra)))
    return palette


def _write_gif(out: Path, frames: Iterator[RGBA], fps: float, keep: list[str]) -> None:
    """Frames on one palette; after the first, unchanged pixels are transparent, so each
    frame stores only what moved (and compresses to little)."""
    from PIL import Image

    first = next(frames)
    palette = _palette(first, keep)
    images: list[Image.Image] = []
    previous: npt.NDArray[np.uint8] | None = None
    for rgba in itertools.chain([first], frames):
        indexed = Image.fromarray(rgba[:, :, :3]).quantize(
            palette=palette, dither=Image.Dither.NONE
        )
        pixels = np.asarray(indexed, dtype=np.uint8)
        if previous is None:
            images.append(indexed)
        else:
            delta = np.where(pixels == previous, np.uint8(_CLEAR), pixels)
            image = Image.fromarray(delta, mode="P")
            image.putpalette(palette.getpalette() or [])
            images.append(image)
        previous = pixels
    images[0].save(
        out,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=max(20, round(1000 / fps)),
        loop=0,
        optimize=False,
        disposal=1,
        transparency=_CLEAR,
    )


def _write_mp4(out: Path, frames: Iterator[RGBA], fps: float, shown: Path) -> None:
    """Encode to ``out`` (the temporary file; ``shown`` is the output's path, for messages)."""
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:  # checked before rendering; PATH may have changed since
        raise UsageError(f"{shown}: writing .mp4 needs ffmpeg on PATH, and there is none")
    first = next(frames)
    height, width = first.shape[:2]
    cmd = [
        ffmpeg, "-y", "-loglevel", "error",
        "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{width}x{height}", "-r", f"{fps:g}",
        "-i", "-",
        "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",
        "-c:v", "libx264", "-pix_fmt", "yuv420p", "-f", "mp4", str(out),
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None
    try:
        proc.stdin.write(first.tobytes())
        for rgba in frames:
            proc.stdin.write(rgba.tobytes())
    except BrokenPipeError:
        pass  # ffmpeg gave up: its message comes below
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    _, err = proc.communicate()  # closes stdin and waits
    if proc.returncode != 0:
        last = (err or b"").decode(errors="replace").strip().splitlines()
        raise SubsumeError(f"{shown}: ffmpeg failed: {last[-1] if last else proc.returncode}")


def animate_data(
    data: TraceData,
    out_path: str | Path | FileOutput,
    *,
    start: float | None = None,
    end: float | None = None,
    speed: float = 10.0,
    fps: float = 10.0,
    dpi: float = 80.0,
    progress: Callable[[int, int], None] | None = None,
) -> AnimationInfo:
    """Write ``data`` as an animation to ``out_path`` (``.gif``, or ``.mp4`` with ffmpeg).

    ``start``/``end`` (seconds, default the whole run) choose the part shown; ``progress``
    is called as ``progress(frames_done, frames)`` after each frame.
    """
    check_output(out_path.path if isinstance(out_path, FileOutput) else out_path)
    target = FileOutput.of(out_path, what="the animation")
    out = target.path
    if not data.n:
        raise TraceError(f"{data.path}: the trace has no control iterations, nothing to animate")
    t0 = 0.0 if start is None else float(start)
    t1 = data.duration_s if end is None else min(float(end), data.t_end)
    if not 0 <= t0 < data.t_end:
        raise UsageError(f"--start {t0:g} s is outside the run (0 to {data.duration_s:g} s)")
    times = frame_times(t0, t1, speed, fps)
    indices = [data.index_at(t) for t in times]
    frame = _Frame(data, dpi)

    def frames() -> Iterator[RGBA]:
        for j, (t, i) in enumerate(zip(times, indices, strict=True)):
            yield frame.render(i, t, j, len(times))
            if progress is not None:
                progress(j + 1, len(times))

    with target.writing() as tmp:
        if target.format == "gif":
            keep = [*data.colours.values(), *_KEEP, LIT_COLOUR, LAMP_COLOUR, BUCKET_COLOUR]
            _write_gif(tmp, frames(), fps, [*keep, ROCK_COLOUR])
        else:
            _write_mp4(tmp, frames(), fps, out)
    width, height = (round(v) for v in frame.fig.get_size_inches() * dpi)
    return AnimationInfo(out, len(times), fps, speed, t0, t1, times, indices, (width, height))


def animate_trace(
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
    """Load the trace at ``trace_path`` and animate it (see :func:`animate_data`).

    Raises :class:`~subsume.errors.TraceError` for a missing, truncated or non-trace file
    and :class:`~subsume.errors.UsageError` for a bad format, range, speed or fps.
    """
    check_output(out_path.path if isinstance(out_path, FileOutput) else out_path)
    return animate_data(
        load_trace(trace_path),
        out_path,
        start=start,
        end=end,
        speed=speed,
        fps=fps,
        dpi=dpi,
        progress=progress,
    )
