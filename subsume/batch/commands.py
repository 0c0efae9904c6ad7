"""``subsume batch``: many simulated episodes, over seeds, sweeps and arenas, in parallel.

Everything is checked before the first episode runs: the robot file, every override, every
combination of sweep values (validated exactly like the file) and every arena. Heavy or
optional imports (the simulator, Dask, pyarrow) happen inside the command.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from subsume.argtypes import add_set_option, number, run_seconds
from subsume.batch.episodes import DEFAULT_EPISODE_TIMEOUT_S
from subsume.errors import ConfigError, UsageError
from subsume.outputs import add_force_option
from subsume.text import plural

if TYPE_CHECKING:  # the command line imports this module for every command: keep it light
    from subsume.batch.episodes import EpisodeResult, EpisodeSpec
    from subsume.batch.executors import EpisodeExecutor
    from subsume.batch.summary import Combination, CombinationSummary
    from subsume.missions.base import Metric
    from subsume.schema.overrides import Override

__all__ = ["BatchPlan", "add_parsers", "build_plan", "cmd_batch", "run_batch"]

DEFAULT_ARENA = Path("sims/arena.yaml")
DEFAULT_DURATION_S = 300.0


def add_parsers(subparsers: Any) -> None:
    """Register ``subsume batch``."""
    p = subparsers.add_parser(
        "batch",
        help="run many simulated episodes (seeds x sweeps x arenas) in parallel",
        description=(
            "Run episodes with seeds S..S+N-1 for every combination of sweep values and"
            " arenas, on a local process pool or a Dask cluster, and summarise each"
            " combination over every metric the arena's mission declares: yes/no metrics"
            " as a rate with a 95% Wilson interval, numbers as a mean and percentiles."
        ),
    )
    p.add_argument(
        "config",
        type=Path,
        nargs="?",
        help="robot file (none: the robots the one --arena file places, as team episodes)",
    )
    p.add_argument(
        "--episodes",
        type=number(int, ge=1),
        required=True,
        metavar="N",
        help="episodes (seeds) per combination",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="first seed (default 0)")
    p.add_argument(
        "--duration",
        type=run_seconds,
        default=DEFAULT_DURATION_S,
        metavar="SECONDS",
        help=f"simulated seconds per episode (default {DEFAULT_DURATION_S:g})",
    )
    p.add_argument(
        "--arena",
        type=Path,
        action="append",
        default=[],
        metavar="PATH",
        help="arena file, or generated:N (episode k runs generated arena k mod N, seeds"
        " 0..N-1) or generated:N@FIRST (seeds FIRST..), or generated:CLASS:N[@FIRST] for a"
        " room class (arena generate --class); repeat to run every combination in"
        " each (default: the robot file's, else sims/arena.yaml)",
    )
    add_set_option(
        p,
        "change a field of the robot file (behaviours by name:"
        " behaviours.goal_seeking.params.ambient=0.2); the value is YAML",
    )
    p.add_argument(
        "--sweep",
        dest="sweeps",
        action="append",
        default=[],
        metavar="FIELD.PATH=V1,V2,...",
        help="run every value of a field; several sweeps run their product",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=number(int, ge=1),
        metavar="K",
        help="local worker processes (default: the number of cores)",
    )
    where.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="a Dask scheduler (tcp://host:8786), or local:K for a local"
        " Dask cluster of K workers (needs the 'cluster' extra)",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="FILE",
        help="per-episode results, .csv or .parquet (Parquet needs pyarrow); an earlier"
        " batch's results file there is replaced, any other file only with --force",
    )
    add_force_option(p, "let --out replace a file that is not a batch's results (docs/outputs.md)")
    p.add_argument(
        "--episode-timeout",
        type=number(float, gt=0),
        default=DEFAULT_EPISODE_TIMEOUT_S,
        metavar="SECONDS",
        help="wall-clock seconds an episode may take before it is stopped and counted as"
        f" failed (default {DEFAULT_EPISODE_TIMEOUT_S:g})",
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=cmd_batch)


@dataclass
class BatchPlan:
    """A checked batch: its combinations and one spec per (combination, seed)."""

    config_path: Path
    combinations: list[Combination]
    specs: list[EpisodeSpec]
    #: Behaviour names of every combination's stack (for the control-share columns).
    behaviours: list[str]
    seeds: range
    duration_s: float
    #: Every metric of every combination's mission, in order (for the metric columns).
    metrics: dict[str, Metric] = field(default_factory=dict)


def _arena_for(config_path: Path, cfg: Any) -> Path:
    from subsume.backends.base import RunContext
    from subsume.backends.sim.config import sim_settings

    return sim_settings(cfg).arena_path(RunContext(robot_file=config_path))


def _label(path: Path) -> str:
    return os.path.normpath(str(path))


def build_plan(
    config_path: Path,
    *,
    episodes: int,
    seed: int = 0,
    duration_s: float = DEFAULT_DURATION_S,
    arenas: Sequence[Path] = (),
    sets: Sequence[str] = (),
    sweeps: Sequence[str] = (),
    episode_timeout_s: float | None = DEFAULT_EPISODE_TIMEOUT_S,
) -> BatchPlan:
    """Parse and check everything; raise :class:`ConfigError` or :class:`UsageError`."""
    from subsume.backends.sim.backend import SimBackend
    from subsume.backends.sim.config import sim_settings
    from subsume.batch.episodes import EpisodeSpec
    from subsume.batch.summary import Combination, Scoring
    from subsume.core.files import validate_arena, validate_robot
    from subsume.schema.loader import Document, read_document
    from subsume.schema.overrides import apply_overrides, combinations, parse_set, parse_sweep

    set_overrides = [parse_set(s) for s in sets]
    sweep_list = [parse_sweep(s) for s in sweeps]
    doc = read_document(config_path)
    validate_robot(doc)  # the file itself first: its own problems, without overrides

    arena_docs: dict[Path, tuple[Document, Any]] = {}
    seeds = range(seed, seed + episodes)

    def arena(path: Path) -> tuple[Document, Any]:
        if path not in arena_docs:
            adoc = read_document(path) if generated_family(path) is None else _generated(path)
            arena_docs[path] = (adoc, validate_arena(adoc))
        return arena_docs[path]

    def episode_arenas(path: Path) -> list[Path]:
        """The arena of each seed: one file, or the family's arena k mod N for episode k."""
        family = generated_family(path)
        if family is None:
            return [path] * len(seeds)
        tag = _room_class(path)
        prefix = "generated:" if tag == "open" else f"generated:{tag}:"
        return [Path(f"{prefix}1@{family[k % len(family)]}") for k in range(len(seeds))]

    problems: list[str] = []
    combos: list[Combination] = []
    configs: list[dict[str, Any]] = []
    #: Per combination, per seed: the arena's label and data.
    episode_data: list[list[tuple[str, dict[str, Any]]]] = []
    behaviours: dict[str, None] = {}
    metrics: dict[str, Metric] = {}
    for overrides in combinations(set_overrides, sweep_list):
        try:
            odoc = apply_overrides(doc, overrides)
            cfg = validate_robot(odoc)
        except ConfigError as exc:
            problems.extend(p for p in exc.problems if p not in problems)
            continue
        behaviours.update((b.name, None) for b in cfg.behaviours if b.enabled)
        for path in arenas or [_arena_for(config_path, cfg)]:
            per_seed = episode_arenas(path)
            fitted: list[tuple[str, dict[str, Any]]] = []
            for one in dict.fromkeys(per_seed):
                adoc, arena_cfg = arena(one)
                try:
                    physics_dt = sim_settings(cfg).physics_dt_s
                    SimBackend(cfg, arena_cfg, physics_dt_s=physics_dt).check()
                except ValueError as exc:
                    # The arena and this robot do not fit together (the start overlaps a
                    # bucket for this body's radius): point at the arena's start.
                    where = ", ".join(str(o) for o in overrides)
                    line = adoc.problem(("start",), str(exc))
                    problems.append(f"{where}: {line}" if where else line)
                    continue
                mission = arena_cfg.mission.create(arena_cfg, cfg)
                problems.extend(
                    p for p in _metric_problems(adoc, mission.METRICS, metrics) if p not in problems
                )
                metrics.update((k, m) for k, m in mission.METRICS.items() if k not in metrics)
                fitted.append((_label(one), adoc.data))
            if len(fitted) < len(set(per_seed)):
                continue
            by_path = dict(zip(dict.fromkeys(per_seed), fitted, strict=True))
            episode_data.append([by_path[one] for one in per_seed])
            combos.append(
                Combination(
                    id=len(combos),
                    overrides=_as_dict(overrides),
                    swept=_as_dict([o for o in overrides if o.option == "--sweep"]),
                    arena=_label(path),
                    scoring=Scoring.of(mission),
                )
            )
            configs.append(odoc.data)
    if problems:
        raise ConfigError(problems)
    specs = [
        EpisodeSpec(
            combination=c.id,
            seed=s,
            config=configs[c.id],
            arena=episode_data[c.id][k][0],
            arena_data=episode_data[c.id][k][1],
            duration_s=duration_s,
            overrides=c.overrides,
            timeout_s=episode_timeout_s,
        )
        for c in combos
        for k, s in enumerate(seeds)
    ]
    return BatchPlan(config_path, combos, specs, list(behaviours), seeds, duration_s, metrics)


