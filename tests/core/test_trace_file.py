"""A trace file: what the writer puts in it and when, and what reading it back refuses."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import pytest

from subsume.core import trace
from subsume.core.trace import (
    TRACE_FORMAT,
    TraceWriter,
    check_trace_target,
    iter_trace,
    read_trace,
    record_problem,
)
from subsume.errors import TraceError
from subsume.outputs import OutputError

HEADER = {"type": "header", "format": TRACE_FORMAT, "t": 0.0}


def write_lines(path: Path, *lines: bytes) -> Path:
    path.write_bytes(b"".join(lines))
    return path


def line(record: dict[str, Any]) -> bytes:
    return json.dumps(record).encode() + b"\n"


def refusal(path: Path) -> str:
    with pytest.raises(TraceError) as err:
        read_trace(path)
    return str(err.value)


def test_a_record_read_back_is_checked_against_its_type() -> None:
    assert record_problem({"type": "event", "t": 1.0}) == "event record without kind"
    assert record_problem({"type": "it", "t": 1.0}).startswith("iteration record without ")
    assert record_problem({"type": "nope"}) == "a record of unknown type 'nope'"
    assert record_problem({"type": 3}) == "a record of unknown type 3"
    assert record_problem({"type": "event", "t": 1.0, "kind": "x", "data": {}}) is None


def test_reading_gives_the_header_then_every_record_with_its_line_and_offset(
    tmp_path: Path,
) -> None:
    first, second = line(HEADER), line({"type": "event", "t": 0.5, "kind": "k", "data": {}})
    path = write_lines(tmp_path / "t.jsonl", first, second, line({"type": "end", "t": 1.0}))
    assert [(n, at, r["type"]) for n, at, r in iter_trace(path)] == [
        (1, 0, "header"),
        (2, len(first), "event"),
        (3, len(first) + len(second), "end"),
    ]
    header, records = read_trace(path)
    assert header == HEADER and [r["type"] for r in records] == ["event", "end"]


def test_reading_refuses_what_is_not_a_whole_trace_in_one_sentence(tmp_path: Path) -> None:
    assert refusal(tmp_path / "none.jsonl") == f"{tmp_path / 'none.jsonl'}: no such trace file"
    assert refusal(tmp_path) == f"{tmp_path}: not a regular file, not a subsume trace"
    empty = write_lines(tmp_path / "e.jsonl")
    assert refusal(empty) == f"{empty}: empty file, not a subsume trace"
    cut = write_lines(tmp_path / "c.jsonl", line(HEADER), b'{"type": "it", "t"')
    assert refusal(cut) == f"{cut}:2: trace is truncated (last line incomplete)"
    junk = write_lines(tmp_path / "j.jsonl", line(HEADER), b"hello\n")
    assert refusal(junk) == f"{junk}:2: not a JSON line, not a subsume trace"
    nan = write_lines(tmp_path / "n.jsonl", line(HEADER), b'{"type": "it", "t": NaN}\n')
    assert refusal(nan) == f"{nan}:2: a number that is not finite, not a subsume trace"
    deep = write_lines(tmp_path / "d.jsonl", line(HEADER), b"[" * 100_000 + b"\n")
    assert refusal(deep) == f"{deep}:2: nested too deep, not a subsume trace"
    bad = write_lines(tmp_path / "b.jsonl", line(HEADER), b"\xff\xfe\n")
    assert refusal(bad).startswith(f"{bad}: cannot read trace (")
    for rec in ([1, 2], {"t": 1.0}):
        path = write_lines(tmp_path / "r.jsonl", line(HEADER), line(rec))  # type: ignore[arg-type]
        assert refusal(path) == f"{path}:2: not a subsume trace record"
    for t in ("soon", True):
        path = write_lines(tmp_path / "t.jsonl", line(HEADER), line({"type": "it", "t": t}))
        assert refusal(path) == f"{path}:2: its time 't' is not a finite number ({t!r})"
    for first in ({"type": "it", "t": 0.0}, {**HEADER, "format": "other/1"}):
        path = write_lines(tmp_path / "h.jsonl", line(first))
        assert refusal(path) == f"{path}:1: not a subsume trace (no '{TRACE_FORMAT}' header)"


def test_a_record_without_a_time_counts_as_time_zero(tmp_path: Path) -> None:
    path = write_lines(tmp_path / "t.jsonl", line(HEADER), line({"type": "end"}))
    assert read_trace(path)[1] == [{"type": "end"}]


def test_floats_are_rounded_to_five_decimals_except_in_an_exact_record(tmp_path: Path) -> None:
    writer = TraceWriter(tmp_path / "t.jsonl")
    writer.write({"type": "header", "x": 0.123456789}, exact=True)
    writer.write({"type": "event", "x": 0.123456789, "xs": [1.000004, 2], "d": {"y": 1 / 3}})
    writer.write({"type": "event", "x": float("nan"), "xs": (float("inf"), 0.5)})
    writer.write({"type": "event", "n": 7, "b": True, "s": "é", "none": None})
    writer.close()
    assert (tmp_path / "t.jsonl").read_bytes().splitlines() == [
        b'{"type":"header","x":0.123456789}',
        b'{"d":{"y":0.33333},"type":"event","x":0.12346,"xs":[1.0,2]}',
        b'{"type":"event","x":null,"xs":[null,0.5]}',
        b'{"b":true,"n":7,"none":null,"s":"\\u00e9","type":"event"}',
    ]


def test_a_non_finite_number_in_an_exact_record_is_written_as_null(tmp_path: Path) -> None:
    writer = TraceWriter(tmp_path / "t.jsonl")
    writer.write({"a": [float("nan"), {"b": float("-inf")}], "c": 1.5, "d": (2,)}, exact=True)
    writer.close()
    assert (tmp_path / "t.jsonl").read_bytes() == b'{"a":[null,{"b":null}],"c":1.5,"d":[2]}\n'


class Sig:
    def __init__(self, value: Any) -> None:
        self.value = value


class Prop:
    def __init__(self, name: str, proposal: Any) -> None:
        self.name, self.proposal = name, proposal


def test_an_iteration_record_rounds_its_values_and_keeps_zero_s_sign(tmp_path: Path) -> None:
    writer = TraceWriter(tmp_path / "t.jsonl")
    for left in (0.0, -0.0, 0.1234567):  # -0.0 == 0.0: each keeps its own bytes
        writer.write_iteration(
            3,
            0.1500000001,
            (1.0000049, 2.0, -3.14159265),
            [
                ("a", Sig((0.123456, 1, None))),
                ("b", Sig(2.000001)),
                ("c", Sig(4)),
                ("d", Sig(None)),
            ],
            [Prop("x", "forward"), Prop("y", (0.1234567, -1.0)), Prop("z", None)],
            "x",
            "forward",
            (left, 1.0),
            False,
        )
    writer.write_iteration(
        4, 0.2, (1.0, 2.0), [], [], None, "stop", (0, 0), True, {"arb": 0.1234567}
    )
    writer.close()
    lines = (tmp_path / "t.jsonl").read_bytes().splitlines()
    assert lines[0] == (
        b'{"gated":false,"k":3,"motor":[0.0,1.0],"move":"forward","pose":[1.0,2.0,-3.14159],'
        b'"proposals":{"x":"forward","y":[0.12346,-1.0],"z":null},'
        b'"sensors":{"a":[0.12346,1,null],"b":2.0,"c":4,"d":null},"t":0.15,"type":"it",'
        b'"winner":"x"}'
    )
    assert b'"motor":[-0.0,1.0]' in lines[1]
    assert b'"motor":[0.12346,1.0]' in lines[2]
    assert lines[3] == (
        b'{"arb":0.12346,"gated":true,"k":4,"motor":[0,0],"move":"stop","pose":[1.0,2.0],'
        b'"proposals":{},"sensors":{},"t":0.2,"type":"it","winner":null}'
    )
    assert writer.lines == 4


def test_the_rounding_cache_starts_again_when_full_and_never_keeps_a_zero() -> None:
    cache = trace._Rounded()
    assert cache[0.0] == 0.0 and len(cache) == 0
    for i in range(trace._ROUNDED_MAX):
        assert cache[1.0 + i / 1e7] == round(1.0 + i / 1e7, 5)
    assert len(cache) == trace._ROUNDED_MAX
    assert cache[7.123456] == 7.12346
    assert len(cache) == 1


def test_the_digest_covers_every_line_written_batched_or_not(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    writer = TraceWriter(path)
    writer.write(HEADER, exact=True)
    writer.publish()
    assert writer.published and path.exists()
    for k in range(trace._BATCH_LINES + 5):  # one batch full, and some more pending
        writer.write({"type": "event", "t": k})
    assert writer.lines == trace._BATCH_LINES + 6
    digest = writer.sha256()
    writer.close()
    assert path.read_bytes().count(b"\n") == trace._BATCH_LINES + 6
    assert digest == writer.sha256() == hashlib.sha256(path.read_bytes()).hexdigest()
    writer.write({"type": "event"})  # after close: nothing
    assert path.read_bytes().count(b"\n") == trace._BATCH_LINES + 6


def test_a_trace_over_an_earlier_one_replaces_it_only_when_whole(tmp_path: Path) -> None:
    path = write_lines(tmp_path / "t.jsonl", line(HEADER))
    writer = TraceWriter(path)
    writer.write({**HEADER, "run": 2}, exact=True)
    writer.publish()
    assert not writer.published
    assert path.read_bytes() == line(HEADER)
    writer.close()
    assert writer.published
    assert json.loads(path.read_bytes())["run"] == 2


def test_a_discarded_trace_leaves_the_path_as_it_was(tmp_path: Path) -> None:
    path = write_lines(tmp_path / "t.jsonl", line(HEADER))
    writer = TraceWriter(path)
    writer.write({"type": "event"})
    writer.discard()
    assert path.read_bytes() == line(HEADER)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.jsonl"]
    fresh = TraceWriter(tmp_path / "new.jsonl")
    fresh.discard()
    assert not (tmp_path / "new.jsonl").exists()


def test_a_trace_may_replace_an_empty_file_or_a_trace_and_nothing_else(tmp_path: Path) -> None:
    ok = [
        write_lines(tmp_path / "empty.jsonl"),
        write_lines(tmp_path / "trace.jsonl", line(HEADER)),
        write_lines(tmp_path / "headless.jsonl", line({"type": "it", "t": 0})),
        write_lines(tmp_path / "ended.jsonl", line({"type": "end"})),
        write_lines(tmp_path / "event.jsonl", line({"type": "event"})),
        tmp_path / "new.jsonl",
    ]
    for path in ok:
        check_trace_target(path)
    refused = [
        write_lines(tmp_path / "notes.txt", b"my notes\n"),
        write_lines(tmp_path / "list.json", b"[1, 2]\n"),
        write_lines(tmp_path / "other.jsonl", line({**HEADER, "format": "other/1"})),
        write_lines(tmp_path / "kind.jsonl", line({"type": "frame"})),
    ]
    for path in refused:
        with pytest.raises(OutputError, match="is not a subsume trace; refusing to overwrite"):
            check_trace_target(path)
        check_trace_target(path, force=True)


def test_a_long_header_line_is_read_whole_up_to_16_mib_and_no_further(tmp_path: Path) -> None:
    def header_of(size: int) -> bytes:
        first = line({**HEADER, "note": ""})
        return line({**HEADER, "note": "x" * (size - len(first))})

    long = write_lines(tmp_path / "long.jsonl", header_of(1024 * 1024))
    check_trace_target(long)
    # Over the probe, the line is cut short: it reads as junk, and the file is kept.
    huge = write_lines(tmp_path / "huge.jsonl", header_of(trace.HEADER_PROBE_BYTES + 1024))
    with pytest.raises(OutputError, match="is not a subsume trace; refusing to overwrite"):
        check_trace_target(huge)


def test_a_first_record_must_be_this_format_s_header_whatever_sorts_before_or_after(
    tmp_path: Path,
) -> None:
    for first in (
        {"type": "event", "format": TRACE_FORMAT, "t": 0.0},  # sorts before "header"
        {"type": "it", "format": TRACE_FORMAT, "t": 0.0},  # after it
        {**HEADER, "format": "subsume-trace/0"},
        {**HEADER, "format": "subsume-trace/2"},
    ):
        path = write_lines(tmp_path / "h.jsonl", line(first))
        assert refusal(path) == f"{path}:1: not a subsume trace (no '{TRACE_FORMAT}' header)"
        replaceable = first["type"] != "header"  # a headerless trace's records may be replaced
        if not replaceable:
            with pytest.raises(OutputError, match="is not a subsume trace"):
                check_trace_target(path)


class Reading(float):
    """A float of a type of its own (what a sensor library may hand a behaviour)."""


class Opaque:
    pass


def test_a_float_of_another_type_is_rounded_too_and_other_values_pass_as_they_are(
    tmp_path: Path,
) -> None:
    writer = TraceWriter(tmp_path / "t.jsonl")
    writer.write({"type": "event", "r": Reading(0.123456789), "bad": Reading("nan")})
    writer.write({"type": "event", "nested": ({"r": [Reading(2 / 3)]},)})
    writer.close()
    assert (tmp_path / "t.jsonl").read_bytes().splitlines() == [
        b'{"bad":null,"r":0.12346,"type":"event"}',
        b'{"nested":[{"r":[0.66667]}],"type":"event"}',
    ]
    assert trace._round({"o": (o := Opaque())}) == {"o": o}


def test_nothing_is_written_once_the_trace_is_closed(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    writer = TraceWriter(path)
    writer.write(HEADER, exact=True)
    writer.close()
    digest = writer.sha256()
    writer.write({"type": "event", "t": 1.0})
    writer.write_iteration(1, 1.0, None, [], [], None, "stop", (0.0, 0.0), False)
    writer.publish()
    writer.close()
    assert read_trace(path) == (HEADER, [])
    assert writer.sha256() == digest and writer.published


def test_motor_powers_of_a_float_type_of_their_own_are_rounded_as_floats(tmp_path: Path) -> None:
    writer = TraceWriter(tmp_path / "t.jsonl")
    writer.write_iteration(1, 0.05, None, [], [], "a", "m", (Reading(0.123456), 1), False)
    writer.close()
    assert json.loads((tmp_path / "t.jsonl").read_bytes())["motor"] == [0.12346, 1]
