"""robot4 does its assignment in the default arena: finds bulbs, never touches buckets."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from conftest import REPO

from subsume.backends.sim.backend import SimBackend
from subsume.cli import main
from subsume.core.files import load_arena, load_robot
from subsume.core.result import RunResult
from subsume.core.session import Session
from subsume.core.trace import read_trace
from subsume.core.vtime import run_virtual

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")
ARENA = load_arena(REPO / "sims" / "arena.yaml")
SEEDS = range(20)


def episode(seed: int, duration: float = 300.0) -> RunResult:
    backend = SimBackend(ROBOT4, ARENA, seed=seed)
    return run_virtual(Session(ROBOT4, backend=backend, seed=seed, duration_s=duration).run())


@pytest.fixture(scope="module")
def episodes() -> list[RunResult]:
    return [episode(seed) for seed in SEEDS]


def test_robot4_reaches_a_bulb_in_at_least_90_percent_of_episodes(
    episodes: list[RunResult],
) -> None:
    reached = [r.metrics["bulbs_reached"] >= 1 for r in episodes]
    assert sum(reached) / len(reached) >= 0.9, [r.backend for r in episodes]


def test_robot4_never_touches_a_bucket_in_20_episodes(episodes: list[RunResult]) -> None:
    touched = [r.metrics["bucket_contacts"] > 0 for r in episodes]
    assert sum(touched) == 0, [r.backend for r in episodes]


def test_every_layer_takes_control_at_some_point(episodes: list[RunResult]) -> None:
    for name in ("bucket_avoidance", "slip_recovery", "goal_seeking", "random_walk"):
        assert sum(r.wins[name] for r in episodes) > 0, name


def run_traced(tmp_path: Path, seed: int, name: str) -> Path:
    path = tmp_path / name
    backend = SimBackend(ROBOT4, ARENA, seed=seed)
    run_virtual(Session(ROBOT4, backend=backend, seed=seed, duration_s=30.0, trace=path).run())
    return path


def test_the_same_seed_gives_a_byte_identical_trace(tmp_path: Path) -> None:
    a = run_traced(tmp_path, 4, "a.jsonl").read_bytes()
    b = run_traced(tmp_path, 4, "b.jsonl").read_bytes()
    assert a == b


def test_different_seeds_give_different_traces(tmp_path: Path) -> None:
    a = run_traced(tmp_path, 4, "a.jsonl").read_bytes()
    b = run_traced(tmp_path, 5, "b.jsonl").read_bytes()
    assert a != b


def test_the_trace_has_a_header_one_line_per_iteration_and_an_end(tmp_path: Path) -> None:
    header, records = read_trace(run_traced(tmp_path, 2, "t.jsonl"))
    assert header["seed"] == 2
    assert header["robot"] == "robot4"
    assert header["backend"]["arena"]["lamps"]
    its = [r for r in records if r["type"] == "it"]
    assert len(its) == 30 * 20
    assert [r["k"] for r in its] == list(range(1, 601))
    first = its[0]
    assert set(first) >= {"t", "pose", "sensors", "proposals", "winner", "motor"}
    assert set(first["proposals"]) == {b.name for b in ROBOT4.behaviours}
    assert len(first["sensors"]["light"]) == 4
    assert records[-1]["type"] == "end"
    assert records[-1]["iterations"] == 600


def test_run_json_reports_the_summary_and_the_trace_digest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace = tmp_path / "run.jsonl"
    robot = str(REPO / "robots" / "robot4.yaml")
    code = main(["run", robot, "--seed", "1", "--duration", "20", "--trace", str(trace), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("seed", "sim_time_s", "wall_time_s", "bulbs_reached", "bucket_contacts"):
        assert key in out
    _, records = read_trace(trace)
    events = [r for r in records if r["type"] == "event"]
    # Seed 1, 20 s: one bulb at 11.98 s, and slip recovery finds the robot stuck at 14.5 s
    # and, the first recovery not enough, again at 16.0 s and 18.0 s.
    stuck = [e for e in events if e["kind"] == "stuck"]
    bulbs = [e for e in events if e["kind"] == "bulb_reached"]
    assert [e["t"] for e in stuck] == [14.5, 16.0, 18.0] and [e["t"] for e in bulbs] == [11.98]
    assert out["stuck_events"] == len(stuck) == out["metrics"]["stuck_events"]
    assert out["bulbs_reached"] == len(bulbs) and out["first_bulb_s"] == bulbs[0]["t"]
    assert out["control_share"]["slip_recovery"] > 0  # it drove, once stuck
    assert out["sim_time_s"] == pytest.approx(20.0)
    assert abs(sum(out["control_share"].values()) - 1.0) < 1e-6
    assert out["trace"] == str(trace)
    assert out["trace_sha256"] == hashlib.sha256(trace.read_bytes()).hexdigest()


def test_run_plot_draws_the_run_from_its_trace(tmp_path: Path) -> None:
    robot = str(REPO / "robots" / "robot4.yaml")
    trace, png = tmp_path / "run.jsonl", tmp_path / "run.png"
    assert main(["run", robot, "--duration", "5", "--trace", str(trace), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_plot_without_a_trace_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = str(REPO / "robots" / "robot4.yaml")
    assert main(["run", robot, "--duration", "1", "--plot", str(tmp_path / "x.png")]) == 2
    assert capsys.readouterr().err.strip() == (
        "subsume: --plot needs --trace FILE: the plot is drawn from the trace"
    )
