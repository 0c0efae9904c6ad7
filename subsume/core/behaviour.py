"""The :class:`Behaviour` base class: one layer of a subsumption stack.

A behaviour implements one coroutine, :meth:`Behaviour.run`. The runtime starts it as its
own asyncio task, and it runs for the whole episode whether or not it is in control
(suppressed layers keep running; only their output is gated). It expresses what it wants
with :meth:`Behaviour.propose` and stops wanting it with :meth:`Behaviour.release`.

>>> class Cruise(Behaviour):
...     async def run(self) -> None:
...         self.propose("forward")
"""

from __future__ import annotations

import enum
import hashlib
import math
import random
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, get_args, get_origin

from pydantic import BaseModel
from typing_extensions import TypeVar

from subsume.core.signals import Signal
from subsume.errors import SubsumeError
from subsume.schema.base import StrictModel

__all__ = [
    "DISTANCES",
    "Behaviour",
    "BehaviourState",
    "CommandError",
    "Inputs",
    "Moment",
    "NoParams",
    "SignalInfo",
    "derive_rng",
    "expect_indices",
    "expect_kind",
    "expect_unit",
]

Command = str | tuple[float, float]
#: Keys of a trace event record that event data may not overwrite.
RESERVED_EVENT_KEYS = frozenset({"type", "t", "kind", "behaviour"})


@dataclass(frozen=True)
class SignalInfo:
    """What a behaviour's input slot is bound to, for configuration checks."""

    #: The signal's name in the robot file.
    name: str
    #: A sensor kind (``light``, ``rangefinder``, ``sonar``, ``line``, ...), ``motor``
    #: or ``link``.
    kind: str
    #: Readings per value (sensor ``count``), 1 for scalar signals.
    count: int = 1
    #: The unit the sensor's readings are in (its view's ``unit``: ``m`` for a rangefinder
    #: or a sonar), ``""`` for none or a signal that is not a sensor.
    unit: str = ""


def expect_kind(
    slot: str, inputs: Mapping[str, SignalInfo], *kinds: str
) -> list[tuple[tuple[str | int, ...], str]]:
    """A problem when the signal bound to ``slot`` is not of one of ``kinds``."""
    info = inputs.get(slot)
    if info is None or info.kind in kinds:
        return []
    want = " or ".join(kinds)
    return [(("inputs", slot), f"'{info.name}' is a {info.kind} signal; this slot needs {want}")]


#: What a slot that measures distances asks for (:func:`expect_unit`).
DISTANCES = "distances in metres (a rangefinder, a sonar or any kind read in m)"


def expect_unit(
    slot: str, inputs: Mapping[str, SignalInfo], unit: str, what: str
) -> list[tuple[tuple[str | int, ...], str]]:
    """A problem when the signal bound to ``slot`` is not read in ``unit``.

    For a slot that needs a quantity, not a kind: any sensor kind, shipped or plug-in, whose
    readings are in ``unit`` fits it.

    >>> expect_unit("range", {"range": SignalInfo("eyes", "light")}, "m", DISTANCES)[0][1]
    "'eyes' is a light signal; this slot needs distances in metres (a rangefinder, a sonar or any kind read in m)"
    """  # noqa: E501 - a doctest's output is one line
    info = inputs.get(slot)
    if info is None or info.unit == unit:
        return []
    return [(("inputs", slot), f"'{info.name}' is a {info.kind} signal; this slot needs {what}")]


def expect_indices(
    slot: str,
    inputs: Mapping[str, SignalInfo],
    indices: Iterable[tuple[tuple[str | int, ...], int]],
    noun: str,
) -> list[tuple[tuple[str | int, ...], str]]:
    """A problem for each ``(field path, index)`` that the signal bound to ``slot`` lacks."""
    info = inputs.get(slot)
    if info is None:
        return []
    return [
        (loc, f"sensor index {index} is out of range for {info.count} {noun}")
        for loc, index in indices
        if not 0 <= index < info.count
    ]


