"""Wired arbitration: priorities plus Brooks' suppressor and inhibitor nodes, and commitment.

Chosen at build time only for a robot file that declares ``wires:`` or a commitment field
(``min_hold_s``, ``cooldown_s``, ``preempts``); every other robot runs the plain
:class:`~subsume.core.arbiter.PriorityArbiter`.

Each layer has a *slot* at its priority. At each iteration the slots are read from high to
low:

- a slot whose layer is **inhibited** (an ``inhibit`` wire's ``by`` proposes, or released
  less than ``hold_s`` ago) carries nothing: control falls to the next slot down;
- a slot whose layer is **suppressed** (a ``suppress`` wire's ``by`` proposes, or released
  less than ``hold_s`` ago) carries the suppressor's command instead of its own: the live
  proposal, or the last one it made while the hold lasts;
- otherwise the slot carries its own layer's proposal, if any.

The first slot carrying a command wins, unless the layer in control is **committed**: it
won less than its ``min_hold_s`` ago and still wants control, and then only a layer with
``preempts: true`` above it may take over. A layer that lost control cannot win again for
its ``cooldown_s``.

Times come from :meth:`WiredArbiter.pick`'s ``now`` and from the moments proposals change,
which the run reports through :meth:`WiredArbiter.changed`, so a hold lasts exactly
``hold_s`` of (virtual) time after the release, whenever iterations fall.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from subsume.core.behaviour import Behaviour, Command
from subsume.core.motor import Drive
from subsume.schema.robot import RobotConfig

__all__ = ["Output", "WireTimer", "WiredArbiter"]

#: Times are sums of float periods: allow this much rounding when a hold or commitment ends.
EPS_S = 1e-9


class Output:
    """The command on one layer's output wire, as motor control sees it (a
    :class:`~subsume.core.motor.Drive`, not a behaviour).

    It carries the layer's live proposal or the one a suppressor still holds; one object per
    layer, so motor control's duty rules count a win across a live-to-held hand-over.
    """

    __slots__ = ("_powers", "name", "proposal", "source")

    def __init__(self, source: Behaviour) -> None:
        self.name = source.name
        self.source = source
        self.proposal: Command | None = None
        self._powers: tuple[float, float] = (0.0, 0.0)

    @property
    def powers(self) -> tuple[float, float]:
        """The (left, right) powers of the command carried."""
        return self._powers

    def carry(self, command: Command, powers: tuple[float, float]) -> None:
        self.proposal = command
        self._powers = powers


@dataclass(frozen=True)
class _Node:
    by: Behaviour
    hold_s: float


@dataclass(frozen=True, slots=True)
class WireTimer:
    """One wire at an instant, as :meth:`WiredArbiter.wire_timers` reads it."""

    kind: str  # "suppress" or "inhibit"
    by: str
    of: str
    hold_s: float
    #: True while the wire acts: ``by`` proposes, or its hold after a release lasts.
    active: bool
    #: Seconds of the hold still to run after ``by`` released (None: ``by`` proposes, or
    #: the wire is idle).
    left_s: float | None


@dataclass(frozen=True)
class _Pick:
    slot: Behaviour
    source: Behaviour
    held: bool


class WiredArbiter:
    """Priority arbitration with suppression, inhibition, commitment and cooldown."""

    notes = True

    def __init__(self, behaviours: Iterable[Behaviour], config: RobotConfig) -> None:
        ordered = sorted(behaviours, key=lambda b: b.priority, reverse=True)
        prios = [b.priority for b in ordered]
        if len(set(prios)) != len(prios):
            raise ValueError("behaviour priorities must be unique")
        self._ordered = ordered
        by_name = {b.name: b for b in ordered}
        self._suppressors: dict[str, list[_Node]] = {}
        self._inhibitors: dict[str, list[_Node]] = {}
        # Every wire that acts on something, in the file's order: for wire_timers().
        self._wires: list[tuple[str, str, _Node]] = []
        for wire in config.wires:
            spec = wire.spec
            by, of = by_name.get(spec.by), by_name.get(spec.of)
            if by is None or of is None:
                continue  # a wire on a disabled layer acts on nothing (the linter says so)
            table = self._suppressors if wire.kind == "suppress" else self._inhibitors
            node = _Node(by, spec.hold_s)
            table.setdefault(of.name, []).append(node)
            self._wires.append((wire.kind, of.name, node))
        for nodes in self._suppressors.values():
            nodes.sort(key=lambda n: n.by.priority, reverse=True)
        cfg = {bc.name: bc for bc in config.behaviours}
        self._min_hold = {b.name: cfg[b.name].min_hold_s for b in ordered if b.name in cfg}
        self._cooldown = {b.name: cfg[b.name].cooldown_s for b in ordered if b.name in cfg}
        self._preempts = {b.name for b in ordered if b.name in cfg and cfg[b.name].preempts}
        self._last: dict[str, tuple[Command, tuple[float, float]]] = {}
        self._released_at: dict[str, float] = {}
        self._cool_until: dict[str, float] = {}
        self._gone: set[str] = set()
        self._outputs = {b.name: Output(b) for b in ordered}
        self._holder: Behaviour | None = None
        self._holder_since = -math.inf
        self._inhibited: list[str] = []
        #: What the latest pick did, for the trace: the slot it entered at, whether the
        #: command was a held one, whether commitment kept it, and the layers inhibited;
        #: None when nobody won.
        self.note: dict[str, Any] | None = None

    @property
    def layers(self) -> tuple[Behaviour, ...]:
        """The behaviours still in arbitration, highest priority first."""
        return tuple(self._ordered)

    def remove(self, behaviour: Behaviour) -> None:
        """Take a failed or finished behaviour out of arbitration; its holds end too."""
        if behaviour in self._ordered:
            self._ordered.remove(behaviour)
        self._gone.add(behaviour.name)

    def source_of(self, drive: Drive) -> Behaviour:
        """The layer whose command ``drive`` carries (the suppressor's, for a held one)."""
        assert isinstance(drive, Output)
        return drive.source

    def changed(self, behaviour: Behaviour, now: float) -> None:
        """Called when ``behaviour``'s proposal changes at ``now``: keeps its last command
        and release time."""
        if behaviour.proposal is None:
            self._released_at[behaviour.name] = now
        else:
            self._last[behaviour.name] = (behaviour.proposal, behaviour.powers)

    def next_deadline(self, now: float) -> float:
        """The soonest time after ``now`` when a hold, a commitment or a cooldown ends.

        With the ``on_change`` trigger the runtime runs an iteration then, so that the end
        of a hold reaches the motors when it happens, not at the next tick.
        """
        ends = [
            self._released_at[n.by.name] + n.hold_s
            for nodes in (*self._suppressors.values(), *self._inhibitors.values())
            for n in nodes
            if n.by.proposal is None and n.by.name in self._released_at
        ]
        if self._holder is not None:
            ends.append(self._holder_since + self._min_hold.get(self._holder.name, 0.0))
        ends.extend(self._cool_until.values())
        return min((t for t in ends if t > now + EPS_S), default=math.inf)

    def wire_timers(self, now: float) -> tuple[WireTimer, ...]:
        """Each wire at ``now``, in the robot file's order: acting or not, and the time its
        hold has left after a release (a read of the state :meth:`pick` uses; nothing
        changes)."""
        timers = []
        for kind, of, node in self._wires:
            active = self._speaking(node, now)
            left = None
            if active and node.by.proposal is None:
                left = self._released_at[node.by.name] + node.hold_s - now
            timers.append(WireTimer(kind, node.by.name, of, node.hold_s, active, left))
        return tuple(timers)

    def _speaking(self, node: _Node, now: float) -> bool:
        by = node.by
        if by.name in self._gone:
            return False
        if by.proposal is not None:
            return True
        released = self._released_at.get(by.name)
        return released is not None and now < released + node.hold_s - EPS_S

    def _cooling(self, b: Behaviour, now: float) -> bool:
        return now < self._cool_until.get(b.name, -math.inf) - EPS_S

    def _candidates(self, now: float) -> list[_Pick]:
        picks: list[_Pick] = []
        inhibitors, suppressors = self._inhibitors, self._suppressors
        self._inhibited = []
        for slot in self._ordered:
            name = slot.name
            if name in inhibitors and any(self._speaking(n, now) for n in inhibitors[name]):
                self._inhibited.append(name)
                continue
            pick: _Pick | None = None
            for node in suppressors.get(name, ()):
                by = node.by
                if self._speaking(node, now) and not self._cooling(by, now):
                    blocked = any(self._speaking(n, now) for n in inhibitors.get(by.name, ()))
                    if not blocked:
                        pick = _Pick(slot, by, held=by.proposal is None)
                        break
            if pick is None and slot.proposal is not None and not self._cooling(slot, now):
                pick = _Pick(slot, slot, held=False)
            if pick is not None:
                picks.append(pick)
        return picks

    def pick(self, now: float) -> Output | None:
        """The output that drives the motors at ``now``, or None."""
        picks = self._candidates(now)
        pick = picks[0] if picks else None
        committed = False
        holder = self._holder
        if (
            holder is not None
            and pick is not None
            and pick.source is not holder
            and now < self._holder_since + self._min_hold.get(holder.name, 0.0) - EPS_S
            # A holder that no longer wants control has no commitment left to keep.
            and any(p.source is holder for p in picks)
        ):
            for p in picks:
                if p.source is holder:
                    pick, committed = p, True
                    break
                if p.source.name in self._preempts:
                    pick = p
                    break
        source = None if pick is None else pick.source
        if source is not holder:
            if holder is not None:
                self._cool_until[holder.name] = now + self._cooldown.get(holder.name, 0.0)
            self._holder, self._holder_since = source, now
        if pick is None:
            self.note = None if not self._inhibited else {"inhibited": self._inhibited}
            return None
        src = pick.source
        out = self._outputs[src.name]
        if src.proposal is not None:
            out.carry(src.proposal, src.powers)
        else:
            out.carry(*self._last[src.name])
        self.note = {"at": pick.slot.name, "held": pick.held, "committed": committed}
        if self._inhibited:
            self.note["inhibited"] = self._inhibited
        return out
