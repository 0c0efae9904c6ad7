"""subsume batch: the same results on every executor, failures isolated per episode, sweeps,
result files, statistics, and an interrupted batch that keeps what it finished."""

from __future__ import annotations

import asyncio
import contextlib
import csv
import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO, params_line
from pydantic import BaseModel, Field

from subsume.batch.commands import build_plan, run_batch
from subsume.batch.episodes import EpisodeResult, run_episode
from subsume.batch.executors import DaskExecutor, chunk_size
from subsume.batch.summary import (
    Combination,
    Scoring,
    format_table,
    read_results,
    summarize,
    wilson_interval,
    write_results,
)
from subsume.behaviours.random_walk import RandomWalk, RandomWalkParams
from subsume.cli import install_command, main
from subsume.core.behaviour import Inputs, derive_rng
from subsume.missions.base import Metric
from subsume.missions.explore import ExploreMission
from subsume.missions.lamps import LampsMission, LampsMissionConfig

ROBOT4 = REPO / "robots" / "robot4.yaml"
WALLFOLLOWER = REPO / "robots" / "wallfollower.yaml"


class CrashingWalkParams(RandomWalkParams):
    #: Seeds at which building the behaviour fails (so the whole episode fails).
    crash_seeds: list[int] = Field(default_factory=list)
    #: Kill the worker process instead of raising.
    die: bool = False
    #: A file to which each kill appends ``combination seed`` first (to count the kills).
    death_log: str | None = None


class CrashingWalk(RandomWalk):
    """random_walk, except that it cannot be built at the given seeds.

    The constructor gets no seed, only the RNG derived from it: comparing that with the RNG
    each crash seed would give keeps the episode a pure function of its inputs.
    """

    Params = CrashingWalkParams

    def __init__(
        self,
        name: str,
        params: BaseModel,
        inputs: Inputs,
        rng: Any,
        moves: Mapping[str, tuple[float, float]],
        priority: int = 0,
    ) -> None:
        super().__init__(name, params, inputs, rng, moves, priority)
        assert isinstance(params, CrashingWalkParams)
        for seed in params.crash_seeds:
            if derive_rng(seed, name).getstate() == rng.getstate():
                if params.die:
                    if params.death_log is not None:
                        with open(params.death_log, "a") as log:
                            log.write(f"{seed}\n")
                    os._exit(3)
                raise RuntimeError(f"cannot build at seed {seed}")


def crash_at(seed: int, *, die: bool = False) -> list[str]:
    return [
        "--set",
        f"behaviours.random_walk.type={__name__}:CrashingWalk",
        "--set",
        f"behaviours.random_walk.params.crash_seeds=[{seed}]",
        "--set",
        f"behaviours.random_walk.params.die={'true' if die else 'false'}",
    ]


class SlowWalk(RandomWalk):
    """random_walk that also computes for 20 ms of wall time every 50 virtual ms (a CPU-bound
    behaviour), and ignores cancellation: an episode that takes far longer than its limit,
    then will not stop."""

    async def run(self) -> None:
        walk = asyncio.ensure_future(super().run())
        while True:
            try:
                await asyncio.sleep(0.05)
            except asyncio.CancelledError:
                walk.cancel()
                continue
            busy_until = time.perf_counter() + 0.02
            while time.perf_counter() < busy_until:
                pass


class HangingWalk(RandomWalk):
    """random_walk that holds the CPU (no await) from 1 s on, for at most 30 s."""

    async def run(self) -> None:
        await asyncio.sleep(1.0)
        deadline = time.perf_counter() + 30.0
        while time.perf_counter() < deadline:
            pass
        await super().run()


SLOW = ["--set", f"behaviours.random_walk.type={__name__}:SlowWalk"]
HANGING = [f"behaviours.random_walk.type={__name__}:HangingWalk"]
TIMED_OUT = "timed out: still running after 1 s of wall time (--episode-timeout)"


def without_wall_time(results: list[EpisodeResult]) -> list[EpisodeResult]:
    return [dataclasses.replace(r, wall_time_s=0.0) for r in results]