@dataclass(frozen=True)
class Moment:
    """What :meth:`Behaviour.explain` is told about one control iteration of a recorded run."""

    #: Seconds from the start of the run.
    t: float
    #: The behaviour's proposal at that iteration (a move name or powers), or None.
    proposal: Command | None
    #: Each bound input slot's value at that iteration (slots whose signal was not recorded,
    #: such as ``motor``, are missing).
    inputs: Mapping[str, Any]
    #: The behaviour's own events up to then, oldest first, as ``(t, kind, data)``.
    events: tuple[tuple[float, str, Mapping[str, Any]], ...] = ()


class NoParams(StrictModel):
    """Params of a behaviour type that takes none."""


class BehaviourState(enum.Enum):
    """Where a behaviour is in its life."""

    #: Built, its task not started yet.
    IDLE = "idle"
    #: Its task is running (whether it is proposing or not).
    RUNNING = "running"
    #: Its coroutine returned; it no longer takes part in arbitration.
    DONE = "done"
    #: It raised or proposed a malformed command; it left arbitration, the others go on.
    FAILED = "failed"


class CommandError(SubsumeError):
    """A behaviour proposed something motor control cannot execute."""


class Inputs(Mapping[str, Signal[Any]]):
    """The signals bound to a behaviour's input slots, by slot name (also as attributes)."""

    def __init__(self, signals: Mapping[str, Signal[Any]]) -> None:
        self._signals = dict(signals)

    def __getattr__(self, slot: str) -> Signal[Any]:
        try:
            return self._signals[slot]
        except KeyError:
            raise AttributeError(f"no input bound to slot '{slot}'") from None

    def __getitem__(self, slot: str) -> Signal[Any]:
        return self._signals[slot]

    def __iter__(self) -> Iterator[str]:
        return iter(self._signals)

    def __len__(self) -> int:
        return len(self._signals)


def derive_rng(seed: int, name: str) -> random.Random:
    """A generator that depends only on the run seed and a stable name."""
    digest = hashlib.sha256(f"{seed}:{name}".encode()).digest()
    return random.Random(int.from_bytes(digest[:8], "little"))


P = TypeVar("P", bound=BaseModel, default=BaseModel)


