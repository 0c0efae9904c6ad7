"""A seed's trace keeps its bytes: the clock and the writer may get faster, never different."""

from __future__ import annotations

import hashlib
from pathlib import Path

from conftest import REPO

from subsume.backends.fake import FakeBackend
from subsume.config.files import load_robot
from subsume.config.robot import RobotConfig
from subsume.runtime import Runtime
from subsume.trace import TraceWriter
from subsume.vtime import run_virtual

#: sha256 of every line after the header (the header names library versions) of the run
#: below, as written before the clock was rebuilt on public extension points.
GOLDEN_BODY_SHA256 = "3d1143071370bc612a835b1f888f0693e9d50d281dfb5980c84cd0974e3184dd"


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
    data = load_robot(REPO / "robots" / "robot4.yaml").model_dump()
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
