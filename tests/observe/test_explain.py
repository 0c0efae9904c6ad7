"""``subsume explain``: the winner at an instant and the run's summary agree with the trace."""

from __future__ import annotations

import itertools
import json
import re
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from conftest_data import REPO, SIM_ARGS, bad_traces, end_record, iterations, make_trace

from subsume.cli import main
from subsume.core.trace import read_trace
from subsume.observe.explain import explain_at, summarize
from subsume.observe.trace_data import load_trace


@pytest.fixture(scope="module")
def trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_trace(tmp_path_factory.mktemp("explain"), "sim", *SIM_ARGS)


def _explain(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    assert main(["explain", *args]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return captured.out


def _first_of_each_winner(its: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One iteration in the middle of the first stretch of each winner, and a gated one."""
    picked: dict[str | None, dict[str, Any]] = {}
    start = 0
    for i in range(1, len(its) + 1):
        if i < len(its) and its[i]["winner"] == its[start]["winner"]:
            continue
        picked.setdefault(its[start]["winner"], its[(start + i - 1) // 2])
        start = i
    gated = next(r for r in its if r["gated"])
    return [*picked.values(), gated]


def test_explain_at_names_the_winner_of_the_trace_line(
    trace: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    its = iterations(trace)
    chosen = _first_of_each_winner(its)
    assert len({r["winner"] for r in chosen}) == 4  # all four behaviours win at some point
    for rec in chosen:
        for at in (rec["t"], rec["t"] + 0.02):  # the instant, and between two iterations
            out = _explain(capsys, str(trace), "--at", str(at))
            assert f"control iteration {rec['k']} of {len(its)}" in out.splitlines()[0]
            winner = re.search(r"^winner: (\S+) \(priority (\d+)\)", out, re.M)
            assert winner is not None, out
            assert winner.group(1) == rec["winner"]
            assert f"move {rec['move']}," in out
            left, right = rec["motor"]
            assert f"motors [{left:.2f}, {right:.2f}]" in out
            # Every layer is listed, in priority order, with its proposal or silence.
            layers = re.findall(r"^ [ >]\s*(\d+)  (\S+)\s+(silent|proposes [^\s:]+)", out, re.M)
            assert [int(p) for p, _, _ in layers] == sorted(
                (int(p) for p, _, _ in layers), reverse=True
            )
            for _, name, what in layers:
                proposal = rec["proposals"][name]
                assert what == ("silent" if proposal is None else f"proposes {proposal}")
            if rec["gated"]:
                assert "so the motors are off this iteration" in out


def test_explain_at_reports_inputs_and_duty(trace: Path) -> None:
    data = load_trace(trace)
    its = iterations(trace)
    for rec in its[::37]:
        e = explain_at(data, rec["t"])
        assert (e.k, e.winner, e.gated) == (rec["k"], rec["winner"], rec["gated"])
        assert e.sensors == rec["sensors"]
        if e.winner == "goal_seeking":
            assert [(i.slot, i.value) for i in e.inputs] == [("light", rec["sensors"]["light"])]
            assert e.duty is not None
            assert e.duty.gated == (e.duty.streak % 3 == 0)
        if e.winner == "slip_recovery":
            slots = {i.slot: i for i in e.inputs}
            assert slots["encoder"].value == rec["sensors"]["encoder"]
            assert slots["drive"].value["k"] == rec["k"] - 1


def test_the_summary_matches_the_trace(trace: Path, capsys: pytest.CaptureFixture[str]) -> None:
    its = iterations(trace)
    end = end_record(trace)
    wins = Counter(r["winner"] or "none" for r in its)
    summary = json.loads(_explain(capsys, str(trace), "--json"))
    shares = {s["name"]: s for s in summary["shares"]}
    for name, count in wins.items():
        assert shares[name]["iterations"] == count
        assert shares[name]["share"] == pytest.approx(count / len(its), abs=1e-6)
        assert shares[name]["share"] == pytest.approx(end["control_share"][name], abs=1e-5)
    changes = sum(1 for a, b in itertools.pairwise(its) if a["winner"] != b["winner"])
    assert summary["handovers"] == changes
    assert summary["gated"] == sum(r["gated"] for r in its)
    events = [json.loads(line) for line in trace.read_text().splitlines()]
    kinds = Counter(r["kind"] for r in events if r["type"] == "event")
    assert summary["event_counts"] == dict(kinds)

    text = _explain(capsys, str(trace))
    for name, count in wins.items():
        line = next(line for line in text.splitlines() if f"  {name}  " in line)
        assert f"{count / len(its) * 100:5.1f}%" in line
        assert f"{count:>6} it" in line
    assert f"hand-overs: {changes}" in text
    assert f"events: {sum(kinds.values())} (" in text
    first_bulb = next(r for r in events if r.get("kind") == "bulb_reached")
    assert f"{first_bulb['t']:.2f} s bulb_reached" in text


def test_longest_stretch(trace: Path) -> None:
    its = iterations(trace)
    best: dict[str, int] = {}
    run = 1
    for a, b in zip(its, [*its[1:], None], strict=False):
        if b is not None and b["winner"] == a["winner"]:
            run += 1
            continue
        best[a["winner"]] = max(best.get(a["winner"], 0), run)
        run = 1
    summary = summarize(load_trace(trace))
    for share in summary.shares:
        assert share.longest_s == pytest.approx(best[share.name] * 0.05)


@pytest.mark.parametrize("at", ["31", "-1", "soon"])
def test_a_time_outside_the_run_is_a_usage_error(
    at: str, trace: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        code = main(["explain", str(trace), "--at", at])
    except SystemExit as exc:  # argparse rejects what is not a time at all
        code = int(exc.code or 0)
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err, "an error message"
    assert "--at" in err[-1]


@pytest.mark.parametrize("kind", ["missing", "truncated", "not-a-trace"])
def test_bad_input_is_one_line_and_exit_2(
    kind: str, trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = bad_traces(tmp_path, trace)[kind]
    for extra in ([], ["--at", "3"]):
        assert main(["explain", str(bad), *extra]) == 2
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1, captured.err
        assert lines[0].startswith("subsume: ")
        assert str(bad) in lines[0]
        assert captured.out == ""


def test_a_fake_backend_trace_is_explained_without_pose(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = make_trace(tmp_path, "fake", "--backend", "fake", "--duration", "2")
    capsys.readouterr()
    out = _explain(capsys, str(fake), "--at", "1")
    assert "winner: " in out
    assert "pose:" not in out
    assert "fake backend" in _explain(capsys, str(fake))


def test_the_explain_excerpts_of_observing_md_are_what_it_prints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Regenerate them with the commands their markers name when the simulation changes."""
    page = (REPO / "docs" / "observing.md").read_text(encoding="utf-8")
    blocks = re.findall(r"<!-- output: (subsume explain [^>]*?) -->\n```text\n(.*?)```", page, re.S)
    assert len(blocks) == 3
    trace = make_trace(tmp_path, "t", "--seed", "1", "--duration", "120")
    capsys.readouterr()
    for marker, shown in blocks:
        part = marker.endswith("(two lines of it)")
        args = marker.removesuffix(" (two lines of it)").split()[2:]
        args = [str(trace) if a == "/tmp/t.jsonl" else a for a in args]
        out = _explain(capsys, *args).replace(str(trace), "/tmp/t.jsonl")
        if part:
            assert all(line in out.splitlines() for line in shown.splitlines()), marker
        else:
            assert out == shown, marker


def test_each_behaviour_type_explains_itself_with_the_run_s_own_params() -> None:
    from subsume.behaviours.proximity_avoid import ProximityAvoid, ProximityAvoidParams
    from subsume.core.behaviour import Moment

    params = ProximityAvoidParams(threshold_m=0.3, clear_m=0.45, turn_past_s=0.7)
    turning = Moment(10.0, "spin_left", {"range": [0.4, 0.8]})
    assert ProximityAvoid.explain(params, turning).endswith(
        "turning until both clear clear_m 0.45 m"
    )
    past = Moment(10.0, "spin_left", {"range": [0.6, 0.8]})
    assert ProximityAvoid.explain(params, past).endswith("turning a little past (0.7 s)")


def test_a_behaviour_whose_run_returns_is_finished_in_the_trace_and_in_explain(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    module = tmp_path / "early.py"
    module.write_text(
        "import asyncio\nimport subsume\n\n\n"
        "@subsume.register('three_seconds')\n"
        "class ThreeSeconds(subsume.Behaviour[subsume.NoParams]):\n"
        "    async def run(self) -> None:\n"
        "        self.propose('forward')\n"
        "        await asyncio.sleep(3.0)\n"
    )
    robot = tmp_path / "early.yaml"
    robot.write_text(
        "robot: early\nplugins: [early]\n"
        "motor:\n  moves: {forward: [0.5, 0.5]}\n"
        "behaviours:\n  - {name: brief, type: three_seconds, priority: 1}\n"
        f"backend: {{type: sim, arena: {REPO / 'sims' / 'arena.yaml'}}}\n"
    )
    trace = tmp_path / "t.jsonl"
    assert main(["run", str(robot), "--duration", "5", "--trace", str(trace)]) == 0
    capsys.readouterr()
    done = [r for r in read_trace(trace)[1] if r.get("kind") == "done"]
    assert [(r["behaviour"], r["t"]) for r in done] == [("brief", 3.0)]
    text = _explain(capsys, str(trace), "--at", "4")
    assert "brief  finished" in text
    assert "its run() returned at 3 s" in text


def test_a_trace_on_the_monotonic_clock_is_explained_in_seconds_from_the_start(
    trace: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A serial run's loop runs on the monotonic clock: its records say t = 1184.08 s and on.
    # The same run, so shifted, reads the same in explain, by seconds from the start.
    shifted = tmp_path / "shifted.jsonl"
    with trace.open() as src, shifted.open("w") as dst:
        for line in src:
            rec = json.loads(line)
            if "t" in rec:
                rec["t"] += 1184.03
            dst.write(json.dumps(rec) + "\n")
    for extra in ([], ["--at", "12.5"], ["--at", "0"]):
        want = _explain(capsys, str(trace), *extra).replace(str(trace), "TRACE")
        got = _explain(capsys, str(shifted), *extra).replace(str(shifted), "TRACE")
        assert _rounded(got) == _rounded(want)
    assert "1184" not in _explain(capsys, str(shifted))
    data = load_trace(shifted)
    assert data.origin_s == pytest.approx(1184.03)
    assert data.t[0] == pytest.approx(data.period_s)


def _rounded(text: str) -> str:
    """Numbers to 2 decimals: shifting by 1184.03 and back moves the last bits of a time."""
    return re.sub(r"\d+\.\d+", lambda m: f"{float(m.group()):.2f}", text)


def test_the_summary_read_in_one_pass_is_the_summary_of_the_loaded_trace(
    trace: Path, tmp_path: Path
) -> None:
    from subsume.observe.trace_stats import load_stats

    text = trace.read_text()
    cut = tmp_path / "cut.jsonl"  # no end record: the duration comes from the last iteration
    cut.write_text("".join(text.splitlines(keepends=True)[:-1]))
    other = make_trace(
        tmp_path, "other", "--seed", "1", "--duration", "20", "--set", "motor.duty=[]"
    )
    for path in (trace, cut, other):
        assert summarize(load_stats(path)) == summarize(load_trace(path))
    stats = load_stats(trace)
    assert stats.handovers() > 5 and stats.gated_count() > 0


def test_explain_at_read_in_one_pass_is_explain_at_of_the_loaded_trace(
    trace: Path, tmp_path: Path
) -> None:
    from subsume.observe.explain import explain_trace_at

    lines = trace.read_text().splitlines(keepends=True)
    cut = tmp_path / "cut.jsonl"  # no end record
    cut.write_text("".join(lines[:-1]))
    data = load_trace(trace)
    instants = [0.0, 0.01, 29.99, *(float(t) + d for t in data.t[::97] for d in (0.0, 0.02))]
    instants += [float(data.t[i]) for i in range(data.n) if data.gated[i]][:3]
    for path in (trace, cut):
        loaded = load_trace(path)
        for at in instants:
            assert explain_trace_at(path, at) == explain_at(loaded, at), at