def batch(*args: str | Path | int | float) -> list[str]:
    return ["batch", str(ROBOT4), *(str(a) for a in args)]


@pytest.fixture(scope="module")
def dask_cluster() -> Iterator[DaskExecutor]:
    pytest.importorskip("distributed")
    with DaskExecutor("local:2") as executor:
        yield executor


def test_pool_and_dask_give_identical_per_episode_results(
    tmp_path: Path, dask_cluster: DaskExecutor, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("pyarrow")
    out = tmp_path / "pool.csv"
    assert main(batch("--episodes", 4, "--duration", 20, "--workers", 2, "--out", out)) == 0
    assert "4 episodes in" in capsys.readouterr().out
    pool = read_results(out)

    plan = build_plan(ROBOT4, episodes=4, duration_s=20.0)
    dask_out = tmp_path / "dask.parquet"
    outcome = run_batch(plan, dask_cluster, out=dask_out)
    assert not outcome.interrupted
    assert outcome.executor == "Dask LocalCluster, 2 workers"

    assert [r.seed for r in pool] == [0, 1, 2, 3]
    assert without_wall_time(pool) == without_wall_time(outcome.results)
    assert without_wall_time(read_results(dask_out)) == without_wall_time(pool)
    # ... and the same as the episode function run right here: it is a pure function.
    assert without_wall_time([run_episode(plan.specs[2])]) == without_wall_time(pool[2:3])
    for r in pool:
        assert r.error is None
        assert r.sim_time_s == pytest.approx(20.0)
        assert sum(r.control_share.values()) == pytest.approx(1.0, abs=1e-5)
        assert r.wall_time_s > 0
    # The mission's metrics travel with each result, with their kinds.
    assert list(pool[0].metrics) == list(LampsMission.METRICS)
    assert pool[0].metric_kinds["reached_bulb"] == "bool"
    assert len({(r.metrics["stuck_events"], r.metrics["first_bulb_s"]) for r in pool}) > 1


#: Where goal_seeking's params are in robots/robot4.yaml: a bad param points there.
GOAL_LINE = params_line(ROBOT4, "goal_seeking")


@pytest.mark.parametrize(
    ("option", "expected"),
    [
        (
            ["--set", "behaviours.goal_seeking.params.ambiant=0.3"],
            r"^--set behaviours.goal_seeking.params.ambiant=0.3: .*robot4.yaml:{GOAL_LINE}:\d+:"
            r" behaviours.2.params.ambiant: unknown param for behaviour type 'light_seek';"
            r" did you mean 'ambient'\?$",
        ),
        (
            ["--set", "behaviours.goal_seeking.params.ambient=bright"],
            r"^--set behaviours.goal_seeking.params.ambient=bright: .*robot4.yaml:{GOAL_LINE}:\d+:"
            r" behaviours.2.params.ambient: should be a number \(calibrated light units\) or"
            r" 'estimate', not 'bright'$",
        ),
        (
            ["--set", "behaviours.seeker.priority=5"],
            r"^--set behaviours.seeker.priority=5: .*: behaviours: no behaviour named 'seeker'",
        ),
        (
            ["--sweep", "motor.duty.0.off_every=2,one"],
            r"^--sweep motor.duty.0.off_every=one: .*robot4.yaml:37:\d+:"
            r" motor.duty.0.off_every: Input should be a valid integer",
        ),
        (["--set", "body.radius_m"], r"^subsume: --set body.radius_m: expected FIELD.PATH=VALUE$"),
    ],
)
def test_a_bad_override_is_a_one_line_error_before_any_episode_runs(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    option: list[str],
    expected: str,
) -> None:
    def no_episodes(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("an episode ran")

    monkeypatch.setattr("subsume.batch.commands.run_batch", no_episodes)
    out = tmp_path / "out.csv"
    assert main(batch("--episodes", 2, *option, "--out", out)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert re.match(expected.replace("{GOAL_LINE}", str(GOAL_LINE)), err), err
    assert not out.exists()


def test_the_command_line_runs_on_a_local_dask_cluster(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("distributed")
    common = ("--episodes", 2, "--duration", 5, "--json")
    assert main(batch(*common, "--workers", 2, "--out", tmp_path / "a.csv")) == 0
    pool = json.loads(capsys.readouterr().out)
    assert main(batch(*common, "--cluster", "local:2", "--out", tmp_path / "b.csv")) == 0
    cluster = json.loads(capsys.readouterr().out)
    assert cluster["executor"] == "Dask LocalCluster, 2 workers"
    assert cluster["combinations"] == pool["combinations"]
    a, b = read_results(tmp_path / "a.csv"), read_results(tmp_path / "b.csv")
    assert without_wall_time(a) == without_wall_time(b)


@pytest.mark.parametrize(
    ("module", "option"),
    [("distributed", ["--cluster", "local:2"]), ("pyarrow", ["--out", "r.parquet"])],
)
def test_a_missing_optional_dependency_is_a_one_line_error(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    module: str,
    option: list[str],
) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # as if it were not installed
    monkeypatch.chdir(tmp_path)
    assert main(batch("--episodes", 1, *option)) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"subsume: this needs the optional dependency '{module}', which is not installed;"
        f" install it with: {install_command('cluster')}"
    )
    assert not (tmp_path / "r.parquet").exists()


def test_an_episode_that_fails_is_reported_and_the_batch_completes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out.csv"
    args = batch("--episodes", 3, "--duration", 10, "--workers", 2, *crash_at(1), "--out", out)
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "1 of 3 episodes failed" in err
    rows = read_results(out)
    assert [r.seed for r in rows] == [0, 1, 2]
    assert rows[1].error == "RuntimeError: cannot build at seed 1"
    assert rows[1].metrics == {}
    assert list(rows[0].metrics) == list(LampsMission.METRICS)
    assert rows[0].error is None and rows[2].error is None
    assert rows[0].sim_time_s == pytest.approx(10.0)


def test_a_worker_process_that_dies_is_reported_for_its_episode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out.csv"
    args = batch("--episodes", 5, "--duration", 10, "--workers", 2, *crash_at(2, die=True))
    assert main([*args, "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["done"], summary["failed"]) == (5, 1)
    rows = read_results(out)
    assert [r.seed for r in rows] == [0, 1, 2, 3, 4]
    assert [r.seed for r in rows if r.error] == [2]
    assert rows[2].error is not None and "exited with status 3" in rows[2].error


@pytest.mark.timeout(120)
def test_an_episode_past_its_wall_clock_limit_is_stopped_and_failed_on_the_pool(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out.csv"
    args = batch("--episodes", 2, "--duration", 1000, "--workers", 2, *SLOW)
    # Every episode failed: the batch says so in its exit status.
    assert main([*args, "--episode-timeout", "1", "--out", str(out), "--json"]) == 1
    summary = json.loads(capsys.readouterr().out)
    assert (summary["done"], summary["failed"]) == (2, 2)
    rows = read_results(out)
    assert [r.error for r in rows] == [TIMED_OUT, TIMED_OUT]
    assert all(r.wall_time_s < 30.0 for r in rows)  # 1000 s simulated would take 400 s


@pytest.mark.timeout(120)
def test_an_episode_past_its_wall_clock_limit_is_stopped_and_failed_on_dask(
    dask_cluster: DaskExecutor,
) -> None:
    plan = build_plan(ROBOT4, episodes=2, duration_s=1000.0, sets=SLOW[1::2], episode_timeout_s=1.0)
    outcome = run_batch(plan, dask_cluster)
    assert [r.error for r in outcome.results] == [TIMED_OUT, TIMED_OUT]


@pytest.mark.timeout(120)
def test_a_behaviour_that_hangs_on_a_dask_worker_thread_is_failed_by_the_watchdog(
    dask_cluster: DaskExecutor,
) -> None:
    plan = build_plan(ROBOT4, episodes=1, duration_s=5.0, sets=HANGING)
    [result] = run_batch(plan, dask_cluster).results
    assert result.error is None
    assert result.behaviour_failures == {"random_walk": "BehaviourHang: hung: no await for 1 s"}
    assert result.wall_time_s < 25.0  # the hang alone would hold it 30 s


def test_the_episode_timeout_must_be_positive(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(batch("--episodes", 1, "--episode-timeout", "0"))
    assert exc.value.code == 2
    assert "--episode-timeout" in capsys.readouterr().err


def _deaths(log: Path) -> list[int]:
    """The seeds at which a worker was killed, one per kill (see ``death_log``)."""
    return [int(line) for line in log.read_text().split()] if log.exists() else []


# Bounded well below the suite's 300 s: a worker dying over and over must not stall it.
@pytest.mark.timeout(150)
def test_failures_on_dask_are_reported_per_episode(
    dask_cluster: DaskExecutor, tmp_path: Path
) -> None:
    sets = crash_at(1)[1::2]
    raising = run_batch(build_plan(ROBOT4, episodes=3, duration_s=5.0, sets=sets), dask_cluster)
    assert [r.error for r in raising.results] == [
        None,
        "RuntimeError: cannot build at seed 1",
        None,
    ]

    # Two episodes in one task: the worker dies of the second, the task fails as a whole
    # at once (no retries on other workers, each of which it would kill), and its episodes
    # are sent again one a task: the innocent episode survives, the culprit fails.
    log = tmp_path / "deaths"
    sets = [*crash_at(1, die=True)[1::2], f"behaviours.random_walk.params.death_log={log}"]
    dask_cluster.chunk = 2
    try:
        dying = run_batch(build_plan(ROBOT4, episodes=2, duration_s=5.0, sets=sets), dask_cluster)
    finally:
        dask_cluster.chunk = None
    assert [r.seed for r in dying.results] == [0, 1]
    assert dying.results[0].error is None
    assert dying.results[1].error == (
        "KilledWorker: the Dask worker process died while running this episode"
    )
    # Once in its task of two, once alone.
    assert _deaths(log) == [1, 1]
    # The cluster replaced the worker and goes on.
    after = run_batch(build_plan(ROBOT4, episodes=2, duration_s=5.0), dask_cluster)
    assert [r.error for r in after.results] == [None, None]


@pytest.mark.timeout(150)
def test_a_dask_sweep_whose_half_kills_its_workers_reports_each_episode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 16 episodes of 5 s on 2 workers go 2 a task; every episode of the second half kills
    # its worker. Before, each task was tried on four workers, each a kill, and the
    # lost results of finished tasks were computed again after every kill: on a busy
    # machine the cluster ran out of workers and the batch never ended.
    pytest.importorskip("distributed")
    log = tmp_path / "deaths"
    out = tmp_path / "out.csv"
    every = ", ".join(str(s) for s in range(8))
    args = batch(
        "--episodes", 8, "--duration", 5, "--cluster", "local:2", "--json", "--out", out,
        "--set", f"behaviours.random_walk.type={__name__}:CrashingWalk",
        "--set", "behaviours.random_walk.params.die=true",
        "--set", f"behaviours.random_walk.params.death_log={log}",
        "--sweep", f"behaviours.random_walk.params.crash_seeds=[],[{every}]",
    )  # fmt: skip
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["done"], summary["failed"], summary["interrupted"]) == (16, 8, False)
    rows = read_results(out)
    assert [r.error is None for r in rows] == [True] * 8 + [False] * 8
    assert all("KilledWorker" in (r.error or "") for r in rows[8:])
    # Each culprit killed a worker at most twice: in its task of two, then alone.
    deaths = _deaths(log)
    assert sorted(set(deaths)) == list(range(8))
    assert len(deaths) <= 16


def test_short_episodes_travel_a_few_to_a_dask_task() -> None:
    # At least four tasks per worker thread, at most 8 episodes or 1200 s a task.
    assert chunk_size(16, 60.0, slots=2) == 2
    assert chunk_size(1000, 60.0, slots=2) == 8
    assert chunk_size(1000, 300.0, slots=2) == 4
    assert chunk_size(1000, 60.0, slots=64) == 3
    assert chunk_size(7, 60.0, slots=2) == 1
    assert chunk_size(50, 3600.0, slots=2) == 1


def test_sweeps_and_arenas_run_every_combination(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep.csv"
    args = batch(
        "--episodes", 2, "--seed", 7, "--duration", 3, "--workers", 2,
        "--sweep", "behaviours.goal_seeking.enabled=true,false",
        "--sweep", "motor.duty.0.off_every=2,3",
        "--arena", REPO / "sims" / "arena.yaml", "--arena", REPO / "sims" / "open.yaml",
        "--out", out, "--json",
    )  # fmt: skip
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    combos = summary["combinations"]
    assert (summary["episodes"], summary["done"], len(combos)) == (16, 16, 8)
    keys = [(c["swept"]["behaviours.goal_seeking.enabled"], c["swept"]["motor.duty.0.off_every"],
             Path(c["arena"]).name) for c in combos]  # fmt: skip
    assert keys == [
        (True, 2, "arena.yaml"), (True, 2, "open.yaml"), (True, 3, "arena.yaml"),
        (True, 3, "open.yaml"), (False, 2, "arena.yaml"), (False, 2, "open.yaml"),
        (False, 3, "arena.yaml"), (False, 3, "open.yaml"),
    ]  # fmt: skip
    assert all(c["episodes"] == 2 for c in combos)
    rows = read_results(out)
    assert [(r.combination, r.seed) for r in rows] == [(c, s) for c in range(8) for s in (7, 8)]
    # The overrides reach the episodes: a disabled layer never takes control.
    for r in rows:
        assert (
            r.overrides["motor.duty.0.off_every"]
            == combos[r.combination]["swept"]["motor.duty.0.off_every"]
        )
        enabled = r.overrides["behaviours.goal_seeking.enabled"]
        assert ("goal_seeking" in r.control_share) is enabled
    with out.open() as f:
        header = next(csv.reader(f))
    assert header[:4] == ["combination", "overrides", "seed", "arena"]
    assert "share_goal_seeking" in header and header[-1] == "error"


def test_the_summary_table(capsys: pytest.CaptureFixture[str]) -> None:
    args = batch("--episodes", 2, "--duration", 3, "--workers", 1,
                 "--sweep", "behaviours.goal_seeking.params.ambient=0.18,0.2")  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"{ROBOT4}: 2 combinations x 2 episodes (seeds 0..1), 3 s each")
    assert out[1].split()[:3] == ["#", "combination", "episodes"]
    assert out[2].split()[:3] == ["0", "behaviours.goal_seeking.params.ambient=0.18", "2"]
    assert out[3].split()[:3] == ["1", "behaviours.goal_seeking.params.ambient=0.2", "2"]
    assert out[4].startswith("4 episodes in")
    assert out[1].split()[3:] == list(LampsMission.METRICS)


def test_the_wall_follower_runs_in_a_batch_and_is_scored_by_its_mission(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "walls.csv"
    args = ["batch", str(WALLFOLLOWER), "--episodes", "2", "--duration", "30", "--workers", "2"]
    assert main([*args, "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert list(summary["metrics"]) == list(ExploreMission.METRICS)
    (combo,) = summary["combinations"]
    assert Path(combo["arena"]).name == "maze.yaml"
    assert list(combo["metrics"]) == list(ExploreMission.METRICS)
    assert combo["success_metric"] == "all_rooms"
    assert combo["metrics"]["all_rooms"]["kind"] == "bool"
    assert combo["metrics"]["coverage"]["n"] == 2
    assert 0 < combo["metrics"]["coverage"]["mean"] < 1
    assert "bucket_contact_rate" not in combo  # robot4's names belong to robot4's mission
    rows = read_results(out)
    assert [r.error for r in rows] == [None, None]
    assert all(set(r.metrics) == set(ExploreMission.METRICS) for r in rows)
    assert all(r.metrics["rooms_visited"] >= 1 for r in rows)  # it starts in a room
    assert "follow_wall" in rows[0].control_share


def test_arenas_with_different_missions_give_every_missions_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mixed.csv"
    sims = REPO / "sims"
    args = batch("--episodes", 1, "--duration", 5, "--workers", 2, "--out", out, "--json",
                 "--arena", sims / "arena.yaml", "--arena", sims / "maze.yaml")  # fmt: skip
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert list(summary["metrics"]) == [*LampsMission.METRICS, *ExploreMission.METRICS]
    lamps, explore = summary["combinations"]
    assert list(lamps["metrics"]) == list(LampsMission.METRICS)
    assert lamps["success_metric"] == "reached_bulb" and "bucket_contact_rate" in lamps
    assert list(explore["metrics"]) == list(ExploreMission.METRICS)
    with out.open() as f:
        header = next(csv.reader(f))
    assert header[4 : 4 + len(summary["metrics"])] == list(summary["metrics"])
    a, b = read_results(out)
    assert (set(a.metrics), set(b.metrics)) == (
        set(LampsMission.METRICS),
        set(ExploreMission.METRICS),
    )


def test_a_metric_named_like_a_result_column_is_refused_before_any_episode_runs(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    metrics = {**LampsMission.METRICS, "seed": Metric("number", "clashes with the seed column")}
    monkeypatch.setattr(LampsMission, "METRICS", metrics)
    assert main(batch("--episodes", 1, "--duration", 1)) == 2
    err = capsys.readouterr().err.strip()
    assert re.match(r"^.*arena.yaml:\d+:\d+: mission: metric 'seed' would clash with a result"
                    r" column of that name; rename it in the mission$", err), err  # fmt: skip


LAMPS: dict[str, str] = {name: m.kind for name, m in LampsMission.METRICS.items()}
EXPLORE: dict[str, str] = {name: m.kind for name, m in ExploreMission.METRICS.items()}


def _lamps(bulbs: int, first: float | None = None, buckets: int = 0) -> dict[str, Any]:
    return {"bulbs_reached": bulbs, "reached_bulb": bulbs > 0, "first_bulb_s": first,
            "bucket_contacts": buckets, "touched_bucket": buckets > 0, "stuck_events": 1,
            "trapped_events": 0, "trapped": False}  # fmt: skip


def _results() -> list[EpisodeResult]:
    explore = {"rooms_visited": 3, "all_rooms": False, "coverage": 0.4375, "stalls": 0,
               "collisions": 2}  # fmt: skip
    return [
        EpisodeResult(0, 3, "sims/arena.yaml", {"a.b": [25, -25], "c": "x"},
                      _lamps(2, 12.5, 1), LAMPS, 60.0,
                      {"seek": 0.75, "walk": 0.25, "none": 0.0}, {}, 0.125),
        EpisodeResult(1, 4, "sims/maze.yaml", {"a.b": 0.1}, explore, EXPLORE, 60.0,
                      {"walk": 1.0, "none": 0.0}, {"seek": "ValueError: x, y"}, 0.5),
        EpisodeResult(0, 4, "sims/arena.yaml", {"a.b": [25, -25], "c": "x"}, _lamps(0), LAMPS,
                      60.0, {"seek": 0.0, "walk": 1.0, "none": 0.0}),
        EpisodeResult(1, 5, "sims/maze.yaml", {"a.b": 0.1}, wall_time_s=0.01,
                      error='RuntimeError: "quoted", with commas\tand tabs'),
    ]  # fmt: skip


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_result_files_round_trip(tmp_path: Path, suffix: str) -> None:
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    path = tmp_path / f"results{suffix}"
    write_results(path, _results(), _columns(), {**LAMPS, **EXPLORE})
    back = read_results(path)
    assert back == _results()
    # Types survive too (True == 1 would hide a bool read back as an int).
    assert type(back[0].metrics["reached_bulb"]) is bool
    assert type(back[0].metrics["bulbs_reached"]) is int
    assert back[2].metrics["first_bulb_s"] is None


def test_each_metric_is_a_column_named_as_the_mission_names_it(tmp_path: Path) -> None:
    path = tmp_path / "results.csv"
    write_results(path, _results(), _columns())
    with path.open() as f:
        rows = list(csv.DictReader(f))
    assert [k for k in rows[0] if k in LAMPS or k in EXPLORE] == [*LAMPS, *EXPLORE]
    assert (rows[0]["bulbs_reached"], rows[0]["touched_bucket"]) == ("2", "True")
    # A metric its episode's mission does not have is empty.
    assert (rows[0]["coverage"], rows[1]["coverage"], rows[1]["bulbs_reached"]) == (
        "",
        "0.4375",
        "",
    )


def test_a_file_from_before_metric_kinds_reads_its_columns_as_metrics(tmp_path: Path) -> None:
    path = tmp_path / "old.csv"
    path.write_text(
        "combination,overrides,seed,arena,bulbs_reached,bucket_contacts,stuck_events,"
        "first_bulb_s,sim_time_s,share_seek,share_none,behaviour_failures,wall_time_s,error\n"
        "0,{},0,sims/arena.yaml,2,0,3,11.84,60.0,1.0,0.0,,0.5,\n"
        "0,{},1,sims/arena.yaml,0,1,5,,60.0,1.0,0.0,,0.5,\n"
    )
    a, b = read_results(path)
    assert a.metrics == {"bulbs_reached": 2, "bucket_contacts": 0, "stuck_events": 3,
                         "first_bulb_s": 11.84}  # fmt: skip
    assert a.metric_kinds["first_bulb_s"] == "number" and b.metrics["bucket_contacts"] == 1
    assert "first_bulb_s" not in b.metrics  # an empty cell: that episode had none
    (s,) = summarize([a, b], [Combination(0, {}, {}, "sims/arena.yaml")])
    assert (s.metrics["first_bulb_s"].n, s.metrics["first_bulb_s"].none) == (1, 1)
    assert s.metrics["bulbs_reached"].mean == 1.0


def _columns() -> list[str]:
    from subsume.batch.summary import columns

    return columns(["seek", "walk"], [*LAMPS, *EXPLORE])


def test_a_metric_may_not_take_a_result_column_name() -> None:
    from subsume.batch.summary import columns

    with pytest.raises(ValueError, match="seed, share_x"):
        columns(["seek"], ["coverage", "seed", "share_x"])


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [
        (8, 10, 0.4902, 0.9433),
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (50, 100, 0.4038, 0.5962),
        (1, 1, 0.2065, 1.0),
        (0, 0, 0.0, 1.0),
    ],
)
def test_the_wilson_interval_on_known_values(k: int, n: int, lo: float, hi: float) -> None:
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-5)


def test_summary_statistics_leave_failed_episodes_out() -> None:
    combo = Combination(
        0, {}, {}, "sims/arena.yaml", Scoring.of(LampsMission(LampsMissionConfig(), None))
    )
    rs = [
        EpisodeResult(0, 0, "a", {}, _lamps(1, 10.0), LAMPS),
        EpisodeResult(0, 1, "a", {}, _lamps(3, 30.0, buckets=2), LAMPS),
        EpisodeResult(0, 2, "a", {}, _lamps(0), LAMPS),
        EpisodeResult(0, 3, "a", {}, _lamps(2, 20.0), LAMPS),
        EpisodeResult(0, 4, "a", {}, error="RuntimeError: boom"),
    ]
    (s,) = summarize(rs, [combo])
    assert (s.episodes, s.errors) == (5, 1)
    assert list(s.metrics) == list(LAMPS)
    reached = s.metrics["reached_bulb"]
    assert (reached.n, reached.true, reached.rate) == (4, 3, 0.75)
    assert reached.ci95 == wilson_interval(3, 4)
    assert s.success is reached
    bulbs = s.metrics["bulbs_reached"]
    assert (bulbs.mean, bulbs.p10, bulbs.p50, bulbs.p90) == (1.5, 0.3, 1.5, 2.7)
    first = s.metrics["first_bulb_s"]
    assert (first.n, first.none, first.p50) == (3, 1, 20.0)
    assert s.metrics["touched_bucket"].rate == 0.25
    # robot4's keys from before metrics were generic, derived from the metrics above.
    out = s.to_json()
    assert (out["success_metric"], out["successes"], out["success_rate"]) == (
        "reached_bulb",
        3,
        0.75,
    )
    assert out["median_first_bulb_s"] == 20.0
    assert (out["bucket_contact_episodes"], out["bucket_contact_rate"]) == (1, 0.25)
    assert out["bucket_contact_ci95"] == [round(x, 6) for x in wilson_interval(1, 4)]
    assert (out["mean_bulbs"], out["mean_stuck_events"]) == (1.5, 1.0)
    assert out["metrics"]["first_bulb_s"] == {"kind": "seconds", "n": 3, "none": 1, "mean": 20.0,
                                              "p10": 12.0, "p50": 20.0, "p90": 28.0}  # fmt: skip
    (empty,) = summarize([], [combo])
    assert empty.success is not None and empty.success.rate is None
    assert empty.metrics["first_bulb_s"].p50 is None
    assert empty.to_json()["median_first_bulb_s"] is None


def test_results_read_back_summarise_with_the_kinds_they_carry() -> None:
    (s,) = summarize(_results()[1:2], [Combination(1, {}, {}, "sims/maze.yaml")])
    assert list(s.metrics) == list(EXPLORE)
    assert s.metrics["all_rooms"].rate == 0.0 and s.metrics["coverage"].mean == 0.4375
    assert s.success is None and s.to_json()["success_rate"] is None


def test_the_table_shows_every_metric_by_its_kind() -> None:
    combo = Combination(0, {}, {}, "sims/arena.yaml")
    rs = [
        EpisodeResult(0, 0, "a", {}, {"ok": True, "n": 1, "t": 10.0, "f": 0.5}, KINDS),
        EpisodeResult(0, 1, "a", {}, {"ok": False, "n": 3, "t": None, "f": 0.25}, KINDS),
    ]
    lines = format_table(summarize(rs, [combo])).splitlines()
    assert lines[0].split() == ["#", "combination", "episodes", "ok", "n", "t", "f"]
    cells = re.split(r"\s{2,}", lines[1].strip())
    assert cells == ["0", "(as configured)", "2", "50% (9-91%)", "2.00", "10.0 s n=1", "38%"]


KINDS: dict[str, str] = {"ok": "bool", "n": "count", "t": "seconds", "f": "fraction"}


def _rows_in(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except FileNotFoundError:
        return 0


@pytest.mark.parametrize("how", ["sigterm", "ctrl-c"])
def test_an_interrupted_batch_keeps_what_it_finished(tmp_path: Path, how: str) -> None:
    out = tmp_path / "out.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", *batch("--episodes", 500, "--duration", 60,
                                                      "--workers", 2, "--out", out)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while _rows_in(out) < 3 and time.monotonic() < deadline and proc.poll() is None:
            # Wait on the process itself (it must not end early) while rows come in.
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=0.05)
        assert _rows_in(out) >= 3, proc.stderr.read() if proc.stderr else ""
        if how == "sigterm":
            proc.send_signal(signal.SIGTERM)
        else:  # a Ctrl-C at a terminal reaches the whole process group, workers too
            os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, stderr
    m = re.search(
        r"^interrupted: (\d+) of 500 episodes done; results so far in (.+)$", stderr, re.M
    )
    assert m, stderr
    assert "Traceback" not in stderr
    rows = read_results(out)
    assert len(rows) == int(m.group(1)) >= 3
    assert Path(m.group(2)) == out
    assert [r.key for r in rows] == sorted(r.key for r in rows)
    assert all(r.error is None for r in rows)
    assert stdout.splitlines()[0].startswith(f"{ROBOT4}: 1 combination x 500 episodes")
