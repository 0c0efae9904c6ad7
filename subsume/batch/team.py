"""Batches of team episodes: ``subsume batch --arena TEAM_ARENA --episodes N`` runs the
robots an arena places once per seed and per combination of ``--set`` and ``--sweep``
values (applied to every robot file the arena names), on the same executors as one-robot
episodes, and summarises the team's figures as a batch summarises a mission's metrics."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from subsume.batch.episodes import EpisodeResult, EpisodeSpec, timed_out, wall_limit
from subsume.core.mission import Metric

__all__ = ["TEAM_METRICS", "build_team_plan", "run_team_episode"]

#: The team figures a batch summarises (``team`` of ``subsume run --arena --json``).
TEAM_METRICS: dict[str, Metric] = {
    "bulbs_reached": Metric("count", "bulbs reached by all the robots"),
    "all_bulbs_reached": Metric("bool", "every lamp was reached by some robot"),
    "robots_reached_bulb": Metric("count", "robots that reached at least one bulb"),
    "every_robot_reached_bulb_s": Metric("seconds", "when the last robot reached its first bulb"),
    "robot_contacts": Metric("count", "touches between two robots"),
    "bucket_contacts": Metric("count", "bucket touches of all the robots"),
    "robots_stopped": Metric("count", "robots stopped by a failing behaviour or an error"),
}


def build_team_plan(
    arena_path: Path,
    *,
    episodes: int,
    seed: int,
    duration_s: float,
    episode_timeout_s: float | None,
    sets: Sequence[str] = (),
    sweeps: Sequence[str] = (),
) -> Any:
    """One combination per sweep value (``--set`` and ``--sweep`` change every robot file
    the arena names), one episode per seed."""
    from subsume.batch.commands import BatchPlan, _as_dict, _label
    from subsume.batch.summary import Combination, Scoring
    from subsume.core.files import validate_arena, validate_robot
    from subsume.errors import ConfigError
    from subsume.schema.loader import read_document
    from subsume.schema.overrides import apply_overrides, combinations, parse_set, parse_sweep
    from subsume.team.run import team_members

    set_overrides = [parse_set(s) for s in sets]
    sweep_list = [parse_sweep(s) for s in sweeps]
    doc = read_document(arena_path)
    arena = validate_arena(doc)
    members = team_members(arena, arena_path, doc)
    robot_docs = {m.file: read_document(m.file) for m in members}
    seeds = range(seed, seed + episodes)
    scoring = Scoring(
        metrics={k: m.kind for k, m in TEAM_METRICS.items()}, success="all_bulbs_reached"
    )
    problems: list[str] = []
    combos: list[Combination] = []
    specs: list[EpisodeSpec] = []
    behaviours: dict[str, None] = {}
    for overrides in combinations(set_overrides, sweep_list):
        configs: dict[Path, dict[str, Any]] = {}
        for path, rdoc in robot_docs.items():
            try:
                cfg = validate_robot(apply_overrides(rdoc, overrides))
            except ConfigError as exc:
                problems.extend(p for p in exc.problems if p not in problems)
                continue
            configs[path] = cfg.model_dump(mode="json")
            behaviours.update((b.name, None) for b in cfg.behaviours if b.enabled)
        if len(configs) < len(robot_docs):
            continue
        team = [
            {
                "name": m.name,
                "file": str(m.file),
                "config": configs[m.file],
                "pose": None if m.pose is None else list(m.pose),
            }
            for m in members
        ]
        combo = Combination(
            id=len(combos),
            overrides=_as_dict(overrides),
            swept=_as_dict([o for o in overrides if o.option == "--sweep"]),
            arena=_label(arena_path),
            scoring=scoring,
        )
        combos.append(combo)
        specs.extend(
            EpisodeSpec(
                combination=combo.id,
                seed=s,
                config={},
                arena=_label(arena_path),
                arena_data=doc.data,
                duration_s=duration_s,
                overrides=combo.overrides,
                timeout_s=episode_timeout_s,
                team=team,
            )
            for s in seeds
        )
    if problems:
        raise ConfigError(problems)
    return BatchPlan(arena_path, combos, specs, list(behaviours), seeds, duration_s, TEAM_METRICS)


def run_team_episode(spec: EpisodeSpec, wall0: float) -> EpisodeResult:
    """One team episode (in a worker): the team's figures as the episode's metrics."""
    import threading

    from subsume.schema.arena import ArenaConfig
    from subsume.schema.robot import RobotConfig
    from subsume.team.run import Member, TeamRun

    assert spec.team is not None
    members = [
        Member(
            m["name"],
            Path(m["file"]),
            RobotConfig.model_validate(m["config"]),
            None if m["pose"] is None else tuple(m["pose"]),
        )
        for m in spec.team
    ]
    run = TeamRun(
        spec.arena,
        arena=ArenaConfig.model_validate(spec.arena_data),
        members=members,
        seed=spec.seed,
        duration_s=spec.duration_s,
    )
    expired = threading.Event()

    def expire() -> None:
        expired.set()
        run.request_stop_threadsafe("episode_timeout")

    with wall_limit(spec.timeout_s, expire):
        result = run.run_sync()
    if expired.is_set():
        return timed_out(spec, wall0)
    team = result.team
    wins: dict[str, int] = {}
    for r in result.robots.values():
        for name, n in r.wins.items():
            wins[name] = wins.get(name, 0) + n
    total = sum(wins.values()) or 1
    failures = {
        f"{robot}.{layer}": error
        for robot, layers in team["failures"].items()
        for layer, error in layers.items()
    }
    return spec.result(
        metrics={
            **{k: team[k] for k in TEAM_METRICS if k in team},
            "robots_stopped": len(team["stopped"]) + len(team["crashed"]),
        },
        metric_kinds={k: m.kind for k, m in TEAM_METRICS.items()},
        sim_time_s=team["sim_time_s"],
        control_share={k: round(v / total, 6) for k, v in wins.items()},
        behaviour_failures=failures,
        wall_time_s=time.perf_counter() - wall0,
    )
