"""``subsume export`` and ``run --rerun``: each file read back with its library's own reader.

MCAP files are read with ``mcap.reader`` (protobuf messages decoded from the schemas the
file carries, as Foxglove does); Rerun recordings with ``rerun.chunk.RrdReader``. Each is
checked against the trace it came from: the arena, the pose series, the winner series and
the event counts.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import pytest
from conftest_data import REPO, ROBOT4, SIM_ARGS, make_trace

from subsume.cli import install_command, main
from subsume.observe.trace_data import TraceData, load_trace


@pytest.fixture(scope="module")
def trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_trace(tmp_path_factory.mktemp("export"), "sim", *SIM_ARGS)


@pytest.fixture(scope="module")
def data(trace: Path) -> TraceData:
    loaded = load_trace(trace)
    assert loaded.pose is not None and loaded.arena is not None and loaded.events
    return loaded


def _export(capsys: pytest.CaptureFixture[str], trace: Path, out: Path) -> str:
    assert main(["export", str(trace), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return captured.out


def _heading(z: float, w: float) -> float:
    return 2 * math.atan2(z, w)


def _same_angle(a: float, b: float) -> bool:
    return abs(math.sin(a) - math.sin(b)) < 1e-6 and abs(math.cos(a) - math.cos(b)) < 1e-6


def arena_entities(data: TraceData) -> set[str]:
    assert data.arena is not None
    return {
        "walls",
        *(f"lamps/{j}" for j in range(len(data.arena.lamps))),
        *(f"buckets/{j}" for j in range(len(data.arena.buckets))),
        *(f"rocks/{j}" for j in range(len(data.arena.rocks))),
    }


# -- MCAP ------------------------------------------------------------------------------------


def read_mcap(path: Path) -> tuple[dict[str, str], dict[str, list[tuple[int, Any]]]]:
    """Schema name by topic, and every message by topic: (log time, decoded message)."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    messages: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        for _, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                messages[channel.topic].append((message.log_time, json.loads(message.data)))
        f.seek(0)
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(
            topics=[t for t, name in schemas.items() if name.startswith("foxglove.")]
        ):
            messages[channel.topic].append((message.log_time, decoded))
    return schemas, messages


def test_the_mcap_export_uses_foxglove_schemas_and_json_channels(
    trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], data: TraceData
) -> None:
    out = tmp_path / "run.mcap"
    said = _export(capsys, trace, out)
    assert (
        said
        == f"{out}: MCAP for Foxglove, {data.n} control iterations, {len(data.events)} events\n"
    )
    schemas, _ = read_mcap(out)
    assert schemas == {
        "/arena": "foxglove.SceneUpdate",
        "/robot": "foxglove.SceneUpdate",
        "/robot/pose": "foxglove.PoseInFrame",
        "/tf": "foxglove.FrameTransform",
        "/log": "foxglove.Log",
        "/subsume/control": "subsume.control",
        "/subsume/proposals": "subsume.proposals",
        "/subsume/sensors": "subsume.sensors",
        "/subsume/events": "subsume.events",
    }


def test_the_mcap_export_holds_the_traces_arena_poses_winners_and_events(
    trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], data: TraceData
) -> None:
    out = tmp_path / "run.mcap"
    _export(capsys, trace, out)
    _, messages = read_mcap(out)
    assert data.arena is not None and data.pose is not None

    [(_, scene)] = messages["/arena"]
    entities = {e.id: e for e in scene.entities}
    assert set(entities) == arena_entities(data)
    for j, bucket in enumerate(data.arena.buckets):
        [cylinder] = entities[f"buckets/{j}"].cylinders
        p = cylinder.pose.position
        assert (p.x, p.y) == pytest.approx(bucket.position_m)
        assert cylinder.size.x == pytest.approx(2 * bucket.radius_m)
        assert cylinder.size.z == pytest.approx(bucket.height_m)

    poses = messages["/robot/pose"]
    assert [t for t, _ in poses] == [round(float(t) * 1e9) for t in data.t]
    for (_, msg), expected in zip(poses, data.pose, strict=True):
        p, q = msg.pose.position, msg.pose.orientation
        assert (p.x, p.y) == pytest.approx((expected[0], expected[1]), abs=1e-9)
        assert _same_angle(_heading(q.z, q.w), float(expected[2]))

    control = [m for _, m in messages["/subsume/control"]]
    assert [m["winner"] for m in control] == data.winners
    assert [[m["motor"]["left"], m["motor"]["right"]] for m in control] == data.motor.tolist()
    assert [m for _, m in messages["/subsume/proposals"]] == [r["proposals"] for r in data.records]

    events = [m for _, m in messages["/subsume/events"]]
    assert Counter(e["kind"] for e in events) == data.event_counts()
    logs = Counter(msg.name for _, msg in messages["/log"])
    assert logs == {"events": len(data.events), "control": data.handovers() + 1}


