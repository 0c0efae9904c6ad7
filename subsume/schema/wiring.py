"""Wires between layers, Brooks' way: suppression and inhibition with a time constant.

A robot file may list ``wires:`` beside the priorities::

    wires:
      - suppress: {by: avoid, of: runaway, hold_s: 0.5}
      - inhibit: {by: collide, of: forward, hold_s: 0.3}

``suppress``: while ``by`` proposes, and for ``hold_s`` after it releases, its command
replaces the output of ``of`` (it enters the stack at ``of``'s priority). ``inhibit``:
``by``'s activity blocks ``of``'s output without replacing it, so control falls to the
next layer down. With no wires and no commitment fields, arbitration is strict priority.

>>> WireConfig.model_validate({"inhibit": {"by": "a", "of": "b"}}).kind
'inhibit'
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Annotated, Any, Literal

from pydantic import Field, SerializerFunctionWrapHandler, model_serializer, model_validator

from subsume.schema.base import StrictModel

__all__ = ["WireConfig", "WireSpec", "wire_problems"]

Loc = tuple[str | int, ...]
_Name = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]


class WireSpec(StrictModel):
    """One suppressor or inhibitor node: ``by``'s activity acts on ``of``'s output."""

    by: _Name = Field(description="the behaviour whose activity acts on the wire")
    of: _Name = Field(description="the behaviour whose output is suppressed or inhibited")
    hold_s: float = Field(
        0.0, ge=0, description="how long the node keeps acting after 'by' releases, seconds"
    )


class WireConfig(StrictModel):
    """An entry of ``wires:``: exactly one of ``suppress`` or ``inhibit``."""

    suppress: WireSpec | None = None
    inhibit: WireSpec | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> WireConfig:
        if (self.suppress is None) == (self.inhibit is None):
            raise ValueError("a wire is either 'suppress: {by, of}' or 'inhibit: {by, of}'")
        return self

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        return {k: v for k, v in handler(self).items() if v is not None}

    @property
    def kind(self) -> Literal["suppress", "inhibit"]:
        return "suppress" if self.suppress is not None else "inhibit"

    @property
    def spec(self) -> WireSpec:
        spec = self.suppress if self.suppress is not None else self.inhibit
        assert spec is not None  # the validator guarantees one
        return spec


def wire_problems(wires: Sequence[WireConfig], layers: Mapping[str, int]) -> list[tuple[Loc, str]]:
    """Unknown names, self-wires, duplicates and cycles, each with its field path.

    ``layers`` maps every behaviour name to its priority. A cycle (``a`` acts on ``b`` and
    ``b``, directly or through others, on ``a``) has no meaning as a network of nodes.
    """
    problems: list[tuple[Loc, str]] = []
    known = ", ".join(sorted(layers)) or "none"
    edges: dict[str, list[str]] = {}
    seen: set[tuple[str, str, str]] = set()
    for j, wire in enumerate(wires):
        kind, spec = wire.kind, wire.spec
        here: Loc = ("wires", j, kind)
        bad = False
        for end in ("by", "of"):
            name = getattr(spec, end)
            if name not in layers:
                problems.append(
                    ((*here, end), f"no behaviour named '{name}' (behaviours: {known})")
                )
                bad = True
        if bad:
            continue
        if spec.by == spec.of:
            problems.append(((*here, "of"), f"'{spec.by}' cannot {kind} itself"))
            continue
        key = (kind, spec.by, spec.of)
        if key in seen:
            problems.append((here, f"'{spec.by}' already has a {kind} wire on '{spec.of}'"))
            continue
        seen.add(key)
        if _reaches(edges, spec.of, spec.by):
            problems.append(
                (
                    (*here, "of"),
                    f"this wire closes a cycle ('{spec.of}' already acts on '{spec.by}'"
                    " through wires); wires must not loop",
                )
            )
            continue
        edges.setdefault(spec.by, []).append(spec.of)
    return problems


def _reaches(edges: Mapping[str, list[str]], start: str, goal: str) -> bool:
    stack, seen = [start], {start}
    while stack:
        node = stack.pop()
        if node == goal:
            return True
        for nxt in edges.get(node, ()):
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return False
