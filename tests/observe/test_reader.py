"""The one reader of traces: each record checked once, and folds that share one pass."""

from __future__ import annotations

import json
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest_data import SIM_ARGS, make_trace

from subsume.cli import main
from subsume.observe import reader
from subsume.observe.explain import explain_at
from subsume.observe.reader import Iteration, read
from subsume.observe.trace_data import TraceArrays, load_trace
from subsume.observe.trace_stats import RunStats, WindowAt, load_stats, load_window


@pytest.fixture(scope="module")
def trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_trace(tmp_path_factory.mktemp("reader"), "t", *SIM_ARGS)


@pytest.fixture(scope="module")
def lines(trace: Path) -> list[str]:
    return trace.read_text(encoding="utf-8").splitlines()


def _write(path: Path, lines: list[str]) -> Path:
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_several_folds_share_one_pass_and_each_gives_what_it_gives_alone(
    trace: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    opened: list[Path] = []
    real = reader.iter_trace

    def counted(path: Path) -> Any:
        opened.append(path)
        return real(path)

    monkeypatch.setattr(reader, "iter_trace", counted)
    stats, window = read(trace, RunStats(), WindowAt(12.5))
    assert len(opened) == 1
    assert stats == load_stats(trace)
    alone = load_window(trace, 12.5)
    assert (window.index, window.iterations, window.streak) == (
        alone.index,
        alone.iterations,
        alone.streak,
    )
    loaded = load_trace(trace)
    i = loaded.index_at(12.5)
    assert window.data.k.tolist() == alone.data.k.tolist() == loaded.k[i - 1 : i + 1].tolist()


def test_a_fold_is_any_object_with_start_add_and_finish(trace: Path) -> None:
    class Winners:
        def start(self, head: reader.Head) -> None:
            self.names = head.names
            self.seen: set[str | None] = set()

        def add(self, record: reader.Record) -> None:
            if isinstance(record, Iteration):
                self.seen.add(record.winner)

        def finish(self) -> set[str | None]:
            return self.seen

    assert read(trace, Winners()) == set(load_trace(trace).winners)


def test_a_header_without_a_period_takes_it_from_the_first_two_iterations(
    lines: list[str], tmp_path: Path
) -> None:
    header = json.loads(lines[0])
    header["control_period_s"] = 0
    early = json.dumps({"type": "event", "t": 0.0, "kind": "note"})
    path = _write(tmp_path / "p.jsonl", [json.dumps(header), early, *lines[1:]])
    data = read(path, TraceArrays())
    assert data.period_s == pytest.approx(0.05)
    assert data.events[0].kind == "note" and data.events[0].index == 0
    window = load_window(path, 3.0)
    assert window.data.t.tolist() == data.t[58:60].tolist()
    assert explain_at(window.data, 3.0).k == explain_at(data, 3.0).k == 60


def _repeated(trace: Path, path: Path, times: int) -> Path:
    """The run ``times`` over, its ``k`` and ``t`` running on (as bench_trace_memory.py)."""
    lines = trace.read_text(encoding="utf-8").splitlines()
    body = [json.loads(x) for x in lines[1:-1]]
    span_k = max(r["k"] for r in body if r["type"] == "it")
    out = [lines[0]]
    for n in range(times):
        for rec in body:
            shifted = {**rec, "t": round(rec["t"] + n * span_k * 0.05, 6)}
            if rec["type"] == "it":
                shifted["k"] = rec["k"] + n * span_k
            out.append(json.dumps(shifted, separators=(",", ":"), sort_keys=True))
    return _write(path, [*out, lines[-1]])


@pytest.mark.parametrize(
    "explain",
    [lambda p: load_stats(p), lambda p: load_window(p, 100.0)],
    ids=["summary", "at"],
)
def test_explain_keeps_less_than_a_fifth_of_the_trace_in_memory(
    explain: Callable[[Path], object], trace: Path, tmp_path: Path
) -> None:
    big = _repeated(trace, tmp_path / "big.jsonl", 20)  # 4 MB, 12,000 iterations
    tracemalloc.start()
    try:
        explain(big)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # Python's allocations: loading the arrays (load_trace) peaks at about 0.8x.
    assert peak < 0.2 * big.stat().st_size


# -- hostile traces: a located line, exit 2, in every command that reads one -------------------

COMMANDS = {
    "explain": ["explain"],
    "explain --at": ["explain", "--at", "0.2"],
    "plot": ["plot", "-o", "OUT.png"],
    "export": ["export", "-o", "OUT.mcap"],
}


def _main(command: str, path: Path, tmp_path: Path) -> int:
    args = [a.replace("OUT", str(tmp_path / "out")) for a in COMMANDS[command]]
    return main([args[0], str(path), *args[1:]])


def _it(lines: list[str], line: int, **fields: Any) -> list[str]:
    """The trace with fields of its record at ``line`` (1-based) replaced."""
    rec = json.loads(lines[line - 1])
    assert rec["type"] == "it"
    rec.update(fields)
    return [*lines[: line - 1], json.dumps(rec), *lines[line:]]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"winner": "ghost"}, "winner: 'ghost' is not a behaviour of this trace"),
        ({"winner": 7}, "winner: 7 is not a behaviour of this trace"),
        ({"t": 1e308}, "t: 1e+308 s is not a time of a run (at most 1e+12 s)"),
        ({"t": -1e308}, "t: -1e+308 s is not a time of a run (at most 1e+12 s)"),
        ({"k": 1e300}, "k: not an iteration number (1e+300)"),
        ({"motor": "fast"}, "motor: not two powers ('fast')"),
        ({"sensors": {"range": "far"}}, "sensors.range: not a reading ('far')"),
        ({"proposals": {"random_walk": {}}}, "proposals.random_walk: not a move or two powers"),
    ],
)
def test_a_record_with_a_bad_field_is_one_located_line_and_exit_2(
    command: str,
    fields: dict[str, Any],
    message: str,
    lines: list[str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = _write(tmp_path / "bad.jsonl", _it(lines, 5, **fields))
    assert _main(command, path, tmp_path) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"subsume: {path}:5: {message}")
    assert err.count("\n") == 1
    assert not list(tmp_path.glob("out*"))


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("t", [1e308, -1e308])
def test_an_event_at_an_absurd_time_is_one_located_line(
    command: str, t: float, lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    event = json.dumps({"type": "event", "t": t, "kind": "x"})
    path = _write(tmp_path / "bad.jsonl", [*lines[:3], event, *lines[3:]])
    assert _main(command, path, tmp_path) == 2
    assert capsys.readouterr().err == (
        f"subsume: {path}:4: t: {t:g} s is not a time of a run (at most 1e+12 s)\n"
    )


def test_a_seed_past_64_bits_is_refused_by_whatif_and_still_explained(
    lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Read back as a float (1e+30), a run again placed another arena, and whatif said the
    # arena file had changed; it is read exactly now, and whatif refuses what it cannot pass
    # on to the simulator as a seed.
    header = json.loads(lines[0])
    header["seed"] = 10**30
    path = _write(tmp_path / "seed.jsonl", [json.dumps(header), *lines[1:]])
    assert main(["whatif", str(path)]) == 2
    out, err = capsys.readouterr()
    assert (out, err) == (
        "",
        f"subsume: {path}:1: seed: {10**30} is not a seed this version reads back exactly (an"
        " integer from -2**63 to 2**64 - 1); record the run again with a smaller --seed\n",
    )
    assert main(["explain", str(path)]) == 0
    assert f"seed {10**30}" in capsys.readouterr().out


@pytest.mark.parametrize("period", ["fast", -0.05, 1e308])
def test_a_header_period_that_is_no_period_is_refused_at_line_1(
    period: Any, lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    header = json.loads(lines[0])
    header["control_period_s"] = period
    path = _write(tmp_path / "period.jsonl", [json.dumps(header), *lines[1:]])
    assert main(["explain", str(path), "--at", "1"]) == 2
    assert capsys.readouterr().err == (
        f"subsume: {path}:1: control_period_s: not a period in seconds ({period!r})\n"
    )