# -- Rerun -----------------------------------------------------------------------------------


def read_rrd(path: Path) -> dict[str, list[dict[str, Any]]]:
    """Every row by entity path, in ``iteration`` order (static rows first)."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    rows: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n not in ("log_time", "rerun.controls.RowId")]
        # Durations as integer nanoseconds: a real-time clock's are not whole microseconds.
        columns = {
            n: (c.cast("int64") if pa.types.is_duration(c.type) else c).to_pylist()
            for n, c in ((n, batch.column(n)) for n in names)
        }
        for i in range(chunk.num_rows):
            rows[chunk.entity_path].append({n: columns[n][i] for n in names})
    for entity in rows.values():
        entity.sort(key=lambda r: (r.get("iteration") or 0, r.get("sim_time") or 0))
    return rows


def series(rows: list[dict[str, Any]]) -> list[list[float]]:
    """The values of a Scalars entity, one list per iteration (static rows name the series)."""
    return [r["Scalars:scalars"] for r in rows if "Scalars:scalars" in r]


def _seconds(ns: int) -> float:
    return ns / 1e9


def check_recording(
    rows: dict[str, list[dict[str, Any]]], data: TraceData, *, abs_m: float
) -> None:
    """The recording has the trace's arena, poses, winners and events."""
    assert data.arena is not None and data.pose is not None
    arena = {p.removeprefix("/world/arena/") for p in rows if p.startswith("/world/arena/")}
    assert arena == arena_entities(data)
    for j, bucket in enumerate(data.arena.buckets):
        [row] = rows[f"/world/arena/buckets/{j}"]
        [centre] = row["Cylinders3D:centers"]
        assert centre[:2] == pytest.approx(bucket.position_m)
        assert row["Cylinders3D:radii"] == pytest.approx([bucket.radius_m])

    poses = rows["/world/robot"]
    assert [r["iteration"] for r in poses] == data.k.tolist()
    assert [_seconds(r["sim_time"]) for r in poses] == pytest.approx(data.t.tolist(), abs=1e-9)
    for row, expected in zip(poses, data.pose, strict=True):
        [translation] = row["Transform3D:translation"]
        assert translation[:2] == pytest.approx(expected[:2].tolist(), abs=abs_m)

    priorities = {b.name: b.priority for b in data.behaviours}
    winners = [value for [value] in series(rows["/control/winner"])]
    assert winners == [priorities[w] if w else 0 for w in data.winners]
    assert len(rows["/control/takeovers"]) == data.handovers() + 1

    kinds = Counter(r["TextLog:text"][0].split(":")[0] for r in rows["/events"])
    assert kinds == data.event_counts()


def test_the_rrd_export_holds_the_traces_arena_poses_winners_and_events(
    trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], data: TraceData
) -> None:
    out = tmp_path / "run.rrd"
    said = _export(capsys, trace, out)
    assert (
        said
        == f"{out}: a Rerun recording, {data.n} control iterations, {len(data.events)} events\n"
    )
    rows = read_rrd(out)
    # The trace rounds poses to 5 decimals; Rerun stores 32-bit floats.
    check_recording(rows, data, abs_m=1e-6)
    assert series(rows["/motor/powers"]) == data.motor.tolist()
    assert series(rows["/layers/proposing"]) == data.proposing.astype(float).tolist()


def test_run_rerun_save_streams_the_run_as_it_goes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace, rrd = tmp_path / "live.jsonl", tmp_path / "live.rrd"
    args = ["run", str(ROBOT4), *SIM_ARGS, "--trace", str(trace), "--rerun", "save", str(rrd)]
    assert main(args) == 0
    capsys.readouterr()
    # Live values are exact; the trace's are rounded to 5 decimals.
    check_recording(read_rrd(rrd), load_trace(trace), abs_m=1e-5)


def test_run_rerun_streams_a_realtime_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace, rrd = tmp_path / "rt.jsonl", tmp_path / "rt.rrd"
    args = ["run", str(ROBOT4), "--duration", "0.5", "--realtime", "--trace", str(trace)]
    assert main([*args, "--rerun", "save", str(rrd)]) == 0
    capsys.readouterr()
    data, rows = load_trace(trace), read_rrd(rrd)
    assert data.n == 10
    assert [r["iteration"] for r in rows["/world/robot"]] == data.k.tolist()