def _metric_problems(
    adoc: Any, declared: Mapping[str, Metric], seen: Mapping[str, Metric]
) -> list[str]:
    """Metrics that cannot each have a result column: a reserved name, or one name with two
    kinds in two arenas' missions."""
    from subsume.batch.summary import reserved_metric_name

    out = []
    for name, m in declared.items():
        if reserved_metric_name(name):
            out.append(
                adoc.problem(
                    ("mission",),
                    f"metric '{name}' would clash with a result column of that name;"
                    " rename it in the mission",
                )
            )
        elif name in seen and seen[name].kind != m.kind:
            out.append(
                adoc.problem(
                    ("mission",),
                    f"metric '{name}' is a {m.kind} here but a {seen[name].kind} in another"
                    " arena's mission; one batch needs one kind per name",
                )
            )
    return out


def generated_family(path: Path) -> list[int] | None:
    """The arena seeds ``--arena generated:...`` names, or None for an arena file."""
    text = str(path)
    if not text.startswith("generated:"):
        return None
    from subsume.schema.generate import family_seeds

    return family_seeds(text.removeprefix("generated:").rpartition(":")[2])


def _room_class(path: Path) -> str:
    """The room class of ``generated:CLASS:N@FIRST`` (``open`` for ``generated:N``)."""
    head, _, _ = str(path).removeprefix("generated:").rpartition(":")
    return head or "open"