class Behaviour(Generic[P]):
    """Base of every behaviour type, generic over its params model.

    Subclasses name their params model as the type argument (``Behaviour[SeekParams]``: then
    ``self.params`` is a ``SeekParams``, and ``Params`` is set from it), say which input slots
    they need bound (``INPUTS``) and implement :meth:`run`. Hooks :meth:`setup` and
    :meth:`teardown` run before and after it.
    """

    #: The pydantic model of this type's ``params``.
    Params: ClassVar[type[BaseModel]] = NoParams
    #: Input slots that must be bound in the robot file.
    INPUTS: ClassVar[tuple[str, ...]] = ()
    #: Input slots that may be bound.
    OPTIONAL_INPUTS: ClassVar[tuple[str, ...]] = ()
    #: Names of ``Params`` fields that hold move names (a name, or a list/dict of names);
    #: the configuration checks each against the robot's moves.
    MOVE_FIELDS: ClassVar[tuple[str, ...]] = ()
    #: Names of ``Params`` fields that hold a path relative to the robot file (a policy's
    #: file); loading the file makes each absolute, so the run finds it from any folder.
    FILE_PARAMS: ClassVar[tuple[str, ...]] = ()
    #: True for types that want control all the time (a random walk): the linter warns when
    #: such a layer sits above others, since nothing below it could ever win.
    ALWAYS_ACTIVE: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "Params" in cls.__dict__:
            return
        for base in getattr(cls, "__orig_bases__", ()):
            args = get_args(base)
            if get_origin(base) is Behaviour and args and isinstance(args[0], type):
                if issubclass(args[0], BaseModel):
                    cls.Params = args[0]
                break

    def __init__(
        self,
        name: str,
        params: P,
        inputs: Inputs,
        rng: random.Random,
        moves: Mapping[str, tuple[float, float]],
        priority: int = 0,
    ) -> None:
        self.name = name
        self.params = params
        self.inputs = inputs
        self.rng = rng
        self.priority = priority
        self.state = BehaviourState.IDLE
        #: The current proposal (a move name or powers), or None when not asking for control.
        self.proposal: Command | None = None
        self._powers: tuple[float, float] = (0.0, 0.0)
        #: Why the behaviour failed, when it did.
        self.failure: str | None = None
        self._moves = moves
        self._emit: Callable[[str, dict[str, Any]], None] | None = None
        #: Told when the proposal changes; set by the runtime only for wired arbitration or
        #: the ``on_change`` trigger, so a strict-priority robot pays one None test.
        self._changed: Callable[[Behaviour[Any]], None] | None = None

    async def run(self) -> None:
        """The behaviour itself: read inputs, propose, sleep, release — for the whole run."""
        raise NotImplementedError

    def setup(self) -> None:
        """Called once before :meth:`run` starts."""

    def teardown(self) -> None:
        """Called once after :meth:`run` ends, however it ends."""

    def propose(self, command: Command) -> None:
        """Ask for control with a named move (``"forward"``) or ``(left, right)`` powers.

        The proposal stands until the next :meth:`propose` or :meth:`release`.
        """
        if isinstance(command, str):
            powers = self._moves.get(command)
            if powers is None:
                known = ", ".join(sorted(self._moves))
                raise CommandError(
                    f"behaviour '{self.name}' proposed unknown move '{command}' (moves: {known})"
                )
        else:
            powers = _check_powers(self.name, command)
        changed = self._changed
        if changed is not None and command != self.proposal:
            self.proposal = command
            self._powers = powers
            changed(self)
            return
        self.proposal = command
        self._powers = powers

    def release(self) -> None:
        """Stop asking for control; the next layer down may take over."""
        changed = self._changed
        if changed is not None and self.proposal is not None:
            self.proposal = None
            changed(self)
            return
        self.proposal = None

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        """Problems with how this type's inputs are bound, as ``(field path, message)``.

        Called by ``subsume check`` and before a run with the kind and size of the signal
        bound to each slot; paths are relative to the behaviour's entry (``("params",
        "moves")``). Override to reject, say, a light input bound to a rangefinder.
        """
        return []

    @classmethod
    def explain(cls, params: P, moment: Moment) -> str:
        """One sentence on why a behaviour of this type with ``params`` proposes what it does
        (or nothing) at ``moment``; ``subsume explain`` shows it beside the layer. Override to
        say more than nothing; read thresholds from ``params``, never from defaults."""
        return ""

    def emit(self, kind: str, **data: Any) -> None:
        """Record an event in the run (``self.emit("stuck", repeat=True)``)."""
        reserved = RESERVED_EVENT_KEYS.intersection(data)
        if reserved:
            raise ValueError(f"event data may not use the keys {sorted(reserved)}")
        if self._emit is not None:
            self._emit(kind, {"behaviour": self.name, **data})

    @property
    def powers(self) -> tuple[float, float]:
        """The (left, right) powers of the current proposal, checked by :meth:`propose`."""
        return self._powers

    @property
    def active(self) -> bool:
        """True while the behaviour has a proposal standing."""
        return self.proposal is not None


def _check_powers(name: str, command: object) -> tuple[float, float]:
    ok = (
        isinstance(command, tuple)
        and len(command) == 2
        and all(isinstance(p, int | float) and not isinstance(p, bool) for p in command)
    )
    if ok:
        left, right = float(command[0]), float(command[1])  # type: ignore[index]
        if math.isfinite(left) and math.isfinite(right) and -1 <= left <= 1 and -1 <= right <= 1:
            return (left, right)
    raise CommandError(
        f"behaviour '{name}' proposed {command!r}: a command is a move name or "
        "(left, right) powers within [-1, 1]"
    )
