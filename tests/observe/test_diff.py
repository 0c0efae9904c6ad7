"""``subsume diff`` and ``subsume whatif``: the first divergence of two runs, found exactly."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from conftest_data import REPO, ROBOT4, SIM_ARGS, bad_traces, iterations, make_trace

from subsume.cli import main
from subsume.observe.diff import diff_traces, plot_diff
from subsume.observe.trace_data import load_trace

THRESHOLD = "behaviours.bucket_avoidance.params.threshold_m"


def robot_copy(folder: Path, threshold_m: float = 0.40) -> Path:
    """robot4 in ``folder`` with its arena named absolutely and its bucket threshold set."""
    text = ROBOT4.read_text(encoding="utf-8")
    assert "threshold_m: 0.40," in text and "arena: ../sims/arena.yaml" in text
    text = text.replace("threshold_m: 0.40,", f"threshold_m: {threshold_m:.2f},")
    text = text.replace("arena: ../sims/arena.yaml", f"arena: {REPO / 'sims' / 'arena.yaml'}")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "robot4.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def run(robot: Path, trace: Path, *extra: str) -> Path:
    assert main(["run", str(robot), *SIM_ARGS, *extra, "--trace", str(trace), "--json"]) == 0
    return trace


@pytest.fixture(scope="module")
def traces(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("diff")
    return {
        "a": make_trace(tmp, "a", *SIM_ARGS),
        "again": make_trace(tmp, "again", *SIM_ARGS),
        "changed": run(robot_copy(tmp / "changed", 0.45), tmp / "changed.jsonl"),
    }


def _diff(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    code = main(["diff", *(str(a) for a in args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def first_divergence(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> int:
    """By hand, from the raw records: the first iteration whose winner or powers differ."""
    for i, (ra, rb) in enumerate(zip(a, b, strict=True)):
        if ra["winner"] != rb["winner"] or ra["motor"] != rb["motor"]:
            return i
    raise AssertionError("the runs never diverge")


def test_two_runs_of_the_same_robot_and_seed_are_identical(
    traces: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _diff(capsys, traces["a"], traces["again"])
    assert (code, err) == (0, "")
    assert "identical: the same iterations, events and results" in out
    diff = diff_traces(load_trace(traces["a"]), load_trace(traces["again"]))
    assert diff.identical and diff.divergence is None and diff.first_record_difference is None


def test_a_one_parameter_change_diverges_at_the_first_differing_iteration(
    traces: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    a, b = iterations(traces["a"]), iterations(traces["changed"])
    i = first_divergence(a, b)
    assert a[:i] and [r["winner"] for r in a[:i]] == [r["winner"] for r in b[:i]]

    code, out, err = _diff(capsys, traces["a"], traces["changed"], "--json")
    assert (code, err) == (1, "")
    report = json.loads(out)
    d = report["divergence"]
    assert (d["index"], d["k"], d["t_s"]) == (i, a[i]["k"], a[i]["t"])
    assert d["a"]["winner"] == a[i]["winner"] and d["b"]["winner"] == b[i]["winner"]
    assert d["a"]["motor"] == a[i]["motor"] and d["b"]["motor"] == b[i]["motor"]
    assert d["proposals"] == {
        name: {"a": a[i]["proposals"][name], "b": b[i]["proposals"][name]}
        for name in a[i]["proposals"]
    }
    # The raised threshold makes bucket avoidance take over earlier.
    assert d["b"]["winner"] == "bucket_avoidance"
    assert not report["identical"]


def test_a_window_compares_only_that_stretch_and_numbers_iterations_as_the_traces_do(
    traces: dict[str, Path],
) -> None:
    a, b = iterations(traces["a"]), iterations(traces["changed"])
    i = first_divergence(a, b)
    t = a[i]["t"]
    before = (0.0, a[i - 1]["t"])  # up to the iteration before the runs part
    early = diff_traces(
        load_trace(traces["a"], window=before), load_trace(traces["changed"], window=before)
    )
    assert early.divergence is None and early.window == before
    assert early.iterations == (i, i) and not early.control_share
    late = (t, 30.0)
    da, db = load_trace(traces["a"], window=late), load_trace(traces["changed"], window=late)
    assert da.n == len([r for r in a if r["t"] >= t]) and da.window == late
    diff = diff_traces(da, db)
    assert diff.divergence is not None and diff.divergence.index == 0
    assert diff.divergence.k == a[i]["k"] and diff.skipped == a[i]["k"] - 1
    whole = load_trace(traces["a"])
    assert (da.lit_lamp == whole.lit_lamp[i:]).all()
    # A bulb reached before a window lights the next lamp in it (seed 3: at 14.05 s).
    w = load_trace(traces["a"], window=(20.0, 30.0))
    assert whole.lit_lamp[0] != whole.lit_lamp[-1]
    assert set(w.lit_lamp.tolist()) == {int(whole.lit_lamp[-1])}
    assert da.control_share() != whole.control_share()


def test_the_diff_reports_control_share_metrics_and_event_counts_that_changed(
    traces: dict[str, Path],
) -> None:
    da, db = load_trace(traces["a"]), load_trace(traces["changed"])
    diff = diff_traces(da, db)
    share_a, share_b = da.control_share(), db.control_share()
    assert {c.name: (c.a, c.b) for c in diff.control_share} == {
        name: (share_a.get(name), share_b.get(name))
        for name in {*share_a, *share_b}
        if share_a.get(name) != share_b.get(name)
    }
    counts_a, counts_b = da.event_counts(), db.event_counts()
    assert {c.name: (c.a, c.b) for c in diff.events} == {
        kind: (counts_a.get(kind, 0), counts_b.get(kind, 0))
        for kind in {*counts_a, *counts_b}
        if counts_a.get(kind, 0) != counts_b.get(kind, 0)
    }
    assert da.end is not None and db.end is not None
    assert diff.metrics
    for c in diff.metrics:
        assert (c.a, c.b) == (lookup(da.end, c.name), lookup(db.end, c.name))
        assert c.a != c.b


def lookup(record: dict[str, Any], dotted: str) -> Any:
    """``record["metrics"]["x"]`` for ``"metrics.x"``."""
    value: Any = record
    for part in dotted.split("."):
        value = value.get(part)
    return value


def test_every_number_of_the_end_record_is_compared_nested_ones_too(
    traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = traces["a"].read_text(encoding="utf-8").splitlines()
    end = json.loads(lines[-1])
    end["metrics"] = {"first_bulb_s": 11.82, "bulbs": 1}
    copy = tmp_path / "metrics.jsonl"
    copy.write_text("\n".join([*lines[:-1], json.dumps(end)]) + "\n", encoding="utf-8")
    end["metrics"] = {"first_bulb_s": 12.5, "bulbs": 1}
    other = tmp_path / "other.jsonl"
    other.write_text("\n".join([*lines[:-1], json.dumps(end)]) + "\n", encoding="utf-8")

    code, out, _ = _diff(capsys, copy, other, "--json")
    report = json.loads(out)
    assert code == 1 and report["divergence"] is None
    assert report["metrics"] == {"metrics.first_bulb_s": {"a": 11.82, "b": 12.5, "delta": 0.68}}


@pytest.mark.parametrize("kind", ["missing", "truncated", "not-a-trace"])
def test_a_bad_trace_is_a_one_line_error_with_exit_2(
    traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    bad = bad_traces(tmp_path, traces["a"])[kind]
    code, out, err = _diff(capsys, traces["a"], bad)
    assert code == 2 and out == ""
    assert err.startswith(f"subsume: {bad}") and err.count("\n") == 1


def test_the_diff_picture_shows_both_timelines(
    traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from PIL import Image

    png = tmp_path / "diff.png"
    code, out, _ = _diff(capsys, traces["a"], traces["changed"], "-o", png, "--dpi", "50")
    assert code == 1 and f"picture: {png}" in out
    with Image.open(png) as image:
        assert image.size == (450, 130)

    da, db = load_trace(traces["a"]), load_trace(traces["changed"])
    picture = plot_diff(da, db, diff_traces(da, db), tmp_path / "big.png", dpi=200)
    with Image.open(picture.out_path) as image:
        rgb = image.convert("RGB")
        # The middle of every stretch of at least half a second, in each strip, is painted
        # in the colour of that stretch's winner.
        for strip, data in (("a", da), ("b", db)):
            checked = 0
            for stretch in data.stretches():
                if stretch.duration_s < 0.5:
                    continue
                x, y = picture.pixel(strip, (stretch.t_start + stretch.t_end) / 2)
                colour = picture.colours[stretch.winner or "none"]
                assert rgb.getpixel((x, y)) == _rgb(colour), (strip, stretch)
                checked += 1
            assert checked >= 3


def _rgb(hex_colour: str) -> tuple[int, int, int]:
    return (int(hex_colour[1:3], 16), int(hex_colour[3:5], 16), int(hex_colour[5:7], 16))


# -- whatif ------------------------------------------------------------------------------------


def _whatif(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    code = main(["whatif", *(str(a) for a in args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_whatif_without_a_change_reproduces_the_trace_byte_for_byte(
    traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    again = tmp_path / "again.jsonl"
    code, out, err = _whatif(capsys, traces["a"], "--trace", again)
    assert (code, err) == (0, "")
    assert "identical" in out
    assert again.read_bytes() == traces["a"].read_bytes()


def test_whatif_with_a_change_runs_what_the_changed_robot_file_runs(
    traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_trace = tmp_path / "whatif.jsonl"
    code, out, err = _whatif(
        capsys, traces["a"], "--set", f"{THRESHOLD}=0.45", "--trace", out_trace
    )
    assert (code, err) == (1, "")
    assert iterations(out_trace) == iterations(traces["changed"])
    i = first_divergence(iterations(traces["a"]), iterations(out_trace))
    t = iterations(traces["a"])[i]["t"]
    assert f"first divergence at {t:.2f} s (iteration {i + 1})" in out
    header = json.loads(out_trace.read_text(encoding="utf-8").splitlines()[0])
    assert header["whatif"] == {"trace": str(traces["a"]), "set": [f"--set {THRESHOLD}=0.45"]}


def test_whatif_refuses_a_run_whose_robot_file_changed_since(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = robot_copy(tmp_path / "robot")
    trace = run(robot, tmp_path / "t.jsonl")
    robot_copy(tmp_path / "robot", 0.42)
    capsys.readouterr()
    code, out, err = _whatif(capsys, trace)
    assert (code, out) == (2, "")
    assert err == (
        f"subsume: {trace}: the robot file {robot} changed since this run (its config digest"
        " differs from the trace's config_sha256); restore it, or record a new trace\n"
    )


def test_whatif_refuses_a_run_whose_arena_file_changed_since(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arena = tmp_path / "arena.yaml"
    text = (REPO / "sims" / "arena.yaml").read_text(encoding="utf-8")
    arena.write_text(text, encoding="utf-8")
    trace = run(robot_copy(tmp_path / "robot"), tmp_path / "t.jsonl", "--arena", str(arena))
    assert "{position_m: [1.35, 2.35]}" in text
    arena.write_text(text.replace("{position_m: [1.35, 2.35]}", "{position_m: [1.40, 2.35]}"))
    capsys.readouterr()
    code, out, err = _whatif(capsys, trace)
    assert (code, out) == (2, "")
    assert err == (
        f"subsume: {trace}: the arena file {arena} changed since this run (the arena it places"
        " for this seed is not the trace's); restore it, or record a new trace\n"
    )


@pytest.mark.parametrize(
    ("backend", "said"),
    [("serial", "a run on the robot (serial backend)"), ("fake", "not simulated (fake backend)")],
)
def test_whatif_refuses_a_run_that_was_not_simulated(
    traces: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    backend: str,
    said: str,
) -> None:
    lines = traces["a"].read_text(encoding="utf-8").splitlines()
    header = json.loads(lines[0])
    header["backend"] = {"type": backend}
    trace = tmp_path / f"{backend}.jsonl"
    trace.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n", encoding="utf-8")
    code, out, err = _whatif(capsys, trace)
    assert (code, out) == (2, "")
    assert err.startswith(f"subsume: {trace}: {said}: only simulated runs can be run again")
    assert err.count("\n") == 1


def test_whatif_reports_a_bad_override_like_batch_does(
    traces: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _whatif(capsys, traces["a"], "--set", "behaviours.nobody.params.x=1")
    assert (code, out) == (2, "")
    assert err.startswith("--set behaviours.nobody.params.x=1: ")
    assert "no behaviour named 'nobody'" in err


def test_the_diff_excerpt_of_observing_md_is_what_it_prints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Regenerate it with the commands of the page's whatif section when the simulation changes."""
    page = (REPO / "docs" / "observing.md").read_text(encoding="utf-8")
    [shown] = re.findall(
        r"<!-- output: subsume diff /tmp/t.jsonl /tmp/w.jsonl -->\n```text\n(.*?)```", page, re.S
    )
    trace = make_trace(tmp_path, "t", "--seed", "1", "--duration", "120")
    changed = tmp_path / "w.jsonl"
    assert main(["whatif", str(trace), "--set", f"{THRESHOLD}=0.45", "--trace", str(changed)]) == 1
    capsys.readouterr()
    code, out, _ = _diff(capsys, trace, changed)
    assert code == 1
    assert out.replace(str(trace), "/tmp/t.jsonl").replace(str(changed), "/tmp/w.jsonl") == shown


