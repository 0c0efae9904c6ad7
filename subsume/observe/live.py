"""A live terminal view of a running robot, with rich: ``subsume run ... --live``.

Sensor bars, every behaviour's state (proposing, silent, failed), the winner, the motor
powers and, on hardware, the link state, redrawn a few times a second of wall time.

:class:`LiveView` is an observer of the run::

    view = LiveView(duration_s=120.0)
    try:
        Session("robots/robot4.yaml", realtime=True, observers=[view]).run_sync()
    finally:
        view.close()

:func:`snapshot` takes what the view shows from a runtime, and :func:`render_live` turns a
:class:`LiveSnapshot` into a rich renderable, so both can be tested without a terminal.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from subsume.core.behaviour import BehaviourState
from subsume.core.motor import MotorState
from subsume.core.observer import Observer, RunView

if TYPE_CHECKING:
    from rich.console import Console, RenderableType
    from rich.live import Live


__all__ = [
    "BehaviourLine",
    "LiveSnapshot",
    "LiveView",
    "SensorLine",
    "render_live",
    "snapshot",
]

log = logging.getLogger("subsume.live")

#: Default redraws per second of wall time.
REFRESH_HZ = 5.0
#: Width of a bar, in characters.
BAR = 24
#: Events listed at the bottom.
RECENT_EVENTS = 4


@dataclass(frozen=True)
class SensorLine:
    """One sensor signal: its readings, the range its bars span, and whether it is stale."""

    name: str
    kind: str
    values: tuple[float, ...]
    low: float
    high: float
    stale: bool = False
    #: Each reading as every view prints it (its kind's :meth:`SensorView.element_text`).
    texts: tuple[str, ...] = ()


@dataclass(frozen=True)
class BehaviourLine:
    """One layer: ``state`` is ``proposing``, ``silent``, ``failed``, ``done`` or ``idle``."""

    name: str
    priority: int
    state: str
    proposal: str | None
    winner: bool
    wins: int = 0
    failure: str | None = None


@dataclass(frozen=True)
class LiveSnapshot:
    """Everything the live view shows at one control iteration."""

    robot: str
    t: float
    iteration: int
    behaviours: tuple[BehaviourLine, ...]
    sensors: tuple[SensorLine, ...]
    winner: str | None
    move: str
    left: float
    right: float
    gated: bool
    #: ``up``, ``stale`` or ``down`` on the serial backend; None elsewhere.
    link: str | None = None
    duration_s: float | None = None
    backend: str = ""
    events: tuple[str, ...] = field(default_factory=tuple)


def _proposal_text(proposal: Any) -> str | None:
    if proposal is None:
        return None
    if isinstance(proposal, str):
        return proposal
    try:
        return f"[{float(proposal[0]):.2f}, {float(proposal[1]):.2f}]"
    except (TypeError, ValueError, IndexError):
        return str(proposal)


def _reading(value: Any) -> float:
    """One element as a number the bars can draw: NaN (no bar, shown ``-``) for None or
    anything not a number, as a plug-in sensor may read (a beacon out of view reads None)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def snapshot(
    runtime: RunView, state: MotorState, *, duration_s: float | None = None
) -> LiveSnapshot:
    """What the view shows, taken from a runtime after its iteration ``state``."""
    bus = runtime.bus
    now = bus["motor"].stamp if "motor" in bus else 0.0
    if not math.isfinite(now):
        now = 0.0
    behaviours = []
    for b in sorted(runtime.behaviours, key=lambda b: b.priority, reverse=True):
        if b.state is BehaviourState.FAILED:
            shown = "failed"
        elif b.state is BehaviourState.DONE:
            shown = "done"
        elif b.proposal is not None:
            shown = "proposing"
        elif b.state is BehaviourState.IDLE:
            shown = "idle"
        else:
            shown = "silent"
        behaviours.append(
            BehaviourLine(
                name=b.name,
                priority=b.priority,
                state=shown,
                proposal=_proposal_text(b.proposal),
                winner=b.name == state.winner,
                wins=runtime.wins.get(b.name, 0),
                failure=b.failure,
            )
        )
    sensors = []
    for name, cfg in runtime.config.sensors.items():
        if name not in bus:
            continue
        signal = bus[name]
        value = signal.value
        values = (
            tuple(_reading(v) for v in value)
            if isinstance(value, tuple | list)
            else (_reading(value),)
        )
        view = cfg.view(runtime.config.body.radius_m)
        low, high = view.bar if view.bar is not None else (0.0, 0.0)  # (0, 0): no bar
        stale = signal.updates > 0 and signal.is_stale(now)
        texts = tuple(view.element_text(v) for v in values)
        sensors.append(SensorLine(name, cfg.kind, values, low, high, stale, texts))
    link = str(bus["link"].value) if "link" in bus else None
    events = tuple(
        f"{e.time_s:.2f} s {e.kind}"
        + (" (" + ", ".join(f"{k} {v}" for k, v in e.data.items()) + ")" if e.data else "")
        for e in list(runtime.recent_events)[-RECENT_EVENTS:]
    )
    return LiveSnapshot(
        robot=runtime.config.robot,
        t=now,
        iteration=state.iteration,
        behaviours=tuple(behaviours),
        sensors=tuple(sensors),
        winner=state.winner,
        move=state.move,
        left=state.left,
        right=state.right,
        gated=state.gated,
        link=link,
        duration_s=duration_s,
        backend=runtime.backend.kind,
        events=events,
    )