@pytest.mark.parametrize(
    ("mode", "said"),
    [
        (["bogus"], "expected 'spawn', 'save FILE.rrd' or 'connect [ADDR]'"),
        (["save"], "expected '--rerun save FILE.rrd'"),
        (["spawn", "x"], "expected '--rerun spawn'"),
    ],
)
def test_a_bad_rerun_mode_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], mode: list[str], said: str
) -> None:
    trace = tmp_path / "t.jsonl"
    assert main(["run", str(ROBOT4), "--trace", str(trace), "--rerun", *mode]) == 2
    err = capsys.readouterr().err
    assert err == f"subsume: --rerun {' '.join(mode)}: {said}\n"
    assert not trace.exists()  # refused before the run began


def test_export_names_what_it_writes_for_an_unknown_suffix(
    trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.bag"
    assert main(["export", str(trace), "-o", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"subsume: {out}: export writes .mcap (MCAP for Foxglove), .rrd (a Rerun recording);"
        " name the output so\n"
    )
    assert not out.exists()


@pytest.mark.parametrize(
    ("module", "suffix", "extra"), [("rerun", ".rrd", "rerun"), ("foxglove", ".mcap", "mcap")]
)
def test_a_missing_extra_is_a_one_line_hint(
    trace: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    module: str,
    suffix: str,
    extra: str,
) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # as if it were not installed
    out = tmp_path / f"run{suffix}"
    assert main(["export", str(trace), "-o", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"subsume: this needs the optional dependency '{module}', which is not installed;"
        f" install it with: {install_command(extra)}\n"
    )
    assert not out.exists()


def test_run_rerun_streams_a_run_on_the_serial_backend(tmp_path: Path) -> None:
    """On hardware (here the emulated firmware on a pty) there is no arena and no true pose;
    the winners, the powers and the readings stream all the same."""
    pytest.importorskip("serial_asyncio_fast")
    from subsume.backends.serial.emulator import Emulator
    from subsume.core.files import load_arena, load_robot

    trace, rrd = tmp_path / "serial.jsonl", tmp_path / "serial.rrd"
    robot, arena = load_robot(ROBOT4), load_arena(REPO / "sims" / "arena.yaml")
    with Emulator(robot, arena, seed=7) as emu:
        done = subprocess.run(
            [sys.executable, "-m", "subsume.cli", "run", str(ROBOT4), "--backend", "serial",
             "--port", emu.port, "--duration", "2", "--trace", str(trace),
             "--rerun", "save", str(rrd)],
            cwd=REPO, capture_output=True, text=True, timeout=60, check=False,
        )  # fmt: skip
    assert done.returncode == 0, done.stderr
    data, rows = load_trace(trace), read_rrd(rrd)
    assert data.n > 0 and data.pose is None
    assert not any(p.startswith("/world/arena") for p in rows) and "/world/robot" not in rows
    priorities = {b.name: b.priority for b in data.behaviours}
    winners = [value for [value] in series(rows["/control/winner"])]
    assert winners == [priorities[w] if w else 0 for w in data.winners]
    powers = [x for pair in series(rows["/motor/powers"]) for x in pair]
    assert powers == pytest.approx(data.motor.ravel().tolist(), abs=1e-5)
    assert len(series(rows["/sensors/range"])) == data.n


def test_tape_on_the_floor_is_part_of_the_scene() -> None:
    from subsume.observe.scene import arena_tape
    from subsume.observe.trace_data import Arena

    arena = Arena.from_json(
        {"size_m": [2, 2], "tape": [{"points_m": [[0.2, 0.2], [1.8, 0.2]], "width_m": 0.02}]}
    )
    [tape] = arena_tape(arena)
    assert (tape.name, tape.points_m, tape.width_m) == ("tape/0", ((0.2, 0.2), (1.8, 0.2)), 0.02)


class _StuckStream:
    """A Rerun stream whose viewer never takes the end: flush times out, as Rerun's does."""

    def __init__(self) -> None:
        self.flush_timeouts: list[float] = []
        self.disconnected = False

    def flush(self, *, timeout_sec: float = 1e38) -> None:
        self.flush_timeouts.append(timeout_sec)
        raise RuntimeError("flush timed out")

    def disconnect(self) -> None:
        self.disconnected = True


def test_a_live_rerun_view_that_never_takes_the_end_is_one_line_not_a_hang(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from subsume.observe.export_rerun import FLUSH_TIMEOUT_S, LiveRerun

    stream = _StuckStream()
    LiveRerun(stream, saving=None).close()  # type: ignore[arg-type]
    assert stream.flush_timeouts == [FLUSH_TIMEOUT_S] and FLUSH_TIMEOUT_S < 600
    assert not stream.disconnected  # it would wait on the same stopped writer
    err = capsys.readouterr().err
    assert err == "subsume: the Rerun viewer did not take the stream's end: flush timed out\n"