def test_diff_from_and_to_compare_only_that_stretch_on_the_command_line(
    traces: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    a, b = iterations(traces["a"]), iterations(traces["changed"])
    i = first_divergence(a, b)
    code, out, err = _diff(capsys, traces["a"], traces["changed"], "--to", a[i - 1]["t"])
    assert err == "" and f"compared: 0.00-{a[i - 1]['t']:.2f} s only" in out
    code, out, _ = _diff(capsys, traces["a"], traces["changed"], "--to", a[i - 1]["t"], "--json")
    assert json.loads(out)["divergence"] is None  # the runs part only after the window
    assert json.loads(out)["window"] == [0.0, a[i - 1]["t"]]
    code, out, _ = _diff(capsys, traces["a"], traces["changed"], "--from", a[i]["t"], "--json")
    report = json.loads(out)
    assert code == 1 and report["divergence"]["k"] == a[i]["k"]
    assert report["divergence"]["index"] == 0  # the window's first iteration
    assert report["window"] == [a[i]["t"], None]  # an open end
    code, out, _ = _diff(capsys, traces["a"], traces["changed"], "--from", a[i]["t"])
    assert f"compared: {a[i]['t']:.2f} s on only" in out


def test_diff_refuses_a_to_before_its_from(
    traces: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = _diff(capsys, traces["a"], traces["again"], "--from", "20", "--to", "10")
    assert code == 2 and err.count("\n") == 1 and "--to 10 is before --from 20" in err