def _bar(value: float, low: float, high: float, width: int = BAR) -> str:
    """``█`` for the part of [low, high] up to ``value``, ``·`` for the rest."""
    if not math.isfinite(value) or high <= low:
        return " " * width
    frac = min(max((value - low) / (high - low), 0.0), 1.0)
    n = round(frac * width)
    return "█" * n + "·" * (width - n)


def _power_bar(power: float, width: int = BAR) -> str:
    """A bar centred on zero: left of ``|`` for reverse, right for forward."""
    half = width // 2
    n = round(min(abs(power), 1.0) * half) if math.isfinite(power) else 0
    if power < 0:
        return "·" * (half - n) + "█" * n + "|" + "·" * half
    return "·" * half + "|" + "█" * n + "·" * (half - n)


def render_live(snap: LiveSnapshot) -> RenderableType:
    """The live view of ``snap`` as a rich renderable (a group of tables)."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    from subsume.observe.trace_data import behaviour_colours

    colours = behaviour_colours([b.name for b in snap.behaviours])
    title = Text()
    title.append(f"{snap.robot}", style="bold")
    clock = f"t {snap.t:8.2f} s"
    if snap.duration_s:
        clock += f" / {snap.duration_s:g} s"
    title.append(f"  {clock}  iteration {snap.iteration}")
    if snap.backend:
        title.append(f"  backend {snap.backend}")
    if snap.link is not None:
        style = {"up": "green", "stale": "yellow", "down": "bold red"}.get(snap.link, "")
        title.append("  link ")
        title.append(snap.link, style=style)

    layers = Table(box=None, pad_edge=False, show_edge=False, expand=False)
    layers.add_column("", width=1)
    layers.add_column("prio", justify="right")
    layers.add_column("behaviour")
    layers.add_column("state")
    layers.add_column("proposal")
    layers.add_column("won", justify="right")
    total = max(snap.iteration, 1)
    for b in snap.behaviours:
        colour = colours[b.name]
        style = f"bold {colour}" if b.winner else ""
        state_style = {"proposing": "", "silent": "dim", "failed": "bold red"}.get(b.state, "dim")
        proposal = b.proposal or "-"
        if b.state == "failed" and b.failure:
            proposal = b.failure[:40]
        layers.add_row(
            Text(">" if b.winner else "", style=style),
            str(b.priority),
            Text(b.name, style=style or colour),
            Text(b.state + (" WINS" if b.winner else ""), style=style or state_style),
            Text(proposal, style=style),
            f"{b.wins * 100 / total:.0f}%",
        )

    sensors = Table(box=None, pad_edge=False, show_edge=False, expand=False)
    sensors.add_column("sensor")
    sensors.add_column("bar")
    sensors.add_column("value", justify="right")
    for s in snap.sensors:
        for j, v in enumerate(s.values):
            label = f"{s.name}[{j}]" if len(s.values) > 1 else s.name
            if s.stale:
                label += " (stale)"
            shown = s.texts[j] if j < len(s.texts) else f"{v:.3f}"
            bar = _bar(v, s.low, s.high) if s.high > s.low else ""
            sensors.add_row(label, Text(bar, style="cyan"), shown)

    winner_colour = colours.get(snap.winner or "none", "")
    motor = Table(box=None, pad_edge=False, show_edge=False, expand=False)
    motor.add_column("motor")
    motor.add_column("bar")
    motor.add_column("power", justify="right")
    for side, power in (("left", snap.left), ("right", snap.right)):
        motor.add_row(side, Text(_power_bar(power), style=winner_colour), f"{power:+.2f}")
    head = Text("winner: ")
    head.append(snap.winner or "nobody (motors stop)", style=f"bold {winner_colour}")
    head.append(f"  move {snap.move}")
    head.append(f"  motors [{snap.left:.2f}, {snap.right:.2f}]")
    if snap.gated:
        head.append("  gated: motors off", style="yellow")

    parts: list[RenderableType] = [title, head, Text(""), layers, Text(""), sensors, motor]
    if snap.events:
        parts.append(Text(""))
        parts.append(Text("recent events:", style="dim"))
        parts.extend(Text(f"  {event}", style="dim") for event in snap.events)
    return Group(*parts)


class LiveView(Observer):
    """A rich ``Live`` display: an observer of the run (or fed by :meth:`update` from an
    ``on_iteration`` hook).

    Redraws at most ``refresh_hz`` times a second of wall time (``clock``), on ``console``
    (default: a console on stderr, so that ``--json`` output on stdout stays clean).
    :meth:`close` draws the last state (if a redraw was skipped) and stops the display.
    A view that fails logs why once and turns itself off (:attr:`failure`); the run goes on.
    """

    def __init__(
        self,
        *,
        duration_s: float | None = None,
        console: Console | None = None,
        refresh_hz: float = REFRESH_HZ,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        from rich.console import Console
        from rich.live import Live

        self.duration_s = duration_s
        self.console = console if console is not None else Console(stderr=True)
        self.interval_s = 1.0 / refresh_hz
        self.clock = clock
        self.renders = 0
        self._last = -math.inf
        self._latest: LiveSnapshot | None = None
        #: The latest iteration not drawn yet (a redraw skipped), as it was then.
        self._pending: LiveSnapshot | None = None
        self._live: Live | None = None
        self._live_type = Live
        self._run: RunView | None = None
        #: Why the view turned itself off, or None while it works.
        self.failure: str | None = None

    def start(self, run: RunView) -> None:
        self._run = run

    def iteration(self, now: float, state: MotorState) -> None:
        assert self._run is not None
        self.update(self._run, state)

    def update(self, runtime: RunView, state: MotorState) -> None:
        """Called after every control iteration; redraws when the interval has passed."""
        if self.failure is not None:
            return
        try:
            self._update(runtime, state)
        except Exception as exc:  # a view is a watcher: its bug must not end the robot's run
            self._off(exc)

    def _off(self, exc: Exception) -> None:
        self.failure = f"{type(exc).__name__}: {exc}"
        self._pending = None
        live, self._live = self._live, None
        if live is not None:
            # Already failing: the warning below says why, a second error would say less.
            with contextlib.suppress(Exception):
                live.stop()
        log.warning("the live view failed (%s); the run goes on without it", self.failure)

    def _update(self, runtime: RunView, state: MotorState) -> None:
        now = self.clock()
        if now - self._last < self.interval_s - 1e-3:  # 1 ms of slack for a clock's jitter
            # Taken now, not when close() draws it: by then the run has stopped and every
            # layer has released (a layer that always proposes would show as silent). The
            # view runs on the wall clock (--live implies --realtime): 20 small snapshots a
            # second cost nothing worth saving.
            self._pending = snapshot(runtime, state, duration_s=self.duration_s)
            return
        self._last = now
        self._pending = None
        self._latest = snapshot(runtime, state, duration_s=self.duration_s)
        self._draw(self._latest)

    def _draw(self, snap: LiveSnapshot) -> None:
        renderable = render_live(snap)
        if self._live is None:
            self._live = self._live_type(
                renderable,
                console=self.console,
                auto_refresh=False,
                transient=False,
                redirect_stdout=False,
                redirect_stderr=False,
            )
            self._live.start()
        else:
            self._live.update(renderable, refresh=True)
        self.renders += 1

    def close(self) -> None:
        """Draw the last state, stop the display and leave it on screen. Safe to call twice."""
        if self._pending is not None and self.failure is None:
            self._latest, self._pending = self._pending, None
            try:
                self._draw(self._latest)
            except Exception as exc:  # the run is over; its summary must still print
                self._off(exc)
                return
        if self._live is not None:
            self._live.stop()
            self._live = None