def _generated(path: Path) -> Any:
    """The document of one generated arena, ``generated:[CLASS:]1@SEED``, as if read from a
    file."""
    from subsume.schema.generate import arena_yaml
    from subsume.schema.loader import parse_document
    from subsume.schema.rooms import generate_room

    (seed,) = generated_family(path) or [0]
    room_class = _room_class(path)
    command = f"subsume arena generate --seed {seed}"
    if room_class != "open":
        command += f" --class {room_class}"
    text = arena_yaml(generate_room(room_class, seed), command)
    return parse_document(text, path)


def _as_dict(overrides: Sequence[Override]) -> dict[str, Any]:
    return {o.path_text: o.value for o in overrides}


# --- running ------------------------------------------------------------------------------


@contextlib.contextmanager
def _stop_on_signals(stop: threading.Event) -> Iterator[None]:
    """Ctrl-C and SIGTERM set ``stop`` (the batch winds up); a second Ctrl-C aborts."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        if stop.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        stop.set()

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@dataclass
class BatchOutcome:
    results: list[EpisodeResult]
    summaries: list[CombinationSummary]
    interrupted: bool
    wall_time_s: float
    executor: str


def run_batch(
    plan: BatchPlan,
    executor: EpisodeExecutor,
    *,
    out: Path | None = None,
    stop: threading.Event | None = None,
    progress: bool = False,
) -> BatchOutcome:
    """Run every episode of ``plan`` on a started ``executor`` (inside its ``with``).

    Results are written to ``out`` as they complete, then the file is rewritten in
    (combination, seed) order; setting ``stop`` winds the batch up early with what is done.
    """
    from subsume.batch.summary import ResultWriter, columns, summarize

    stop = stop if stop is not None else threading.Event()
    kinds = {name: m.kind for name, m in plan.metrics.items()}
    writer = ResultWriter(out, columns(plan.behaviours, kinds), kinds) if out is not None else None
    results: list[EpisodeResult] = []
    errors = 0
    from subsume.progress import ProgressBar

    bar = ProgressBar(len(plan.specs), "episodes") if progress else None
    wall0 = time.perf_counter()
    try:
        with writer if writer is not None else contextlib.nullcontext():
            if bar is not None:
                bar.update(0, force=True)
            for r in executor.run(plan.specs, stop):
                results.append(r)
                errors += r.error is not None
                if writer is not None:
                    writer.write(r)
                if bar is not None:
                    bar.update(len(results), f"{errors} failed" if errors else "")
            results.sort(key=lambda r: r.key)
            if writer is not None:
                writer.finish(results)
    finally:
        if bar is not None:
            bar.close()
    return BatchOutcome(
        results=results,
        summaries=summarize(results, plan.combinations),
        interrupted=len(results) < len(plan.specs),
        wall_time_s=time.perf_counter() - wall0,
        executor=executor.description,
    )


#: The first columns of every results file (``columns``), how a file is known as one.
_FIRST_COLUMNS = ("combination", "overrides", "seed", "arena")


def is_results_file(path: Path) -> bool:
    """True when ``path`` holds the results of an earlier ``subsume batch`` (which a new
    batch may replace without ``--force``)."""
    import csv

    from subsume.batch.summary import _pyarrow, output_format

    try:
        if output_format(path) == "csv":
            with path.open(newline="", encoding="utf-8") as f:
                head = next(csv.reader(f), [])
        else:
            _, pq = _pyarrow()
            head = list(pq.read_schema(path).names)
    except Exception:  # unreadable, not text, not Parquet (pyarrow's own errors), no pyarrow
        return False
    return tuple(head[: len(_FIRST_COLUMNS)]) == _FIRST_COLUMNS


def cmd_batch(args: argparse.Namespace) -> int:
    from subsume.batch.executors import DaskExecutor, LocalPool, default_workers
    from subsume.batch.summary import format_table, output_format

    if args.out is not None:
        from subsume.outputs import FileOutput

        output_format(args.out)  # an unknown extension is its own error
        FileOutput.check(
            args.out,
            what="the results",
            force=getattr(args, "force", False),
            replaceable=is_results_file,
            refusal="exists and is not a subsume batch results file; refusing to overwrite it",
        )
    if args.out is not None and output_format(args.out) == "parquet":
        importlib.import_module("pyarrow.parquet")  # say it is missing before anything runs
    cluster = DaskExecutor(args.cluster) if args.cluster is not None else None
    if cluster is not None:
        importlib.import_module("distributed")
    if args.config is None:
        from subsume.batch.team import build_team_plan

        if len(args.arena) != 1:
            raise UsageError(
                "batch without a robot file runs the robots one --arena file places;"
                " give one --arena"
            )
        plan = build_team_plan(
            args.arena[0],
            episodes=args.episodes,
            seed=args.seed,
            duration_s=args.duration,
            episode_timeout_s=args.episode_timeout,
            sets=args.sets,
            sweeps=args.sweeps,
        )
    else:
        plan = build_plan(
            args.config,
            episodes=args.episodes,
            seed=args.seed,
            duration_s=args.duration,
            arenas=args.arena,
            sets=args.sets,
            sweeps=args.sweeps,
            episode_timeout_s=args.episode_timeout,
        )
    workers = args.workers or min(default_workers(), len(plan.specs))
    executor: DaskExecutor | LocalPool = cluster if cluster is not None else LocalPool(workers)
    stop = threading.Event()
    with _stop_on_signals(stop), executor:
        outcome = run_batch(plan, executor, out=args.out, stop=stop, progress=sys.stderr.isatty())
    done, total = len(outcome.results), len(plan.specs)
    failed = [r for r in outcome.results if r.error is not None]
    if args.json:
        print(json.dumps(_summary_json(plan, outcome, args.out), sort_keys=False))
    else:
        print(_header(plan, outcome))
        print(format_table(outcome.summaries))
        rate = done / outcome.wall_time_s if outcome.wall_time_s > 0 else 0.0
        saved = f"; results in {args.out}" if args.out is not None and done else ""
        print(f"{plural(done, 'episode')} in {outcome.wall_time_s:.1f} s ({rate:.1f}/s){saved}")
    if failed:
        first = failed[0]
        print(
            f"subsume: {len(failed)} of {plural(done, 'episode')} failed (see the error column);"
            " first:"
            f" combination {first.combination} seed {first.seed}: {first.error}",
            file=sys.stderr,
        )
    if outcome.interrupted:
        where = f"results so far in {args.out}" if args.out is not None else "no --out given"
        print(f"interrupted: {done} of {plural(total, 'episode')} done; {where}", file=sys.stderr)
        return 130
    return 1 if failed and len(failed) == done else 0


def _header(plan: BatchPlan, outcome: BatchOutcome) -> str:
    s = plan.seeds
    seeds = f"seed {s.start}" if len(s) == 1 else f"seeds {s.start}..{s.stop - 1}"
    sets = {k: v for c in plan.combinations[:1] for k, v in c.overrides.items() if k not in c.swept}
    from subsume.schema.overrides import format_value

    fixed = "".join(f"; --set {k}={format_value(v)}" for k, v in sets.items())
    return (
        f"{plan.config_path}: {plural(len(plan.combinations), 'combination')}"
        f" x {plural(len(s), 'episode')} ({seeds}),"
        f" {plan.duration_s:g} s each, on a {outcome.executor}{fixed}"
    )


def _summary_json(plan: BatchPlan, outcome: BatchOutcome, out: Path | None) -> dict[str, Any]:
    done = len(outcome.results)
    return {
        "config": str(plan.config_path),
        "episodes": len(plan.specs),
        "done": done,
        "failed": sum(1 for r in outcome.results if r.error is not None),
        "interrupted": outcome.interrupted,
        "seeds": [plan.seeds.start, plan.seeds.stop - 1],
        "duration_s": plan.duration_s,
        "executor": outcome.executor,
        "wall_time_s": round(outcome.wall_time_s, 3),
        "episodes_per_s": round(done / outcome.wall_time_s, 3) if outcome.wall_time_s else None,
        "out": str(out) if out is not None else None,
        "metrics": {
            name: {"kind": m.kind, "description": m.description} for name, m in plan.metrics.items()
        },
        "combinations": [s.to_json() for s in outcome.summaries],
    }
