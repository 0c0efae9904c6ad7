"""The wired arbiter's pick, asked directly at instants the test chooses: which layer drives,
with which command, and what its note says."""

from __future__ import annotations

import random
from typing import Any

from conftest import MOVES, make_config

from subsume.core.behaviour import Behaviour, Inputs, NoParams
from subsume.core.wires import WiredArbiter
from subsume.schema.robot import RobotConfig


def layer(name: str, priority: int, **fields: Any) -> dict[str, Any]:
    return {"name": name, "type": "t_scripted", "priority": priority, **fields}


def arbiter(
    layers: list[dict[str, Any]], wires: list[dict[str, Any]], *, extra: tuple[str, ...] = ()
) -> tuple[WiredArbiter, dict[str, Behaviour]]:
    data = make_config(layers).model_dump(mode="json")
    data["wires"] = wires
    config = RobotConfig.model_validate(data)
    made = {
        b.name: Behaviour(b.name, NoParams(), Inputs({}), random.Random(0), MOVES, b.priority)
        for b in config.behaviours
        if b.enabled
    }
    for k, name in enumerate(extra):  # layers the robot file does not name, at the bottom
        made[name] = Behaviour(name, NoParams(), Inputs({}), random.Random(0), MOVES, 1 + k)
    return WiredArbiter(made.values(), config), made


def say(arb: WiredArbiter, b: Behaviour, move: str | None, now: float) -> None:
    """What the runtime does when a proposal changes: propose or release, then tell."""
    if move is None:
        b.release()
    else:
        b.propose(move)
    arb.changed(b, now)


def test_of_two_suppressors_of_one_layer_the_higher_one_enters_there() -> None:
    arb, b = arbiter(
        [layer("cruise", 20), layer("avoid", 5), layer("dodge", 3)],
        [
            {"suppress": {"by": "dodge", "of": "cruise"}},
            {"suppress": {"by": "avoid", "of": "cruise"}},
        ],
    )
    say(arb, b["cruise"], "forward", 0.0)
    say(arb, b["dodge"], "spin_right", 0.0)
    say(arb, b["avoid"], "spin_left", 0.0)
    out = arb.pick(0.05)
    assert out is not None and (out.name, out.proposal) == ("avoid", "spin_left")
    assert arb.note == {"at": "cruise", "held": False, "committed": False}
    say(arb, b["avoid"], None, 0.1)  # no hold: the other suppressor takes its place
    out = arb.pick(0.15)
    assert out is not None and (out.name, out.proposal) == ("dodge", "spin_right")


def test_a_held_suppressor_carries_its_last_move_and_says_it_is_held() -> None:
    arb, b = arbiter(
        [layer("cruise", 20), layer("avoid", 5)],
        [{"suppress": {"by": "avoid", "of": "cruise", "hold_s": 0.5}}],
    )
    say(arb, b["cruise"], "forward", 0.0)
    say(arb, b["avoid"], "spin_left", 1.0)
    say(arb, b["avoid"], None, 2.0)
    out = arb.pick(2.2)
    assert out is not None
    assert (out.name, out.proposal, out.powers) == ("avoid", "spin_left", MOVES["spin_left"])
    assert arb.note == {"at": "cruise", "held": True, "committed": False}
    out = arb.pick(2.6)  # the hold is over
    assert out is not None and (out.name, out.proposal) == ("cruise", "forward")


def test_when_nobody_wins_the_note_names_the_layers_inhibited() -> None:
    arb, b = arbiter(
        [layer("cruise", 20), layer("halt", 5)],
        [{"inhibit": {"by": "halt", "of": "cruise", "hold_s": 1.0}}],
    )
    assert arb.pick(0.0) is None and arb.note is None  # nobody proposes, nothing inhibited
    say(arb, b["cruise"], "forward", 0.0)
    say(arb, b["halt"], "forward", 0.0)
    say(arb, b["halt"], None, 0.5)  # released, but its inhibition holds until 1.5 s
    assert arb.pick(1.0) is None
    assert arb.note == {"inhibited": ["cruise"]}
    out = arb.pick(1.6)
    assert out is not None and out.name == "cruise"
    assert arb.note == {"at": "cruise", "held": False, "committed": False}


def test_a_committed_holder_s_note_says_so() -> None:
    arb, b = arbiter([layer("low", 10, min_hold_s=1.0), layer("high", 20)], [])
    say(arb, b["low"], "forward", 0.0)
    assert arb.pick(0.0) is not None
    say(arb, b["high"], "spin_left", 0.5)
    out = arb.pick(0.5)
    assert out is not None and out.name == "low"
    assert arb.note == {"at": "low", "held": False, "committed": True}
    assert arb.next_deadline(0.5) == 1.0  # when the commitment ends
    assert arb.next_deadline(1.0) == float("inf")  # ending now: not a deadline to come
    out = arb.pick(1.0)
    assert out is not None and out.name == "high"
    assert arb.note == {"at": "high", "held": False, "committed": False}


def test_a_layer_the_robot_file_does_not_name_has_no_commitment() -> None:
    # Every layer of the file commits for 1 s; the one it does not name (a trainer's agent)
    # for none.
    arb, b = arbiter([layer("low", 10, min_hold_s=1.0)], [], extra=("agent",))
    say(arb, b["agent"], "forward", 0.0)
    out = arb.pick(0.0)
    assert out is not None and out.name == "agent"
    say(arb, b["low"], "spin_left", 0.5)
    out = arb.pick(0.5)
    assert out is not None and out.name == "low"
    assert arb.note == {"at": "low", "held": False, "committed": False}


def test_a_wire_on_a_disabled_layer_acts_on_nothing_and_the_next_wire_still_does() -> None:
    arb, b = arbiter(
        [layer("cruise", 20), layer("off", 7, enabled=False), layer("avoid", 5)],
        [
            {"suppress": {"by": "off", "of": "cruise"}},
            {"suppress": {"by": "avoid", "of": "cruise"}},
        ],
    )
    assert [x.name for x in arb.layers] == ["cruise", "avoid"]
    say(arb, b["cruise"], "forward", 0.0)
    say(arb, b["avoid"], "spin_left", 0.0)
    out = arb.pick(0.0)
    assert out is not None and out.name == "avoid" and arb.note is not None
    assert arb.note["at"] == "cruise"


def test_a_removed_layer_leaves_arbitration_and_its_hold_ends_with_it() -> None:
    arb, b = arbiter(
        [layer("cruise", 20), layer("avoid", 5)],
        [{"suppress": {"by": "avoid", "of": "cruise", "hold_s": 5.0}}],
    )
    say(arb, b["cruise"], "forward", 0.0)
    say(arb, b["avoid"], "spin_left", 0.0)
    out = arb.pick(0.0)
    assert out is not None and arb.source_of(out) is b["avoid"]
    say(arb, b["avoid"], None, 0.5)  # held until 5.5 s
    arb.remove(b["avoid"])
    arb.remove(b["avoid"])  # twice: nothing more happens
    assert [x.name for x in arb.layers] == ["cruise"]
    out = arb.pick(1.0)
    assert out is not None and arb.source_of(out) is b["cruise"]
