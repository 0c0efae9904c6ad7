"""``subsume graph``: a robot file's network, drawn the way Brooks drew his.

Sensors on the left, the layers in priority order (highest at the top), each layer's
output wire running right to the motors. A suppressor is a circle marked ``S`` on the wire
it acts on, an inhibitor a circle marked ``I``, each with its ``hold_s`` and a line from the
layer whose activity works it. Commitment (``min_hold_s``, ``cooldown_s``, ``preempts``) is
noted under the layer's name. PNG or SVG, by the output's suffix; drawn headless.

>>> draw_network(load_robot("examples/05_brooks_network/brooks.yaml"), "net.svg")  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

from subsume.outputs import PNG_OR_SVG, FileOutput
from subsume.schema.robot import RobotConfig

__all__ = ["draw_network"]

_BOX_W, _BOX_H, _ROW = 2.2, 0.7, 1.2
_X_SENSOR, _X_LAYER, _X_MOTOR = 0.0, 3.0, 9.0


def _commitment(min_hold_s: float, cooldown_s: float, preempts: bool) -> str:
    parts = []
    if min_hold_s:
        parts.append(f"holds {min_hold_s:g} s")
    if cooldown_s:
        parts.append(f"cooldown {cooldown_s:g} s")
    if preempts:
        parts.append("preempts")
    return ", ".join(parts)


def draw_network(config: RobotConfig, out_path: str | Path | FileOutput, *, dpi: int = 100) -> int:
    """Draw ``config``'s network to ``out_path``; returns how many wires it has."""
    target = FileOutput.of(out_path, what="the drawing", formats=PNG_OR_SVG, kind="image")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.backends.backend_svg import FigureCanvasSVG
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, FancyBboxPatch

    layers = sorted(
        (b for b in config.behaviours if b.enabled), key=lambda b: b.priority, reverse=True
    )
    n = len(layers)
    y_of = {b.name: (n - 1 - i) * _ROW for i, b in enumerate(layers)}
    signals = list(dict.fromkeys(sig for b in layers for sig in b.inputs.values()))
    top = (n - 1) * _ROW
    step = top / max(len(signals) - 1, 1)
    y_sig = {s: (top - i * step if len(signals) > 1 else top / 2) for i, s in enumerate(signals)}

    fig = Figure(figsize=(10, 1.0 + 0.9 * max(n, len(signals))))
    ax = fig.add_subplot()
    ax.set_axis_off()

    def box(x: float, y: float, text: str, colour: str, w: float = _BOX_W) -> None:
        ax.add_patch(
            FancyBboxPatch(
                (x, y - _BOX_H / 2),
                w,
                _BOX_H,
                boxstyle="round,pad=0.05",
                facecolor=colour,
                edgecolor="black",
            )
        )
        ax.text(x + w / 2, y, text, ha="center", va="center", fontsize=8)

    for sig in signals:
        kind = config.sensors[sig].kind if sig in config.sensors else "signal"
        box(_X_SENSOR, y_sig[sig], f"{sig}\n({kind})", "#e8f0fe", w=1.6)
    for b in layers:
        y = y_of[b.name]
        note = _commitment(b.min_hold_s, b.cooldown_s, b.preempts)
        label = f"{b.name}\n{b.type} · {b.priority}" + (f"\n{note}" if note else "")
        box(_X_LAYER, y, label, "#fff4d6")
        for sig in b.inputs.values():
            ax.annotate(
                "",
                xy=(_X_LAYER, y),
                xytext=(_X_SENSOR + 1.6, y_sig[sig]),
                arrowprops={"arrowstyle": "->", "color": "#7a8aa0", "lw": 0.8},
            )
        ax.annotate(
            "",
            xy=(_X_MOTOR, y),
            xytext=(_X_LAYER + _BOX_W, y),
            arrowprops={"arrowstyle": "->", "color": "black", "lw": 1.2},
        )
    # Nodes on each wire, left to right in the order the file lists them.
    slot: dict[str, int] = {}
    wires = [w for w in config.wires if w.spec.by in y_of and w.spec.of in y_of]
    for wire in wires:
        spec = wire.spec
        k = slot.get(spec.of, 0)
        slot[spec.of] = k + 1
        x = _X_LAYER + _BOX_W + 1.4 + 1.3 * k
        y = y_of[spec.of]
        mark, colour = ("S", "#d94841") if wire.kind == "suppress" else ("I", "#3b6fb6")
        ax.add_patch(Circle((x, y), 0.28, facecolor="white", edgecolor=colour, lw=1.6, zorder=3))
        ax.text(x, y, mark, ha="center", va="center", fontsize=10, color=colour, zorder=4)
        if spec.hold_s:
            ax.text(x, y - 0.45, f"{spec.hold_s:g} s", ha="center", va="top", fontsize=7)
        src_y = y_of[spec.by]
        tap = _X_LAYER + _BOX_W + 0.5 + 0.25 * k
        ax.plot(
            [tap, tap, x],
            [src_y, y + (0.3 if src_y > y else -0.3), y + (0.3 if src_y > y else -0.3)],
            color=colour,
            lw=1.0,
        )
        ax.annotate(
            "",
            xy=(x, y + (0.28 if src_y > y else -0.28)),
            xytext=(x, y + (0.3 if src_y > y else -0.3)),
            arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.0},
        )
    box(_X_MOTOR, top / 2, "motors\n(higher priority wins)", "#e6f4ea", w=1.8)
    ax.set_xlim(-0.3, _X_MOTOR + 2.1)
    ax.set_ylim(-0.9, top + 0.9)
    ax.set_title(f"{config.robot}: layers by priority, wires as S (suppress) and I (inhibit)")
    fig.tight_layout()
    canvas = FigureCanvasSVG(fig) if target.format == "svg" else FigureCanvasAgg(fig)
    with target.writing() as tmp:
        canvas.print_figure(str(tmp), dpi=dpi, format=target.format)
    return len(wires)
