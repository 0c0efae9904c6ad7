"""A seed's trace keeps its bytes: the clock and the writer may get faster, never different."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from subsume.backends.fake import FakeBackend
from subsume.core import trace
from subsume.core.files import load_robot
from subsume.core.runtime import Runtime
from subsume.core.trace import TraceWriter
from subsume.core.vtime import run_virtual
from subsume.schema.robot import RobotConfig

#: sha256 of every line after the header (the header names library versions) of the run
#: below. Recorded again when slip recovery started remembering range sightings between its
#: polls too (the frozen robot's recoveries turn to other sides); every line of it re-encodes
#: to the same bytes with the stdlib's json.dumps (the writer's promise, see the tests below).
GOLDEN_BODY_SHA256 = "bdd902f17d95ec74e6201797b6e46a583908b4c7730edf6c865a6dfc0b6d2cdf"


def _light(t: float) -> tuple[float, ...]:
    phase = t % 6.0
    if phase < 2.0:
        return (0.1, 0.12, 0.11, 0.1)
    bright = int(phase * 2.0) % 4
    return tuple(0.8 if j == bright else 0.3 for j in range(4))


def _range(t: float) -> tuple[float, float]:
    phase = t % 5.0
    return (0.2, 1.2) if 1.05 <= phase < 1.6 else (1.2, 0.3) if 3.3 <= phase < 3.7 else (1.2, 1.2)


def _encoder(t: float) -> int:
    return int(40 * min(t % 10.0, 7.0))


def _config() -> RobotConfig:
    data = load_robot(Path(__file__).with_name("robot4_frozen.yaml")).model_dump()
    data["backend"] = {"type": "fake"}
    return RobotConfig.model_validate(data)


def test_a_seeds_trace_is_byte_identical_to_the_recorded_one(tmp_path: Path) -> None:
    trace = TraceWriter(tmp_path / "t.jsonl")
    backend = FakeBackend({"light": _light, "range": _range, "encoder": _encoder})
    run_virtual(Runtime(_config(), backend, seed=5, trace=trace).run(60.0))
    lines = (tmp_path / "t.jsonl").read_bytes().splitlines(keepends=True)
    assert b'"type":"end"' in lines[-1]
    assert sum(b'"kind":"stuck"' in line for line in lines) >= 2  # every layer had its turn
    body = hashlib.sha256(b"".join(lines[1:])).hexdigest()
    assert body == GOLDEN_BODY_SHA256


# --- the fast iteration writer writes the stdlib's bytes, whatever the values ----------

_floats = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [1e-05, -3e-05, 9e-05, 1.5e-05, 0.0001, 1e16, 1.2345678901234567e16, -0.0, 2.5]
)
_scalars = (
    _floats
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.booleans()
    | st.none()
    | st.text(max_size=6)
    | st.sampled_from(["null", "0.00001", "a\\b", "\x7f", "é"])
)
_values = _scalars | st.tuples(_scalars, _scalars) | st.lists(_scalars, max_size=4)


class _Sig:
    def __init__(self, value: object) -> None:
        self.value = value


class _Beh:
    def __init__(self, name: str, proposal: object) -> None:
        self.name = name
        self.proposal = proposal


def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines()


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    t=_floats,
    pose=st.none() | st.tuples(_floats, _floats, _floats),
    sensors=st.dictionaries(st.text(min_size=1, max_size=4), _values, max_size=3),
    proposals=st.dictionaries(st.text(min_size=1, max_size=4), _values, max_size=3),
    winner=st.none() | st.text(max_size=4),
    motor=st.tuples(_floats, _floats),
)
def test_an_iteration_record_has_the_bytes_of_the_generic_writer(
    tmp_path: Path,
    t: float,
    pose: tuple[float, float, float] | None,
    sensors: dict[str, object],
    proposals: dict[str, object],
    winner: str | None,
    motor: tuple[float, float],
) -> None:
    # hypothesis runs this many times in one tmp_path: each run replaces the last (force).
    fast = TraceWriter(tmp_path / "fast.jsonl", force=True)
    generic = TraceWriter(tmp_path / "gen.jsonl", force=True)
    fast.write_iteration(
        7,
        t,
        pose,
        [(n, _Sig(v)) for n, v in sensors.items()],
        [_Beh(n, v) for n, v in proposals.items()],
        winner,
        "forward",
        motor,
        False,
    )
    generic.write(
        {
            "type": "it",
            "k": 7,
            "t": t,
            "pose": None if pose is None else list(pose),
            "sensors": sensors,
            "proposals": proposals,
            "winner": winner,
            "move": "forward",
            "motor": list(motor),
            "gated": False,
        }
    )
    fast.close()
    generic.close()
    assert _lines(tmp_path / "fast.jsonl") == _lines(tmp_path / "gen.jsonl")
    assert fast.sha256() == generic.sha256()


def test_powers_that_compare_equal_keep_their_own_bytes(tmp_path: Path) -> None:
    # 0.0 == -0.0, yet the stdlib writes them differently: each record rounds its own.
    writer = TraceWriter(tmp_path / "t.jsonl")
    for motor in ((0.0, 0.0), (-0.0, 0.0)):
        writer.write_iteration(1, 0.05, None, [], [], None, "stop", motor, False)
    writer.close()
    first, second = (tmp_path / "t.jsonl").read_bytes().splitlines()
    assert b'"motor":[0.0,0.0]' in first
    assert b'"motor":[-0.0,0.0]' in second


def _both(tmp_path: Path, iterations: list[tuple[object, tuple[float, float]]]) -> TraceWriter:
    """Each (sensor value, motor) through the fast writer and the generic one: same lines."""
    fast = TraceWriter(tmp_path / "fast.jsonl", force=True)
    generic = TraceWriter(tmp_path / "gen.jsonl", force=True)
    for k, (value, motor) in enumerate(iterations, start=1):
        fast.write_iteration(k, 0.05 * k, None, [("s", _Sig(value))], [], None, "m", motor, False)
        generic.write(
            {
                "type": "it",
                "k": k,
                "t": 0.05 * k,
                "pose": None,
                "sensors": {"s": value},
                "proposals": {},
                "winner": None,
                "move": "m",
                "motor": list(motor),
                "gated": False,
            }
        )
    fast.close()
    generic.close()
    assert _lines(tmp_path / "fast.jsonl") == _lines(tmp_path / "gen.jsonl")
    return fast


def test_values_equal_to_ones_rounded_before_keep_their_own_bytes(tmp_path: Path) -> None:
    # The writer remembers the floats it rounded; 1 == 1.0 == True and 0.0 == -0.0 as keys,
    # so a later equal value of another type or sign must not come back as the earlier one.
    _both(
        tmp_path,
        [
            ((1.0, 0.123456789), (1.0, 0.35)),
            ((1, True), (1, 0.35)),
            ((True, 0.123456789), (0.35, 1.0)),
            (1.0, (0.0, -0.0)),
            (True, (-0.0, 0.0)),
            (1, (0.0, 0.0)),
            ((-0.0, 0.0, 1e-07, -1e-07), (0.0, -0.0)),
            ((0.0, -0.0, -1e-07, 1e-07), (1e-07, -1e-07)),
        ],
    )


def test_a_full_memory_of_rounded_floats_starts_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(trace, "_ROUNDED_MAX", 3)
    values = [0.1 * i + 0.123456 for i in range(8)]
    iterations = [((v, values[i // 2]), (values[i * 3 % 8], 0.5)) for i, v in enumerate(values * 2)]
    writer = _both(tmp_path, iterations)  # type: ignore[arg-type]
    assert 0 < len(writer._rounded) <= 3
