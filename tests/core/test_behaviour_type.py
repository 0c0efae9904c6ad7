"""A behaviour type's declarations: its params model, its input checks, its values."""

from __future__ import annotations

import asyncio
import dataclasses
import random

import pytest
from pydantic import BaseModel

from subsume.core.behaviour import (
    DISTANCES,
    Behaviour,
    Inputs,
    Moment,
    NoParams,
    SignalInfo,
    expect_indices,
    expect_kind,
    expect_unit,
)
from subsume.core.signals import Signal


class SeekParams(BaseModel):
    gain: float = 1.0


class OtherParams(BaseModel):
    other: int = 0


class Mixin:
    pass


class Seek(Behaviour[SeekParams]):
    pass


class MixedSeek(Mixin, Behaviour[SeekParams]):
    pass


class OwnParams(Behaviour[SeekParams]):
    Params = OtherParams


class FasterSeek(Seek):
    pass


class NotAModel(Behaviour[int]):  # type: ignore[type-var]
    pass


def test_a_type_takes_its_params_model_from_its_type_argument() -> None:
    assert Seek.Params is SeekParams
    assert MixedSeek.Params is SeekParams  # wherever Behaviour[...] stands among the bases
    assert FasterSeek.Params is SeekParams  # and a subclass inherits it


def test_params_named_in_the_class_or_not_a_model_are_left_alone() -> None:
    assert OwnParams.Params is OtherParams
    assert NotAModel.Params is NoParams
    assert Behaviour.Params is NoParams


LIGHT = SignalInfo("eyes", "light", count=4)


def test_a_slot_bound_to_a_signal_of_another_kind_is_one_problem_at_the_slot() -> None:
    inputs = {"light": LIGHT}
    assert expect_kind("light", inputs, "light") == []
    assert expect_kind("range", inputs, "rangefinder") == []  # not bound: nothing to check
    assert expect_kind("light", inputs, "rangefinder", "sonar") == [
        (("inputs", "light"), "'eyes' is a light signal; this slot needs rangefinder or sonar")
    ]


def test_each_sensor_index_outside_the_signal_is_a_problem_at_its_field() -> None:
    inputs = {"light": LIGHT}
    indices = [(("params", "left"), 0), (("params", "right"), 3), (("params", "x"), 4)]
    indices += [(("params", "y"), -1)]
    assert expect_indices("light", inputs, indices, "light readings") == [
        (("params", "x"), "sensor index 4 is out of range for 4 light readings"),
        (("params", "y"), "sensor index -1 is out of range for 4 light readings"),
    ]
    assert expect_indices("range", inputs, indices, "ranges") == []
    assert SignalInfo("s", "sonar").count == 1  # a scalar signal has one index, 0
    assert expect_indices("s", {"s": SignalInfo("s", "sonar")}, [((), 1)], "readings") != []


def test_a_signal_s_description_and_a_moment_are_values_that_cannot_change() -> None:
    assert SignalInfo("eyes", "light", 4) == LIGHT and hash(SignalInfo("eyes", "light", 4))
    with pytest.raises(dataclasses.FrozenInstanceError):
        LIGHT.count = 2  # type: ignore[misc]
    moment = Moment(1.5, "forward", {"light": [0.1, 0.2]})
    assert moment.events == ()
    assert moment == Moment(t=1.5, proposal="forward", inputs={"light": [0.1, 0.2]})
    with pytest.raises(dataclasses.FrozenInstanceError):
        moment.t = 2.0  # type: ignore[misc]


def test_a_type_says_nothing_and_checks_nothing_unless_it_overrides_it() -> None:
    assert Seek.explain(SeekParams(), Moment(0.0, None, {})) == ""
    assert Seek.check_inputs(SeekParams(), {"light": LIGHT}) == []


def test_an_event_names_its_behaviour_and_may_not_overwrite_the_record_s_keys() -> None:
    seek = Seek("seek", SeekParams(), Inputs({}), random.Random(1), {"forward": (1.0, 1.0)})
    seek.emit("quiet")  # no run to record it in: nothing happens
    seen: list[tuple[str, dict[str, object]]] = []
    seek._emit = lambda kind, data: seen.append((kind, data))  # what the runtime binds
    seek.emit("stuck", repeat=True)
    assert seen == [("stuck", {"behaviour": "seek", "repeat": True})]
    for key in ("type", "t", "behaviour"):
        with pytest.raises(ValueError, match=f"event data may not use the keys \\['{key}'\\]"):
            seek.emit("x", **{key: 1})
    assert not seek.active
    seek.propose("forward")
    assert seek.active and seek.powers == (1.0, 1.0)


def test_inputs_are_the_bound_signals_by_slot_also_as_attributes() -> None:
    light = Signal("eyes", 0.0, period_s=0.1)
    inputs = Inputs({"light": light})
    assert inputs.light is light and inputs["light"] is light
    assert list(inputs) == ["light"] and len(inputs) == 1
    with pytest.raises(AttributeError, match="no input bound to slot 'range'"):
        _ = inputs.range
    with pytest.raises(KeyError):
        _ = inputs["range"]


def test_a_slot_that_needs_distances_takes_any_signal_read_in_metres() -> None:
    inputs = {"range": SignalInfo("sonar", "sonar", unit="m"), "light": LIGHT}
    assert expect_unit("range", inputs, "m", DISTANCES) == []
    assert expect_unit("other", inputs, "m", DISTANCES) == []
    assert expect_unit("light", inputs, "m", DISTANCES) == [
        (("inputs", "light"), f"'eyes' is a light signal; this slot needs {DISTANCES}")
    ]


def test_the_base_behaviour_has_no_run_of_its_own() -> None:
    seek = Seek("seek", SeekParams(), Inputs({}), random.Random(1), {})
    with pytest.raises(NotImplementedError):
        asyncio.run(seek.run())
    seek.setup()
    seek.teardown()
    assert seek.priority == 0 and seek.failure is None
